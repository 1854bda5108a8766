"""The controller's input checks, step scheduling and failsafe, driven by plain numbers (no DDS, no node)."""

import math

import pytest

from heli_control.failsafe import ENGAGE, NEUTRAL, RECOVER, STEP, Failsafe
from heli_control.input_checks import REPEAT, InputChecker
from heli_control.step_schedule import LockstepPairing, RealtimeSchedule

MS = 1_000_000
PERIOD = 2 * MS                      # 500 Hz
ZERO = (0.0, 0.0, 0.0)


def sine(t, a=(0.1, 0.15, 0.2), w=0.5):
    """A C^3 reference sample (eta_r, eta_r_dot, eta_r_ddot) at t seconds."""
    return ([x * math.sin(w * t) for x in a], [x * w * math.cos(w * t) for x in a],
            [-x * w * w * math.sin(w * t) for x in a])


def checker(repeats_allowed=False, limit=0.02, window=0.25):
    log = []
    c = InputChecker(repeats_allowed, limit, window, on_refuse=lambda kind, text: log.append((kind, text)))
    return c, log


# ----- input checks -----

def test_accepted_inputs_return_their_stamp_and_count_nothing():
    c, log = checker()
    for k in range(1, 6):
        assert c.measurement(k * PERIOD, (0.1, 0.2, 0.3), ZERO) == k * PERIOD
        assert c.reference(k * PERIOD, *sine(k * PERIOD * 1e-9)) == k * PERIOD
    assert not any(c.refused.values()) and not log
    assert (c.measurement_ns, c.reference_ns) == (5 * PERIOD, 5 * PERIOD)


@pytest.mark.parametrize('field', [0, 1])
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_non_finite_measurement_field_is_refused(field, value):
    c, log = checker()
    arrays = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    arrays[field][2] = value
    assert c.measurement(PERIOD, *arrays) is None
    assert c.refused['non_finite'] == 1 and c.measurement_ns is None
    assert log == [('non_finite', 'dropped a measurement with a non-finite field (1 non_finite so far)')]


def test_non_finite_reference_acceleration_is_refused():
    c, log = checker()
    eta, rate, acc = sine(0.002)
    acc[0] = math.nan
    assert c.reference(PERIOD, eta, rate, acc) is None
    assert c.refused['non_finite'] == 1 and c.reference_ns is None


def test_out_of_order_and_duplicate_stamps():
    c, log = checker()
    assert c.measurement(10 * PERIOD, ZERO, ZERO) == 10 * PERIOD
    assert c.measurement(9 * PERIOD, ZERO, ZERO) is None
    assert c.measurement(10 * PERIOD, ZERO, ZERO) is None
    assert c.refused['out_of_order'] == 1 and c.refused['duplicate'] == 1
    assert log[0] == ('out_of_order', 'dropped a measurement stamped 18000000 ns, older than the newest accepted '
                      '20000000 ns (1 out_of_order so far)')
    assert log[1] == ('duplicate', 'dropped a measurement with the same stamp as the previous one (20000000 ns) '
                      '(1 duplicate so far)')
    assert c.measurement_ns == 10 * PERIOD


def test_malformed_input_is_counted_and_reported_with_its_reason():
    c, log = checker()
    c.malformed('reference', 'heli_msgs/msg/AttitudeReference: 10 bytes, too short for a header')
    assert c.refused['malformed'] == 1 and sum(c.refused.values()) == 1
    assert log == [('malformed', 'dropped a reference that is not a message of its type: heli_msgs/msg/'
                    'AttitudeReference: 10 bytes, too short for a header (1 malformed so far)')]


def test_lockstep_repeat_is_handed_back_not_counted():
    c, log = checker(repeats_allowed=True)
    assert c.measurement(PERIOD, ZERO, ZERO) == PERIOD
    assert c.measurement(PERIOD, ZERO, ZERO) is REPEAT
    assert c.reference(PERIOD, *sine(0.002)) == PERIOD
    assert c.reference(PERIOD, *sine(0.002)) is REPEAT
    assert not any(c.refused.values()) and not log


def test_crashed_plant_measurement_is_refused_before_anything_else():
    c, log = checker()
    assert c.measurement(PERIOD, (math.nan,) * 3, ZERO, crashed=True, tick=42) is None
    assert c.refused == {'non_finite': 0, 'out_of_order': 0, 'duplicate': 0, 'reference_jump': 0, 'crashed': 1,
                         'malformed': 0}
    assert 'crashed plant (tick 42)' in log[0][1]


