"""heli_common.schedule.TickSchedule: grid ticks handed out once each, late calls catching up, stalls
skipped with the grid moved on."""

import pytest

from heli_common.schedule import TickSchedule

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
