"""heli_testing.host_starvation: run-queue wait read from /proc; which failures starvation explains, on
synthetic samples (a stall inside the failure's window and of its size explains it, one outside it or
smaller does not; a steal share explains a shortfall of at most that share; a sample partly outside the
window counts pro rata; a test's observers are never evidence). heli_testing.retry_policy: no retry
without the evidence of its kind, and a defective flight fails rather than skips. heli_testing.verdicts and
conftest.py: every retry and every test not judged counted, the session failed when more than one
real-time test ended not judged."""

import os
import pathlib
import re
import subprocess
import sys
import time

import pytest

from heli_testing import verdicts
from heli_testing.host_starvation import (
    EXPLAINS_SHARE,
    Failure,
    Sample,
    StarvationWatch,
    StealSample,
    activity,
    blocked,
    cpu_steal,
    excess_share,
    explain,
    judge,
    run_queue,
    slow_host,
    stream_short,
    sustained,
)
from heli_testing.retry_policy import (
    FAIL,
    KINDS,
    NOT_JUDGED,
    RETRY,
    decide,
    decide_starved,
    observer_loss,
    published_between,
)


def test_run_queue_reads_this_process_and_none_for_a_gone_one():
    on_cpu, waiting = run_queue(os.getpid())
    assert on_cpu > 0 and waiting >= 0
    assert run_queue(2 ** 31 - 1) is None
    steal, total = cpu_steal()
    assert 0 <= steal <= total and total > 0


def test_watch_measures_a_share_per_process_and_names_those_over_the_threshold():
    watch = StarvationWatch(lambda: {'self': os.getpid()}, interval=0.05, threshold=-1.0,
                            steal_threshold_percent=101.0)
    deadline = time.monotonic() + 0.4
    while time.monotonic() < deadline:
        pass                         # busy: the watch samples a thread that is on a CPU or waiting for one
    watch.stop()
    assert 0.0 <= watch.worst['self'] <= 1.0
    assert watch.evidence() == [f"self waited for a CPU {100 * watch.worst['self']:.0f} % of a 0.05 s interval"]
    watch.threshold = 1.0            # no share exceeds the whole interval
    assert watch.evidence() == []


def test_a_process_that_appears_later_is_watched_from_then_on():
    pids = {}
    watch = StarvationWatch(lambda: pids, interval=0.05)
    time.sleep(0.12)
    assert watch.worst == {}
    pids['self'] = os.getpid()
    time.sleep(0.2)
    watch.stop()
    assert set(watch.worst) == {'self'}


# ----- explain: synthetic samples -----


MS = 1_000_000
INTERVAL_NS = 50 * MS


def samples(name, waits_ms, start_ns=0):
    """Consecutive 50 ms samples of `name` from `start_ns`, waiting waits_ms[i] ms in the i-th."""
    return [Sample(name, start_ns + i * INTERVAL_NS, start_ns + (i + 1) * INTERVAL_NS, int(w * MS))
            for i, w in enumerate(waits_ms)]