def test_reference_jump_beyond_the_limit_is_refused_and_the_prediction_kept():
    c, log = checker(limit=0.02)
    assert c.reference(PERIOD, *sine(0.002)) == PERIOD
    eta, rate, acc = sine(0.004)
    eta[2] += 0.021
    assert c.reference(2 * PERIOD, eta, rate, acc) is None
    assert c.refused['reference_jump'] == 1 and c.reference_ns == PERIOD
    assert log[0][1].startswith('dropped a reference that jumps on axis 2:')
    assert '(limit 0.02)' in log[0][1]
    # A rate jump counts too; a smooth sample after it is accepted (predicted from the last accepted one).
    eta, rate, acc = sine(0.004)
    rate[0] -= 0.05
    assert c.reference(2 * PERIOD, eta, rate, acc) is None
    assert c.reference(2 * PERIOD, *sine(0.004)) == 2 * PERIOD
    assert c.refused['reference_jump'] == 2


def test_reference_jump_inside_the_limit_and_after_a_long_gap_is_accepted():
    c, _ = checker(limit=0.02, window=0.25)
    assert c.reference(PERIOD, *sine(0.002)) == PERIOD
    eta, rate, acc = sine(0.004)
    eta[1] += 0.019
    assert c.reference(2 * PERIOD, eta, rate, acc) == 2 * PERIOD
    # 0.3 s later (beyond the window): no prediction is trusted over such a gap.
    eta, rate, acc = sine(0.304)
    eta[0] += 1.0
    assert c.reference(152 * PERIOD, eta, rate, acc) == 152 * PERIOD
    # check_jump False (the caller's failsafe) accepts a jump too.
    eta, rate, acc = sine(0.306)
    eta[0] -= 1.0
    assert c.reference(153 * PERIOD, eta, rate, acc, check_jump=False) == 153 * PERIOD
    assert c.refused['reference_jump'] == 0


# ----- lockstep pairing -----

def test_lockstep_pairs_by_stamp_in_either_order_and_answers_once():
    p = LockstepPairing()
    assert p.due() is None
    p.add_measurement(1, PERIOD, 'm1')
    assert p.due() is None                      # no reference of that stamp yet
    p.add_reference(PERIOD, 'r1')
    assert p.due() == (PERIOD, 'm1', 'r1')
    p.answered('c1')
    assert p.due() is None and p.repeat() == 'c1'
    p.add_reference(2 * PERIOD, 'r2')           # reference first this time
    assert p.due() is None and p.repeat() == 'c1'
    p.add_measurement(2, 2 * PERIOD, 'm2')
    assert p.repeat() is None
    assert p.due() == (2 * PERIOD, 'm2', 'r2')
    p.answered('c2')
    p.reset()                                   # activation: the newest pair is due again
    assert p.repeat() is None and p.due() == (2 * PERIOD, 'm2', 'r2')


def test_lockstep_keeps_only_the_newest_references():
    p = LockstepPairing(keep_references=4)
    for k in range(10):
        p.add_reference(k * PERIOD, f'r{k}')
    p.add_measurement(5, 5 * PERIOD, 'm5')
    assert p.due() is None
    p.add_measurement(6, 6 * PERIOD, 'm6')
    assert p.due() == (6 * PERIOD, 'm6', 'r6')


# ----- realtime schedule -----

def test_realtime_steps_on_every_measurement_of_a_stream_at_the_rate():
    s = RealtimeSchedule(PERIOD, 20 * MS)
    jitter = [0, 300_000, -400_000, 100_000, 450_000, -450_000] * 20
    assert all(s.due(k * PERIOD + j) for k, j in enumerate(jitter))
    assert (s.decimated, s.missed_ticks, s.skipped_behind) == (0, 0, 0)


def test_realtime_decimates_a_twice_faster_stream_onto_the_grid():
    s = RealtimeSchedule(10 * MS, 20 * MS)      # 100 Hz control, 200 Hz measurements
    stepped = [k for k in range(200) if s.due(k * 5 * MS)]
    assert stepped == list(range(0, 200, 2))
    assert s.decimated == 100 and s.missed_ticks == 0


