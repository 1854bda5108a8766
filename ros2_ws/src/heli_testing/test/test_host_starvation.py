"""heli_testing.host_starvation: run-queue wait read from /proc; which failures starvation explains, on
synthetic samples (a stall inside the failure's window and of its size explains it, one outside it or
smaller does not)."""

import os
import re
import subprocess
import sys
import time

import pytest

from heli_testing.host_starvation import (
    EXPLAINS_SHARE,
    Failure,
    Sample,
    StarvationWatch,
    StealSample,
    activity,
    blocked,
    cpu_steal,
    explain,
    judge,
    run_queue,
    slow_host,
    stream_short,
    sustained,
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


def test_host_steal_of_a_quarter_of_every_cpu_over_a_second_explains():
    # 45 % of every 50 ms from 4 s to 6 s: 878 ms stolen within the 1.96 s span of a 1.86 s pause, which the
    # gap rule alone (0.9 x 1.86 s) would not count; 20 % of every CPU is not enough.
    rate = Failure('true_state at 314 Hz', 4_000 * MS, 6_000 * MS, 1.86)

    def steal(per_interval_ms):
        return [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, (per_interval_ms if 80 <= i < 120 else 0) * MS)
                for i in range(200)]
    verdict = explain(rate, [], steal(22.5))
    assert verdict.explained and verdict.evidence == [
        'the VM host took 878 ms of every CPU within 1.96 s of the window (45 %, at least 25 % starves the stack)']
    assert not explain(rate, [], steal(10)).explained
    # Over a span shorter than a second, only steal of the gap's size explains.
    short = Failure('a failsafe', 4_000 * MS, 4_250 * MS, 0.25)
    assert not explain(short, [], steal(22.5)).explained


def test_host_steal_spread_over_the_window_explains_a_short_stream_only():
    # servo_command 114 messages short over 10 s (a 0.229 s span), the host taking 15 % of every 50 ms:
    # 1.5 s of every CPU over the window, never a quarter within a second nor 0.9 of the gap within 0.33 s.
    def steal(per_interval_ms):
        return [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, int(per_interval_ms * MS)) for i in range(200)]
    short = stream_short('servo_command: 488.6 Hz', 0, 10_000 * MS, 0.229, ('rise_controller',))
    assert short.kind == 'pauses' and short.gap_s == 0.229 and short.processes == ('rise_controller',)
    verdict = explain(short, [], steal(7.5))
    assert verdict.explained and verdict.evidence == [
        'the VM host took 1500 ms of every CPU over the 10.00 s window (15 %: at least 10 % and 2x the 229 ms '
        'pause)']
    # The same failure as one pause is not explained by it.
    assert not explain(short._replace(kind='pause'), [], steal(7.5)).explained
    # Less than a tenth of every CPU, as normal flights see (0.1-5 %), explains nothing.
    assert not explain(short, [], steal(4.5)).explained
    # More missing than half the steal: not the host's.
    assert not explain(short._replace(gap_s=0.8), [], steal(7.5)).explained
    # An interval half inside the window counts half its steal: 15 ms there stand for the 7.5 ms inside.
    half = [StealSample(-25 * MS, 25 * MS, 15 * MS)] + steal(7.5)[1:]
    assert explain(short, [], half).evidence[0].startswith('the VM host took 1500 ms of every CPU')


def test_a_slow_host_explains_tracking_only_by_its_steal_over_the_window():
    # Tracking beyond its bound with the loop's longest stall 34 ms: a process waiting that long in one place
    # is normal (NORMAL_WAIT_S) and explains nothing; 15 % steal over the window does, 5 % does not.
    tracking = slow_host('yaw: max |e1| 0.35 deg', 0, 10_000 * MS, 0.034)
    assert tracking.kind == 'slow_host' and tracking.processes is None
    assert not explain(tracking, quiet_with_stall(5_000, 250, 'rise_controller')).explained
    burst = [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, (48 if i == 100 else 0) * MS) for i in range(200)]
    assert not explain(tracking, [], burst).explained      # 48 ms stolen at once: 0.9 of the stall, no more
    steady = [StealSample(i * INTERVAL_NS, (i + 1) * INTERVAL_NS, int(7.5 * MS)) for i in range(200)]
    assert explain(tracking, [], steady).evidence == [
        'the VM host took 1500 ms of every CPU over the 10.00 s window (15 %: at least 10 % and 2x the 34 ms '
        'pause)']
    normal = [s._replace(steal_ns=int(2.5 * MS)) for s in steady]
    assert not explain(tracking, [], normal).explained
    with pytest.raises(ValueError, match="failure kind: expected one of pause, pauses, slow_host, got 'spread'"):
        Failure('x', 0, 1, 0.1, kind='spread')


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