def quiet_with_stall(at_ms, stall_ms, name='rise_controller', length_ms=10_000):
    """A 10 s flight of 50 ms samples, 2 ms of waiting in each, and `stall_ms` waited from `at_ms` on."""
    waits = [2.0] * (length_ms // 50)
    left, i = stall_ms, at_ms // 50
    while left > 0:
        waits[i] = min(50.0, left)
        left -= waits[i]
        i += 1
    return samples(name, waits) + samples('plant_simulator', [2.0] * (length_ms // 50))


# A failsafe at 5.0 s with input_timeout 0.25 s: its window is the timeout before the first neutral command.
FAILSAFE = Failure('failsafe', 4_740 * MS, 5_000 * MS, 0.25)


def test_a_stall_inside_the_window_of_its_size_explains_the_failure():
    verdict = explain(FAILSAFE, quiet_with_stall(4_750, 250))
    assert verdict.explained
    # The span is the gap and a sample either side: seven 50 ms samples, the stall and 2 x 2 ms.
    assert verdict.evidence == ['rise_controller waited for a CPU 254 ms within 0.35 s of the window']
    assert 'plant_simulator 14 ms' in verdict.seen and 'needs 225 ms' in verdict.seen


def test_a_stall_outside_the_window_does_not():
    for at_ms in (3_000, 5_300, 9_000):           # before the window, just after it, long after
        verdict = explain(FAILSAFE, quiet_with_stall(at_ms, 300))
        assert not verdict.explained, (at_ms, verdict)
        assert verdict.evidence == []
        assert 'rise_controller' in verdict.seen


def test_a_small_stall_inside_the_window_does_not():
    verdict = explain(FAILSAFE, quiet_with_stall(4_750, 200))    # 200 ms: less than 0.9 of the 250 ms gap
    assert not verdict.explained
    assert 'rise_controller 206 ms' in verdict.seen
    assert explain(FAILSAFE, quiet_with_stall(4_750, 230)).explained


def test_waiting_spread_over_a_long_window_does_not_add_up_to_a_stall():
    # 40 % of every 50 ms over 10 s (4 s waited in all): within any 0.35 s span, 140 ms.
    spread = samples('sensor_noise', [20.0] * 200)
    rate = Failure('measured_state short of 125 messages', 0, 10_000 * MS, 0.25)
    verdict = explain(rate, spread)
    assert not verdict.explained and 'sensor_noise 140 ms' in verdict.seen
    # The same total in one place is a stall.
    assert explain(rate, quiet_with_stall(6_000, 250, 'sensor_noise')).explained


def test_only_the_named_processes_count():
    stall = quiet_with_stall(4_750, 250)
    assert not explain(FAILSAFE._replace(processes=('plant_simulator',)), stall).explained
    assert explain(FAILSAFE._replace(processes=('rise_controller',)), stall).explained


def test_host_steal_of_the_gap_size_in_the_window_explains():
    steal = [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, (48 if 95 <= i < 100 else 1) * MS)
             for i in range(200)]
    verdict = explain(FAILSAFE, quiet_with_stall(0, 0), steal)
    assert verdict.explained and verdict.evidence == [
        'the VM host took 242 ms of every CPU within 0.35 s of the window']
    assert not explain(FAILSAFE._replace(start_ns=8_000 * MS, end_ns=8_260 * MS), [], steal).explained


def steady_steal(per_interval_ms, n=200):
    """n consecutive 50 ms steal samples, `per_interval_ms` of every CPU taken in each."""
    return [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, int(per_interval_ms * MS)) for i in range(n)]


def test_a_steal_share_explains_a_shortfall_of_at_most_that_share():
    # 10 % of every CPU over 10 s (5 ms of every 50 ms): a stream 5 % short is explained, one 12 % short not.
    ten = steady_steal(5)
    five = stream_short('servo_command: 475.0 Hz', 0, 10_000 * MS, 0.5, ('rise_controller',))
    twelve = stream_short('servo_command: 440.0 Hz', 0, 10_000 * MS, 1.2, ('rise_controller',))
    assert five.shortfall_share() == 0.05 and twelve.shortfall_share() == 0.12
    verdict = explain(five, [], ten)
    assert verdict.explained and verdict.evidence == [
        "the VM host took 1000 ms of every CPU over the 10.00 s window (10.0 %: at least 10 % and the failure's "
        '5.0 % shortfall)']
    verdict = explain(twelve, [], ten)
    assert not verdict.explained and verdict.evidence == []
    assert verdict.seen.endswith('host steal over the 10.00 s window 10.0 % against a shortfall of 12.0 %')
    # 15 % explains the 12 %; under the floor of 10 % (normal flights see up to 5 %) nothing is explained,
    # however small the shortfall.
    assert explain(twelve, [], steady_steal(7.5)).explained
    tiny = stream_short('servo_command: 498.0 Hz', 0, 10_000 * MS, 0.04)
    assert not explain(tiny, [], steady_steal(4.5)).explained


def test_host_steal_of_a_quarter_of_every_cpu_no_longer_explains_any_pause():
    # 45 % of every 50 ms from 4 s to 6 s, a stream that lost 1.86 s of a 2 s window (93 % short): a quarter
    # of every CPU used to explain any pause over a second; now the steal share must match the shortfall.
    rate = stream_short('true_state at 35 Hz', 4_000 * MS, 6_000 * MS, 1.86)
    steal = [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, (22.5 if 80 <= i < 120 else 0) * MS)
             for i in range(200)]
    verdict = explain(rate, [], steal)
    assert not verdict.explained
    assert 'host steal over the 2.00 s window 45.0 % against a shortfall of 93.0 %' in verdict.seen
    # The same steal explains a stream 40 % short over that window.
    assert explain(rate._replace(gap_s=0.8), [], steal).evidence == [
        "the VM host took 900 ms of every CPU over the 2.00 s window (45.0 %: at least 10 % and the failure's "
        '40.0 % shortfall)']
    # A single pause ('pause') is explained by steal only of its own size within its span.
    assert not explain(Failure('a failsafe', 4_000 * MS, 4_250 * MS, 0.25), [], steal).explained