def test_realtime_counts_missed_ticks_and_restarts_the_grid_after_a_gap():
    s = RealtimeSchedule(PERIOD, 20 * MS)
    assert s.due(0) and s.due(PERIOD)
    assert s.due(5 * PERIOD + 100_000)          # ticks 2, 3, 4 lost
    assert s.missed_ticks == 3
    assert not s.due(5 * PERIOD + 1_000_000)    # half a period later: decimated
    assert s.due(6 * PERIOD + 100_000)          # the grid goes on from the restart
    assert s.decimated == 1


def test_realtime_backlog_is_held_until_the_watchdog_tick_and_only_its_newest_stepped_on():
    s = RealtimeSchedule(PERIOD, 20 * MS)
    now = 1_000 * MS
    backlog = [now - 100 * MS + k * PERIOD for k in range(1, 21)]
    assert [s.offer(stamp, now + k * 100_000) for k, stamp in enumerate(backlog)] == [False] * 20
    assert s.skipped_behind == 19 and s.pending_ns == backlog[-1]
    assert s.take_pending() is None             # replaced since the previous tick: the queue may go on
    assert s.take_pending() == backlog[-1] and s.take_pending() is None
    assert s.due(backlog[-1])


def test_realtime_backlog_delivered_between_watchdog_ticks_waits_at_most_max_lag_of_ticks():
    """A SingleThreadedExecutor's order: a watchdog tick between every two backlog samples. The step
    waits while the samples catch up, at most 10 ticks (max_lag 20 ms / 2 ms): two steps for 20."""
    s = RealtimeSchedule(PERIOD, 20 * MS)
    now = 1_000 * MS
    stamps = [now - 100 * MS + k * PERIOD for k in range(1, 21)]
    stepped = []
    for stamp in stamps:
        assert not s.offer(stamp, now)
        stepped.append(s.take_pending())
    assert [i for i, v in enumerate(stepped) if v is not None] == [10]
    assert stepped[10] == stamps[10]
    assert s.take_pending() == stamps[-1]


