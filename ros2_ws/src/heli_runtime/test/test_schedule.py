"""heli_runtime.schedule.TickSchedule: grid ticks handed out once each, late calls catching up, stalls
skipped with the grid moved on."""

import pytest

from heli_runtime.schedule import TickSchedule

P = 2_000_000   # 500 Hz


def test_first_call_starts_the_grid_and_hands_out_tick_zero():
    s = TickSchedule(P, 5)
    assert list(s.due(10_000)) == [0]
    assert s.stamp_ns(0) == 10_000
    assert list(s.due(10_000 + P - 1)) == []
    assert list(s.due(10_000 + P)) == [1]
    assert s.stamp_ns(1) == 10_000 + P


def test_a_late_call_gets_every_missed_tick_on_the_grid():
    s = TickSchedule(P, 5)
    s.start(0, next_tick=1)
    assert list(s.due(P + 10)) == [1]
    # 3.5 periods late: ticks 2, 3, 4 came due meanwhile; stamps stay exact multiples of the period.
    ticks = s.due(4 * P + P // 2)
    assert list(ticks) == [2, 3, 4]
    assert [s.stamp_ns(k) for k in ticks] == [2 * P, 3 * P, 4 * P]
    assert (s.overruns, s.skipped) == (0, 0)


def test_jittery_calls_hand_out_exactly_one_tick_per_period_on_average():
    s = TickSchedule(P, 5)
    s.start(0)
    handed = []
    now = 0
    for i in range(10_000):
        # calls at the nominal period with +-40 % jitter, never two in one instant
        now = (i * P) + (((i * 7919) % 81) - 40) * P // 100
        handed.extend(s.due(now))
    assert handed == list(range(len(handed)))
    assert len(handed) == (now // P) + 1


def test_a_stall_beyond_the_backlog_is_skipped_and_counted():
    s = TickSchedule(P, 5)
    s.start(0, next_tick=1)
    assert list(s.due(P)) == [1]
    ticks = s.due(20 * P)       # ticks 2..20 due: 19 > 5
    assert list(ticks) == [2, 3, 4, 5, 6]
    assert (s.overruns, s.skipped) == (1, 14)
    # the grid moved on by the skipped ticks: the newest handed-out tick is due now
    assert s.stamp_ns(6) == 20 * P
    assert list(s.due(21 * P)) == [7]


@pytest.mark.parametrize('period, backlog, field', [(0, 5, 'period_ns'), (P, 0, 'max_backlog')])
def test_bad_arguments_are_named(period, backlog, field):
    with pytest.raises(ValueError, match=field):
        TickSchedule(period, backlog)


def test_grid_on_the_timers_phase_hands_each_call_its_own_tick():
    # A timer scheduled at c0 + k P, called late by 0..0.6 ms (never early). Started on the timer's phase,
    # each call gets exactly the tick of its scheduled time: the stamp's age is the call's own lateness.
    import random
    rng = random.Random(3)
    c0 = 1_000_000_000
    s = TickSchedule(P, 10)
    s.start_on_timer(next_call_ns=c0 + P, next_tick=6)
    for k in range(1, 500):
        now = c0 + k * P + rng.randrange(0, 600_000)
        ticks = list(s.due(now))
        assert ticks == [5 + k]
        assert s.stamp_ns(ticks[0]) == c0 + k * P


def test_grid_started_from_a_late_reading_answers_punctual_calls_with_the_previous_tick():
    # The cause of the one-period latency under SCHED_FIFO: the grid started from the clock read in a call
    # 0.3 ms late; the later calls, punctual, come before their tick's grid time and publish the tick
    # before, stamped P - 0.3 ms earlier than the call.
    c0 = 1_000_000_000
    s = TickSchedule(P, 10)
    s.start(c0 + 300_000 - 5 * P, 6)
    ages = []
    for k in range(1, 100):
        now = c0 + k * P + 10_000
        ages += [now - s.stamp_ns(t) for t in s.due(now)]
    assert min(ages) == P - 300_000 + 10_000 and len(ages) == 98


def test_a_fresh_schedule_is_unstarted_with_nothing_handed_out():
    """Before its first call a schedule is not started, has handed out no tick and counts no overrun;
    the first `due` starts it."""
    s = TickSchedule(P, 5)
    assert s.started is False
    assert (s.origin_ns, s.next_tick, s.overruns, s.skipped) == (None, 0, 0, 0)
    s.due(123)
    assert s.started is True and s.origin_ns == 123 and s.next_tick == 1


@pytest.mark.parametrize('period, backlog, text', [
    (0, 5, 'period_ns must be > 0, got 0'),
    (-P, 5, 'period_ns must be > 0, got -2000000'),
    (P, 0, 'max_backlog must be >= 1, got 0'),
    (P, -3, 'max_backlog must be >= 1, got -3'),
])
def test_bad_arguments_are_refused_with_their_value(period, backlog, text):
    with pytest.raises(ValueError) as info:
        TickSchedule(period, backlog)
    assert str(info.value) == text


def test_the_smallest_period_and_backlog_are_accepted():
    """A 1 ns period and a backlog of 1 are valid: with a backlog of 1 a late call gets one tick, stamped
    now, the grid moved on by the others."""
    s = TickSchedule(1, 1)
    assert (s.period_ns, s.max_backlog) == (1, 1)
    s = TickSchedule(P, 1)
    s.start(0, next_tick=1)
    assert list(s.due(2 * P)) == [1]                 # two ticks due: one skipped, indices contiguous
    assert (s.overruns, s.skipped) == (1, 1)
    assert s.stamp_ns(1) == 2 * P


def test_a_backlog_of_exactly_max_backlog_is_handed_out_whole():
    """max_backlog ticks due at once are all handed out; one more is an overrun that skips one tick."""
    s = TickSchedule(P, 5)
    s.start(0, next_tick=1)
    assert list(s.due(5 * P)) == [1, 2, 3, 4, 5]
    assert (s.overruns, s.skipped) == (0, 0)
    assert list(s.due(11 * P)) == [6, 7, 8, 9, 10]    # 6 ticks due, 6 > 5: one skipped
    assert (s.overruns, s.skipped) == (1, 1)
    assert s.stamp_ns(10) == 11 * P


def test_two_ticks_due_at_once_are_both_handed_out():
    s = TickSchedule(P, 5)
    s.start(0, next_tick=1)
    assert list(s.due(2 * P)) == [1, 2]
    assert list(s.due(4 * P + 1)) == [3, 4]
    assert (s.overruns, s.skipped) == (0, 0)


def test_a_call_before_the_next_ticks_time_hands_out_nothing_and_keeps_the_count():
    """Ticks before `next_tick` count as handed out: a call that comes before tick `next_tick` is due
    returns nothing and does not hand the earlier ticks out later."""
    s = TickSchedule(P, 10)
    s.start(0, next_tick=5)
    assert list(s.due(0)) == []
    assert list(s.due(3 * P)) == []
    assert s.next_tick == 5
    assert list(s.due(5 * P)) == [5]


def test_start_on_timer_puts_the_tick_lead_ns_before_the_call():
    """With lead_ns, tick `next_tick` is stamped `lead_ns` before the timer's next call."""
    s = TickSchedule(P, 10)
    s.start_on_timer(next_call_ns=1_000_000_000, next_tick=3, lead_ns=250_000)
    assert s.stamp_ns(3) == 1_000_000_000 - 250_000
    assert s.origin_ns == 1_000_000_000 - 250_000 - 3 * P
    assert list(s.due(1_000_000_000)) == [3]