def test_host_steal_spread_over_the_window_explains_a_short_stream_only():
    # servo_command 114 messages short over 10 s (a 0.229 s span, 2.3 %), the host taking 15 % of every 50 ms:
    # 1.5 s of every CPU over the window, never 0.9 of the gap within 0.33 s.
    short = stream_short('servo_command: 488.6 Hz', 0, 10_000 * MS, 0.229, ('rise_controller',))
    assert short.kind == 'pauses' and short.gap_s == 0.229 and short.processes == ('rise_controller',)
    verdict = explain(short, [], steady_steal(7.5))
    assert verdict.explained and verdict.evidence == [
        "the VM host took 1500 ms of every CPU over the 10.00 s window (15.0 %: at least 10 % and the failure's "
        '2.3 % shortfall)']
    # The same failure as one pause is not explained by it.
    assert not explain(short._replace(kind='pause'), [], steady_steal(7.5)).explained
    # Less than a tenth of every CPU, as normal flights see (0.1-5 %), explains nothing.
    assert not explain(short, [], steady_steal(4.5)).explained
    # More missing than the steal's share: not the host's.
    assert not explain(short._replace(gap_s=1.6), [], steady_steal(7.5)).explained
    # An interval half inside the window counts half its steal: 15 ms there stand for the 7.5 ms inside.
    half = [StealSample(-25 * MS, 25 * MS, 15 * MS)] + steady_steal(7.5)[1:]
    assert explain(short, [], half).evidence[0].startswith('the VM host took 1500 ms of every CPU')


def test_a_slow_host_explains_tracking_only_by_steal_of_the_errors_share_beyond_its_bound():
    # Tracking beyond its bound with the loop's longest stall 34 ms: a process waiting that long in one place
    # is normal (NORMAL_WAIT_S) and explains nothing; steal over the window explains the share of the error
    # beyond the bound, and no more: yaw 0.28 deg against 0.25 is 10.7 % beyond it, 0.35 deg 28.6 %.
    assert excess_share((0.28, 0.1), (0.25, 0.2)) == pytest.approx(0.03 / 0.28)
    assert excess_share((0.1, 0.1), (0.25, 0.2)) == 0.0
    assert excess_share((float('nan'),), (0.25,)) == 1.0
    near = slow_host('yaw: max |e1| 0.28 deg', 0, 10_000 * MS, 0.034, excess_share((0.28,), (0.25,)))
    far = slow_host('yaw: max |e1| 0.35 deg', 0, 10_000 * MS, 0.034, excess_share((0.35,), (0.25,)))
    assert near.kind == 'slow_host' and near.processes is None
    assert not explain(near, quiet_with_stall(5_000, 250, 'rise_controller')).explained
    burst = [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, (48 if i == 100 else 0) * MS) for i in range(200)]
    assert not explain(near, [], burst).explained      # 48 ms stolen at once: 0.5 % of the window
    assert explain(near, [], steady_steal(7.5)).evidence == [
        "the VM host took 1500 ms of every CPU over the 10.00 s window (15.0 %: at least 10 % and the failure's "
        '10.7 % shortfall)']
    assert not explain(near, [], steady_steal(5)).explained    # 10 % < 10.7 %
    assert not explain(far, [], steady_steal(7.5)).explained   # 15 % < 28.6 %: any size is no longer excused
    assert explain(far, [], steady_steal(15)).explained        # 30 %
    assert not explain(near, [], steady_steal(2.5)).explained
    with pytest.raises(ValueError, match="failure kind: expected one of pause, pauses, slow_host, got 'spread'"):
        Failure('x', 0, 1, 0.1, kind='spread')
    with pytest.raises(ValueError, match='slow_host: its shortfall'):
        Failure('x', 0, 1, 0.1, kind='slow_host')