def test_realtime_steadily_lagging_stream_is_stepped_on_at_every_tick():
    """Every sample 30 ms old on arrival (between max_lag and twice it), one per period (no catching up):
    the watchdog tick steps on the newest each time instead of waiting for a quiet tick that never comes."""
    s = RealtimeSchedule(PERIOD, 20 * MS)
    stamps = [k * PERIOD for k in range(1, 51)]
    stepped = []
    for stamp in stamps:
        assert not s.offer(stamp, stamp + 30 * MS + (stamp // PERIOD % 3) * 100_000)
        stepped.append(s.take_pending())
    assert stepped[1:] == stamps[1:]            # the first one opens the backlog: it waits one tick
    assert s.skipped_behind == 1


def test_realtime_deep_steady_lag_is_stepped_on_every_max_lag_of_ticks():
    """Every sample 50 ms old (beyond twice max_lag, like a deep backlog): the step waits 10 ticks, then
    takes the newest, so the controller slows down but does not fall silent."""
    s = RealtimeSchedule(PERIOD, 20 * MS)
    stepped = []
    for k in range(1, 45):
        assert not s.offer(k * PERIOD, k * PERIOD + 50 * MS)
        stepped.append(s.take_pending())
    assert [i for i, v in enumerate(stepped) if v is not None] == [10, 21, 32, 43]


def test_realtime_fresh_measurement_replaces_a_pending_backlog_sample():
    s = RealtimeSchedule(PERIOD, 20 * MS)
    now = 1_000 * MS
    assert not s.offer(now - 30 * MS, now)
    assert s.offer(now - 20 * MS, now)          # exactly max_lag old: fresh, stepped on at once
    assert s.skipped_behind == 1 and s.take_pending() is None
    s.max_lag_ns = 5 * MS                       # a run-time change of max_measurement_lag
    assert not s.offer(now - 6 * MS, now) and s.pending_ns == now - 6 * MS
    s.restart()
    assert s.take_pending() is None


def test_realtime_restart_forgets_the_grid():
    s = RealtimeSchedule(PERIOD, 20 * MS)
    assert s.offer(0, 0)
    assert s.due(0)
    s.restart()
    assert s.due(PERIOD // 2) and s.missed_ticks == 0 and s.decimated == 0


# ----- failsafe -----

TIMEOUT = 200 * MS


def running_failsafe(start=1_000 * MS):
    """A failsafe activated 1 s before `start`, both inputs fresh at start, the watchdog called at start."""
    f = Failsafe(PERIOD, TIMEOUT)
    f.activate(start - 1_000 * MS)
    f.received('reference', start)
    assert f.on_measurement(start) is STEP
    assert f.watchdog(start) is None
    return f, start


def test_failsafe_engages_the_first_watchdog_call_past_the_timeout_then_neutral_every_call():
    f, t = running_failsafe()
    calls = [t + k * PERIOD for k in range(1, 151)]
    verdicts = []
    for now in calls:
        f.received('reference', now)            # the reference goes on, the measurement stopped at t
        verdicts.append(f.watchdog(now))
    first = verdicts.index(ENGAGE)
    assert calls[first] - t == TIMEOUT + PERIOD  # the first call with the measurement older than 200 ms
    assert verdicts[:first] == [None] * first and set(verdicts[first + 1:]) == {NEUTRAL}
    assert f.engaged
    assert f.describe_stale(calls[first]) == 'no accepted measurement for 0.202 s (input_timeout 0.2 s)'


def watch_until(f, start, end):
    """Watchdog calls every period from start (exclusive) to end (inclusive); the verdicts."""
    return [f.watchdog(now) for now in range(start + PERIOD, end + 1, PERIOD)]


def test_failsafe_recovers_on_a_measurement_with_a_fresh_reference():
    f, t = running_failsafe()
    now = t + TIMEOUT + PERIOD
    assert watch_until(f, t, now)[-1] is ENGAGE
    assert f.on_measurement(now + PERIOD) is None    # the reference is stale too: no step, still engaged
    assert f.engaged and f.watchdog(now + 2 * PERIOD) is NEUTRAL
    f.received('reference', now + 3 * PERIOD)
    assert f.on_measurement(now + 3 * PERIOD) is RECOVER
    assert not f.engaged and f.on_measurement(now + 4 * PERIOD) is STEP
    assert f.watchdog(now + 4 * PERIOD) is None


def test_failsafe_never_received_inputs_and_grace_after_activation():
    f = Failsafe(PERIOD, TIMEOUT)
    f.activate(0)
    assert f.watchdog(TIMEOUT) is None               # within the timeout after activation: no failsafe
    assert f.watchdog(TIMEOUT + PERIOD) is ENGAGE
    assert f.describe_stale(TIMEOUT + PERIOD) == ('no accepted measurement, no accepted reference '
                                                  '(start_timeout 0.2 s)')


def test_failsafe_waits_start_timeout_for_inputs_that_never_came_then_timeout():
    """Streams that start after the controller (a launch) are waited for start_timeout; once an input has
    come, its silence engages after timeout as before."""
    start = 2000 * MS
    f = Failsafe(PERIOD, TIMEOUT, start)
    f.activate(0)
    t = 0
    while t < start:                                 # nothing yet for start_timeout: no failsafe
        t += PERIOD
        assert f.watchdog(t) is None or t > start, t
    f.received('measurement', start - PERIOD)       # the measurement came, never the reference
    assert f.watchdog(start) is None
    assert f.watchdog(start + PERIOD) is ENGAGE
    assert f.describe_stale(start + PERIOD) == 'no accepted reference (start_timeout 2 s)'
    g = Failsafe(PERIOD, TIMEOUT, start)
    g.activate(0)
    g.received('measurement', 10 * MS)
    g.received('reference', 10 * MS)
    assert g.on_measurement(10 * MS) is STEP          # both flow: the usual timeout from now on
    assert g.watchdog(10 * MS + TIMEOUT) is None and g.watchdog(10 * MS + TIMEOUT + PERIOD) is ENGAGE


def test_failsafe_defers_one_check_after_a_stall_of_its_own_process():
    f, t = running_failsafe()
    stalled = t + 500 * MS                           # the previous watchdog call was 0.5 s ago
    assert f.watchdog(stalled) is None and f.own_stalls == 1 and not f.engaged
    assert f.watchdog(stalled + PERIOD) is ENGAGE    # nothing arrived meanwhile: stale, fail safe
    assert f.own_stalls == 1
    # A stall shorter than max(5 periods, timeout / 2) is an ordinary late call.
    g, t = running_failsafe()
    assert g.watchdog(t + 99 * MS) is None and g.own_stalls == 0


def test_failsafe_timeout_changes_at_run_time_and_deactivation_clears_it():
    f, t = running_failsafe()
    f.timeout_ns = 50 * MS
    f.received('reference', t + 26 * PERIOD)
    verdicts = watch_until(f, t, t + 26 * PERIOD)
    assert verdicts.index(ENGAGE) == 25              # the first call with no measurement for over 50 ms
    f.deactivate()
    assert not f.engaged


def test_only_the_held_initial_state_restarts_t0():
    from heli_control.step_schedule import restarts_t0
    assert restarts_t0(0)
    assert not any(restarts_t0(tick) for tick in (1, 2, 500, 2**40))


# ----- the failsafe at its boundaries (each rule one nanosecond either side) -----
# Times start at an odd offset: with inputs at 0 ns an arithmetic slip (now + t instead of now - t, now ^ t)
# would give the same ages.
T = 1_234_567_891


def _fresh(f, now):
    f.received('measurement', now)
    f.received('reference', now)


def test_a_new_failsafe_is_disengaged_and_counts_nothing():
    f = Failsafe(PERIOD, TIMEOUT)
    assert (f.engaged, f.own_stalls, f.received_ns) == (False, 0, {'measurement': None, 'reference': None})
    assert f.watchdog(T) is None and not f.engaged     # not activated: never engages


def test_an_input_is_stale_one_nanosecond_after_the_timeout():
    f = Failsafe(PERIOD, TIMEOUT)
    _fresh(f, T)
    assert f.stale(T + TIMEOUT) == {}
    assert f.stale(T + TIMEOUT + 1) == {'measurement': TIMEOUT + 1, 'reference': TIMEOUT + 1}
    assert f.on_measurement(T + TIMEOUT) is STEP         # the reference exactly input_timeout old: usable
    f.received('reference', T)
    assert f.on_measurement(T + TIMEOUT + 1) is None     # one nanosecond older: stale


def test_no_failsafe_before_input_timeout_has_passed_since_activation():
    f = Failsafe(PERIOD, TIMEOUT)
    f.activate(T)                                        # nothing ever received: stale at once
    for now in range(T + PERIOD, T + TIMEOUT + 1, PERIOD):
        assert f.watchdog(now) is None, now
    assert f.watchdog(T + TIMEOUT + 1) is ENGAGE and f.engaged
    assert f.watchdog(T + TIMEOUT + 1 + PERIOD) is NEUTRAL
    f.deactivate()
    assert not f.engaged


@pytest.mark.parametrize('timeout', [TIMEOUT, 4 * MS], ids=['half_timeout', 'five_periods'])
def test_a_stall_of_its_own_is_a_gap_longer_than_five_periods_or_half_the_timeout(timeout):
    """The watchdog's own stall threshold is max(5 periods, timeout / 2): a gap of exactly that is a
    normal (late) call, one nanosecond more a stall of its own process (counted; no failsafe then)."""
    threshold = max(5 * PERIOD, timeout // 2)
    f = Failsafe(PERIOD, timeout)
    f.activate(T)
    assert f.watchdog(T + 10 * timeout) is ENGAGE      # first call: no previous call to stall from
    start = T + 20 * timeout
    g = Failsafe(PERIOD, timeout)
    g.activate(T)
    _fresh(g, start + threshold)
    g.watchdog(start)
    assert g.watchdog(start + threshold) is None and g.own_stalls == 0
    h = Failsafe(PERIOD, timeout)
    h.activate(T)
    _fresh(h, start)
    assert h.watchdog(start) is None
    stalled = start + threshold + 1
    assert h.watchdog(stalled) is None and h.own_stalls == 1 and not h.engaged
    # The next call, on time, judges the inputs again: stale by then, so the failsafe engages.
    assert h.watchdog(max(stalled + PERIOD, start + timeout + 1)) is ENGAGE and h.own_stalls == 1


# ----- input checks, field by field and at the jump limit -----

@pytest.mark.parametrize('index', range(6))
def test_a_nan_in_any_field_of_a_measurement_is_refused(index):
    c, _ = checker()
    values = [0.1, 0.2, 0.3, 0.01, 0.02, 0.03]
    values[index] = math.nan
    assert c.measurement(T, values[:3], values[3:]) is None and c.refused['non_finite'] == 1


@pytest.mark.parametrize('index', range(9))
def test_a_nan_in_any_field_of_a_reference_is_refused(index):
    c, _ = checker()
    values = [0.1, 0.2, 0.3, 0.01, 0.02, 0.03, -0.1, -0.2, -0.3]
    values[index] = math.nan
    assert c.reference(T, values[:3], values[3:6], values[6:]) is None and c.refused['non_finite'] == 1


PREV = ([0.1, -0.2, 0.3], [1.0, -2.0, 3.0], [50.0, -60.0, 70.0])
DT_NS = 4 * MS
LIMIT = 1e-3


def _predicted(dt):
    eta, rate, acc = PREV
    return ([e + dt * r + 0.5 * dt * dt * a for e, r, a in zip(eta, rate, acc)],
            [r + dt * a for r, a in zip(rate, acc)])


@pytest.mark.parametrize('axis', range(3))
@pytest.mark.parametrize('quantity', ['angle', 'rate'])
def test_the_jump_limit_is_about_the_second_order_prediction(axis, quantity):
    """A reference is compared with eta + dt eta_dot + dt^2/2 eta_ddot and eta_dot + dt eta_ddot of the
    previous accepted one: within the limit it is accepted, beyond it refused, on each axis and quantity."""
    angle, rate = _predicted(DT_NS * 1e-9)
    for offset, accepted in ((0.9 * LIMIT, True), (-0.9 * LIMIT, True), (1.1 * LIMIT, False), (-1.1 * LIMIT, False)):
        c, _ = checker(limit=LIMIT, window=1.0)
        assert c.reference(T, *PREV) == T
        sample = [list(angle), list(rate)]
        sample[0 if quantity == 'angle' else 1][axis] += offset
        verdict = c.reference(T + DT_NS, sample[0], sample[1], PREV[2])
        assert (verdict == T + DT_NS) is accepted and c.refused['reference_jump'] == (not accepted), offset


def test_the_jump_check_spans_input_timeout_and_no_longer():
    """Over a gap up to jump_window_s the check applies; one nanosecond longer it is skipped (the failsafe
    and its reset handle such a gap)."""
    far = ([1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    c, _ = checker(limit=LIMIT, window=0.25)
    c.reference(T, *PREV)
    assert c.reference(T + 250 * MS, *far) is None and c.refused['reference_jump'] == 1
    c, _ = checker(limit=LIMIT, window=0.25)
    c.reference(T, *PREV)
    assert c.reference(T + 250 * MS + 1, *far) == T + 250 * MS + 1


# ----- the realtime schedule's backlog rules at their boundaries -----

LAG = 20 * MS


def _backlog(first_age, second_age):
    """A schedule holding a backlog sample of `first_age` (deferred once at a watchdog tick), then
    offered a second one of `second_age`."""
    s = RealtimeSchedule(PERIOD, LAG)
    assert s.offer(T, T + first_age) is False
    assert s.take_pending() is None                 # the first backlog sample: the queue may still come
    assert s.offer(T + PERIOD, T + PERIOD + second_age) is False
    return s


def test_a_sample_older_than_max_lag_by_one_nanosecond_is_a_backlog_sample():
    s = RealtimeSchedule(PERIOD, LAG)
    assert s.offer(T, T + LAG) is True and s.pending_ns is None
    assert s.offer(T + PERIOD, T + PERIOD + LAG + 1) is False and s.pending_ns == T + PERIOD


def test_a_backlog_is_still_catching_up_while_each_sample_is_younger_by_more_than_a_quarter_period():
    steady = _backlog(LAG + 5 * MS, LAG + 5 * MS - PERIOD // 4)
    assert steady.take_pending() == T + PERIOD and steady.skipped_behind == 1
    catching_up = _backlog(LAG + 5 * MS, LAG + 5 * MS - PERIOD // 4 - 1)
    assert catching_up.take_pending() is None and catching_up.pending_ns == T + PERIOD


def test_a_sample_twice_max_lag_old_counts_as_catching_up_whatever_its_predecessor():
    at_limit = _backlog(2 * LAG, 2 * LAG)
    assert at_limit.take_pending() == T + PERIOD
    beyond = _backlog(2 * LAG + 1, 2 * LAG + 1)
    assert beyond.take_pending() is None


def test_a_pending_step_waits_at_most_max_lag_worth_of_ticks():
    s = RealtimeSchedule(PERIOD, LAG)
    waits = 0
    for k in range(40):
        s.offer(T + k * PERIOD, T + k * PERIOD + 3 * LAG)    # every sample catching up (older than 2 lags)
        if s.take_pending() is not None:
            break
        waits += 1
    assert waits == LAG // PERIOD == 10
    assert s.take_pending() is None and s.pending_ns is None