def test_an_attempt_is_the_hosts_only_when_every_failure_is_explained():
    stall = quiet_with_stall(4_750, 250)
    tracking = Failure('yaw: max |e1| 1.2 deg', 7_000 * MS, 9_000 * MS, 0.06)
    explained, text = judge([FAILSAFE], stall)
    assert explained and text.startswith('failsafe [starved: rise_controller waited')
    explained, text = judge([FAILSAFE, tracking], stall)
    assert not explained
    assert text.splitlines()[1].startswith('yaw: max |e1| 1.2 deg [not starvation: the most waited')
    assert judge([], stall) == (False, '')
    exited = Failure('rise_controller exited', 5_000 * MS, 5_000 * MS, None)
    assert judge([exited], stall) == (False, 'rise_controller exited [not starvation: no stall of the host causes '
                                               'this]')


def test_a_failure_window_and_gap_are_checked():
    with pytest.raises(ValueError, match='end_ns 1 before start_ns 2'):
        Failure('x', 2, 1, 0.1)
    with pytest.raises(ValueError, match='gap_s must be > 0 s, got 0'):
        Failure('x', 1, 2, 0)
    assert EXPLAINS_SHARE == 0.9


def test_watch_keeps_timed_samples_for_explain():
    watch = StarvationWatch(lambda: {'self': os.getpid()}, interval=0.02, thread=False)
    deadline = time.monotonic() + 0.2
    while time.monotonic() < deadline:
        watch.sample_due()
    watch.stop()
    assert len(watch.samples) >= 5 and all(s.name == 'self' and s.end_ns > s.start_ns for s in watch.samples)
    assert all(0 <= s.wait_ns <= s.end_ns - s.start_ns for s in watch.samples)
    first, last = watch.samples[0].start_ns, watch.samples[-1].end_ns
    verdict = watch.explain(Failure('x', first, last, 10.0))
    assert not verdict.explained and verdict.seen.startswith('the most waited for a CPU within 10.04 s')


def test_a_start_up_that_never_happened_needs_waiting_through_its_window():
    gate = sustained('start gate shut', 0, 10_000 * MS)
    assert gate.span_s == 10.0
    # 60 % of every sample over the 10 s: the host held the loop off throughout.
    assert explain(gate, samples('rise_controller', [30.0] * 200)).explained
    # One long stall of 3 s, the rest quiet: a gate that needs 0.1 s of prompt answers had time to open.
    verdict = explain(gate, quiet_with_stall(2_000, 3_000))
    assert not verdict.explained and 'rise_controller 3' in verdict.seen and 'needs 5000 ms' in verdict.seen


def test_a_tracking_failure_needs_a_loop_stall_of_the_shortest_explaining_length():
    from heli_testing.host_starvation import SHORTEST_EXPLAINING_STALL_S, loop_stall
    assert loop_stall('yaw 1.2 deg', 0, MS, 0.044) is None            # the longest loop delay of normal flights
    failure = loop_stall('yaw 1.2 deg', 0, MS, SHORTEST_EXPLAINING_STALL_S)
    assert failure == Failure('yaw 1.2 deg', 0, MS, 0.05)


def test_watch_tells_a_process_asleep_from_one_running_its_own_code():
    # A pause that neither run-queue wait nor steal explains: the samples show whether the process ran (its
    # own work) or slept (blocked), and where in the kernel it slept.
    asleep = subprocess.Popen(['sleep', '5'])
    busy = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        time.sleep(0.3)             # both past their start-up
        watch = StarvationWatch(lambda: {'asleep': asleep.pid, 'busy': busy.pid}, interval=0.05, thread=False)
        deadline = time.monotonic() + 0.6
        while time.monotonic() < deadline:
            watch.sample_due()
            time.sleep(0.005)
        watch.stop()
    finally:
        for proc in (asleep, busy):
            proc.kill()
            proc.wait()
    slept = [s for s in watch.samples if s.name == 'asleep']
    ran = [s for s in watch.samples if s.name == 'busy']
    assert len(slept) >= 5 and len(ran) >= 5
    if not any(s.wchan for s in slept):
        pytest.skip('this kernel shows no wchan (/proc/<pid>/task/<pid>/wchan reads 0 for a sleeping process)')
    assert all(s.run_ns < 0.1 * (s.end_ns - s.start_ns) and s.wchan for s in slept)
    assert sum(s.run_ns + s.wait_ns for s in ran) > 0.8 * sum(s.end_ns - s.start_ns for s in ran)
    first, last = watch.samples[0].start_ns, watch.samples[-1].end_ns
    verdict = watch.explain(Failure('true_state paused for 0.6 s', first, last, 0.6, ('asleep',)))
    assert not verdict.explained
    doing = verdict.seen.split('; over the window ')[1]
    assert re.fullmatch(rf'asleep ran 0 ms, waited \d+ ms, was off the CPU \d+ ms of \d+ ms \(asleep in '
                        rf'{re.escape(slept[-1].wchan)} {len(slept)}x of {len(slept)} samples\)', doing), doing


def test_activity_sums_the_samples_inside_the_window_per_process():
    inside = [Sample('plant_simulator', i * INTERVAL_NS, (i + 1) * INTERVAL_NS, 5 * MS, 40 * MS,
                     'futex_wait_queue' if i % 2 else '') for i in range(10)]
    outside = [Sample('plant_simulator', 20 * INTERVAL_NS, 21 * INTERVAL_NS, 50 * MS, 0, 'do_epoll_wait')]
    old = [Sample('sensor_noise', 0, INTERVAL_NS, 5 * MS)]     # taken without run time: not described
    text = activity(inside + outside + old, 0, 10 * INTERVAL_NS)
    assert text == ('plant_simulator ran 400 ms, waited 50 ms, was off the CPU 50 ms of 500 ms (asleep in '
                    'futex_wait_queue 5x of 10 samples)')
    assert activity(inside, 0, 10 * INTERVAL_NS, processes=('sensor_noise',)) == ''


def test_a_watch_that_could_not_sample_says_its_own_process_was_held_off():
    watch = StarvationWatch(lambda: {}, interval=0.05, thread=False)
    # One sample a 50 ms over 5 s: the observer ran.
    watch.steal_samples = [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, 0) for i in range(100)]
    assert watch.observer_starved(0, 5_000 * MS) is None
    # 4 samples of about a second each over the same window (seen in CI): it was held off.
    watch.steal_samples = [StealSample(i * 950 * MS, (i + 1) * 950 * MS, 0) for i in range(5)]
    assert watch.observer_starved(0, 5_000 * MS) == (
        'the observer was held off: its sampler ran 5 times in the 5.00 s window, where it runs every 0.05 s '
        '(100); the streams it counted say nothing of the stack')
    # A quarter of its samples is enough; a window shorter than one interval says nothing.
    watch.steal_samples = [StealSample(i * 200 * MS, (i + 1) * 200 * MS - 1, 0) for i in range(25)]
    assert watch.observer_starved(0, 5_000 * MS) is None
    assert watch.observer_starved(0, 40 * MS) is None


def test_a_process_asleep_through_the_window_is_blocked_one_at_work_is_not():
    # The fault tests' plant pause: 3 samples over 736 ms, 5 ms on a CPU, 11 ms waiting, asleep in a futex.
    asleep = [Sample('plant_simulator', i * 245 * MS, (i + 1) * 245 * MS, 4 * MS, 2 * MS, 'futex_do_wait')
              for i in range(3)]
    working = [Sample('sensor_noise', i * 245 * MS, (i + 1) * 245 * MS, 4 * MS, 60 * MS, 'futex_do_wait')
               for i in range(3)]
    starved = [Sample('rise_controller', i * 245 * MS, (i + 1) * 245 * MS, 200 * MS, 2 * MS) for i in range(3)]
    found = blocked(asleep + working + starved, 0, 735 * MS)
    assert found == ('plant_simulator ran 6 ms, waited 12 ms, was off the CPU 717 ms of 735 ms (asleep in '
                     'futex_do_wait 3x of 3 samples)')
    assert blocked(asleep, 0, 735 * MS, processes=('sensor_noise',)) == ''
    assert blocked(working + starved, 0, 735 * MS) == ''


# ----- pro rata: a sample counts by the part of it inside the window -----


def test_a_long_sample_counts_pro_rata_by_the_part_of_it_inside_the_window():
    # FAILSAFE's window with a sample either side: 4.69-5.05 s. A 0.5 s sample, 4.29-4.79 s, waiting all
    # through: 0.1 s of it lies inside, so it counts 100 ms, not 500.
    edge = [Sample('rise_controller', 4_290 * MS, 4_790 * MS, 500 * MS)]
    verdict = explain(FAILSAFE, edge)
    assert not verdict.explained and 'rise_controller 100 ms' in verdict.seen
    # A starved observer's long sample (0.5 s, 4.64-5.14 s) holding 300 ms of waiting spread over it: the
    # best 0.35 s span inside the window holds 0.35 / 0.5 of it, 210 ms, short of the 225 ms a 0.25 s pause
    # needs (it used to count whole, 300 ms, and explain the failsafe).
    spread = [Sample('rise_controller', 4_640 * MS, 5_140 * MS, 300 * MS)]
    verdict = explain(FAILSAFE, spread)
    assert not verdict.explained and 'rise_controller 210 ms' in verdict.seen
    # Waiting all through it does explain it: the process was held off throughout the window.
    assert explain(FAILSAFE, [spread[0]._replace(wait_ns=500 * MS)]).evidence == [
        'rise_controller waited for a CPU 350 ms within 0.35 s of the window']
    # Steal is weighed the same way.
    stolen = [StealSample(4_290 * MS, 4_790 * MS, 500 * MS)]
    assert 'host steal 100 ms' in explain(FAILSAFE, [], stolen).seen


# ----- observers: never evidence -----


def test_the_probes_and_recorders_waits_are_never_evidence_for_the_stack():
    stall = quiet_with_stall(4_750, 250)
    observers = [s._replace(name='probe (this test)') for s in stall] + [s._replace(name='heli_record')
                                                                         for s in stall]
    quiet = quiet_with_stall(0, 0)
    watch = StarvationWatch(lambda: {}, thread=False)
    watch.samples, watch.observer_samples = quiet, observers
    verdict = watch.explain(FAILSAFE)
    assert not verdict.explained and 'probe' not in verdict.seen and 'heli_record' not in verdict.seen
    assert watch.judge([FAILSAFE])[0] is False
    # The same waiting in a process of the stack explains it.
    watch.samples = stall
    assert watch.explain(FAILSAFE).explained
    # A failure of the recorder (the bag short of messages: processes ()) is the host's steal's to explain.
    bag = Failure('true_state: the bag lacks 40 messages', 4_740 * MS, 5_000 * MS, 0.25, ())
    assert explain(bag, stall) == (False, [], 'no run-queue samples in the 0.36 s window')
    steal = [StealSample(4_700 * MS, 5_050 * MS, 300 * MS)]
    assert explain(bag, stall, steal).evidence == ['the VM host took 300 ms of every CPU within 0.35 s of the window']


def test_a_watch_samples_its_observers_apart():
    watch = StarvationWatch(lambda: {}, interval=0.02, thread=False,
                            observers=lambda: {'probe (this test)': os.getpid()})
    deadline = time.monotonic() + 0.2
    while time.monotonic() < deadline:
        watch.sample_due()
    watch.stop()
    assert watch.samples == [] and watch.worst == {}
    assert len(watch.observer_samples) >= 5 and {s.name for s in watch.observer_samples} == {'probe (this test)'}
    first, last = watch.observer_samples[0].start_ns, watch.observer_samples[-1].end_ns
    assert not watch.explain(Failure('x', first, last, 0.01)).explained


# ----- the retry policy -----


def test_a_retry_kind_without_evidence_is_refused():
    for kind in KINDS:
        for evidence in ('', None, '  '):
            decision = decide(kind, evidence, 1, 3, f'a failure of kind {kind}')
            assert decision.outcome == FAIL and decision.evidence == '', (kind, decision)
            assert decision.text.startswith(f'a failure of kind {kind}\n(attempt 1: no evidence that the cause '
                                            f'lies outside the code; a retry of kind {kind} needs ')
    retry = decide('unserved_restart', 'rise_controller, restarted, reports never', 1, 3, 'no step')
    assert retry == (RETRY, 'unserved_restart', 'attempt 1 of 3, unserved_restart: no step; evidence: rise_controller, '
                     'restarted, reports never; flown again', 'rise_controller, restarted, reports never')
    # On the last attempt: a known defect outside the code still fails the test; a starved host or an observer
    # that lost samples leaves it not judged.
    assert decide('unserved_restart', 'x', 3, 3).outcome == FAIL
    assert decide('stuck_clean_up', 'x', 3, 3).outcome == FAIL
    assert decide('observer_loss', 'x', 3, 3).outcome == NOT_JUDGED
    assert decide('starved', 'x', 3, 3).outcome == NOT_JUDGED
    assert decide('held_above_horizon', 'x', 3, 3).outcome == NOT_JUDGED
    assert decide('deaf_recorder', 'x', 2, 2).outcome == FAIL
    with pytest.raises(ValueError, match="retry kind: expected one of starved, .*, got 'blocked'"):
        decide('blocked', 'asleep in futex_do_wait', 1, 3)


def test_a_defective_flight_fails_rather_than_skips():
    # A failsafe with no starvation in its window (2 ms of waiting in every sample, no steal): on every
    # attempt, the last included, the decision is 'fail', never 'retry' or 'not judged'.
    quiet = quiet_with_stall(0, 0)
    steal = steady_steal(0.5)
    for attempt in (1, 2, 3):
        decision = decide_starved([FAILSAFE], quiet, steal, attempt, 3)
        assert decision.outcome == FAIL, decision
        assert decision.text.endswith(f'(attempt {attempt}: no starvation in its window explains it)')
    # Applied in a test, it raises the failure and records no retry and no test not judged.
    registry = verdicts.Registry()
    with pytest.raises(AssertionError, match='failsafe \\[not starvation: '):
        verdicts.apply(decide_starved([FAILSAFE], quiet, steal, 3, 3), registry=registry)
    assert registry.retries() == [] and registry.not_judged() == [] and registry.session_failure() is None
    # Starved, the same failure is flown again, and ends not judged on the last attempt.
    stall = quiet_with_stall(4_750, 250)
    assert decide_starved([FAILSAFE], stall, steal, 1, 3).outcome == RETRY
    assert decide_starved([FAILSAFE], stall, steal, 3, 3).outcome == NOT_JUDGED
    # One failure the host did not cause fails the attempt, whatever else it did.
    tracking = Failure('yaw: max |e1| 1.2 deg', 7_000 * MS, 9_000 * MS, 0.06)
    assert decide_starved([FAILSAFE, tracking], stall, steal, 1, 3).outcome == FAIL


def test_an_observer_loss_needs_the_publishers_own_count():
    reports = [(1_000 * MS, 'reference_generator', {'published (total)': '500'}),
               (2_000 * MS, 'plant_simulator', {'published (total)': '7'}),
               (12_000 * MS, 'reference_generator', {'published (total)': '5500'}),
               (13_000 * MS, 'reference_generator', {'published (total)': '6000'}),
               (500 * MS, 'reference_generator', {'published (total)': 'n/a'})]
    assert published_between(reports, 'reference_generator', 'published (total)', 1_500 * MS, 11_500 * MS) == (
        1_000 * MS, 12_000 * MS, 5000)
    assert published_between(reports, 'reference_generator', 'published (total)', 500 * MS, 11_500 * MS) is None
    assert published_between(reports, 'reference_generator', 'published (total)', 1_500 * MS, 14_000 * MS) is None
    lost = observer_loss(4870, 5000, 0.01, 'references', 'the monitor')
    assert lost == ('the monitor received 4870 of the 5000 references their publisher counted as published over '
                    'the same span: it lost 130 (2.6 %)', 0.026)
    assert observer_loss(4960, 5000, 0.01) is None           # within the rate tolerance
    assert observer_loss(5000, 5000, 0.01) is None
    assert observer_loss(0, 0, 0.01) is None                 # nothing counted: no evidence


# ----- the session's verdicts -----


def test_the_registry_counts_retries_and_tests_not_judged():
    registry = verdicts.Registry()
    registry.flying('t.py::test_a')
    registry.record(decide('starved', 'rise_controller waited 300 ms', 1, 3, 'failsafe'), test='t.py::test_a')
    registry.record(decide('starved', 'rise_controller waited 300 ms', 3, 3, 'failsafe'), test='t.py::test_a')
    registry.flying('t.py::test_b')
    registry.finished('t.py::test_b', 'passed')
    lines = registry.summary_lines()
    assert lines[0] == ('real-time verdicts: 2 real-time test(s) (1 not judged, 1 passed); 1 retry (starved 1); '
                        '1 not judged; 0 failed by the retry policy')
    assert lines[1].startswith('  retry: t.py::test_a: attempt 1 of 3, starved: failsafe; evidence: rise_controller')
    assert lines[2].startswith('  not judged: t.py::test_a: all 3 attempts failed with evidence of kind starved')
    assert registry.session_failure() is None                 # one test not judged may pass
    registry.record(decide('observer_loss', 'lost 130', 3, 3, 'rates'), test='t.py::test_b')
    assert registry.session_failure() == ('real-time verdicts: FAILED: 2 real-time tests ended not judged (at most '
                                          '1 may): test_a, test_b')
    # Applied in a test, 'not judged' skips it (and is recorded).
    skipped = verdicts.Registry()
    with pytest.raises(pytest.skip.Exception, match='not judged: all 3 attempts'):
        verdicts.apply(decide('starved', 'x', 3, 3, 'failsafe'), registry=skipped)
    assert len(skipped.not_judged()) == 1 and verdicts.current_test().endswith(
        'test_the_registry_counts_retries_and_tests_not_judged')


SESSION_TESTS = """
import pytest

from heli_testing import verdicts
from heli_testing.retry_policy import decide


@pytest.mark.parametrize('n', range(NOT_JUDGED))
def test_not_judged(n):
    verdicts.flying()
    verdicts.apply(decide('starved', 'rise_controller waited 300 ms', 1, 2, 'failsafe'))
    verdicts.apply(decide('starved', 'rise_controller waited 300 ms', 2, 2, 'failsafe'))


def test_judged():
    pass
"""


@pytest.mark.parametrize('not_judged', [1, 2])
def test_a_session_with_more_than_one_test_not_judged_fails(tmp_path, not_judged):
    # The repository's conftest.py in a session of its own: every test passes or is skipped as not judged.
    root = pathlib.Path(__file__).resolve().parents[4]
    (tmp_path / 'conftest.py').write_text((root / 'conftest.py').read_text())
    (tmp_path / 'test_session.py').write_text(SESSION_TESTS.replace('NOT_JUDGED', str(not_judged)))
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(p for p in sys.path if p)}
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-rs', str(tmp_path)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    out = done.stdout
    assert (f'real-time verdicts: {not_judged} real-time test(s) ({not_judged} not judged); {not_judged} '
            f'retr{"y" if not_judged == 1 else "ies"} (starved {not_judged}); {not_judged} not judged; 0 failed by '
            'the retry policy') in out, out
    assert out.count('  retry: test_session.py::test_not_judged') == not_judged, out
    if not_judged == 1:
        assert done.returncode == 0 and 'FAILED: ' not in out, out
    else:
        assert done.returncode == 1, out
        assert ('real-time verdicts: FAILED: 2 real-time tests ended not judged (at most 1 may): test_not_judged[0], '
                'test_not_judged[1]') in out, out


def test_a_deaf_recorder_is_one_that_took_only_the_first_messages_of_every_stream():
    from heli_testing.retry_policy import DEAF_RECORDER_MESSAGES, deaf_recorder
    streams = ['/veh_c/true_state', '/veh_c/servo_command']
    counts = {'/diagnostics': 4, '/veh_c/clock': 2, '/veh_c/servo_command': 2, '/veh_c/true_state': 1}
    assert deaf_recorder(counts, streams, 300, 300) == ('the recorder took /veh_c/true_state 1, /veh_c/servo_command 2 '
                                                        'and nothing after them, while 300 commands of the flight '
                                                        'were counted')
    # One stream with more than the first messages: it heard the flight, so it lost part of it (no evidence).
    more = {**counts, '/veh_c/true_state': DEAF_RECORDER_MESSAGES + 1}
    assert deaf_recorder(more, streams, 300, 300) is None
    # The flight itself short of commands, or no streams named: no evidence either.
    assert deaf_recorder(counts, streams, 299, 300) is None
    assert deaf_recorder(counts, [], 300, 300) is None
    # A stream the bag does not hold counts as none taken.
    assert deaf_recorder(counts, streams + ['/veh_c/reference'], 300, 300).startswith(
        'the recorder took /veh_c/true_state 1, /veh_c/servo_command 2, /veh_c/reference 0')
