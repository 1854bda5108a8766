"""The stack in real time, as four separate processes (heli_bringup.launcher, as `./heli launch` starts it).

The paper's scenario in realtime mode, observed for WINDOW_S from TRACKING_AFTER_S after the first
integrated tick by a monitor node in a context of its own on the test's DDS domain:
- every stream is published at its declared rate within RATE_TOLERANCE (true and measured state,
  reference, servo command and controller state: 500 Hz each), counted from the publishers' own stamps;
- no failsafe: every servo command stamped in the window is MODE_ACTIVE;
- tracking, judged from the truth: e1 = eta_r - eta with eta from true_state and eta_r the reference
  interpolated (linearly: 2 ms apart, the sine's curvature makes that exact to 1e-5 deg) at the true
  state's stamp; max |e1| per axis from TRACKING_AFTER_S on stays within RT_E1_BOUND_DEG;
- SIGINT stops every process with status 0 within STOP_WITHIN_S, and no log holds a traceback.

Starvation and reruns: a 500 Hz Python stack on two shared cores can be starved by the host (other jobs,
or the VM's host: /proc/stat steal). The test flies a failed attempt again, up to ATTEMPTS in all, only
with evidence of the failure's kind (heli_testing.retry_policy); for the failures below, only when
starvation explains every failure of the attempt (heli_testing.host_starvation.explain): a node process
of the stack (never the monitor) waited for a CPU, inside the window of the failure, about as long as the
pause that causes it (EXPLAINS_SHARE of it), each run-queue sample counted by the part of it inside the
window:
- a stream below its rate: the time its missing messages span, within the counting window;
- a failsafe command: the controller's input_timeout, before the first neutral command's stamp;
- tracking beyond the bound: the largest loop delay the plant reported over the window (its /diagnostics
  'loop delay max (state periods)'), if that is at least TRACKING_STALL_S; a shorter pause of the loop
  cannot move the error that far (offline figures: heli_testing.host_starvation), so with only shorter
  ones only the host's steal over the whole window explains it (`slow_host`), and in proportion: a steal
  share explains an error whose share beyond its bound is at most that share;
- a stream short of messages may also have lost them in many short stalls (`stream_short`): the host's
  steal over the whole window explains it too, when its share is at least the share of messages missing;
- a crash: the plant's largest loop delay from its first integrated tick to the crash, at least
  SHORTEST_CRASH_STALL_S (offline, the flight survives a single hold of the command that long);
- a start-up that did not happen (streams absent, the start gate shut for 30 s): half the window waited.
Any other failure (exit codes, a slow stop, a traceback, a failure no starvation explains) fails the test
at once, with what the run-queue samples showed in its window. A node stuck in its clean-up is flown again
only with its own clean-up dump in its log, and fails the test when every attempt has one. When every
attempt was starved so, the test is reported as not judged (skipped, with the evidence). Every retry and
every test not judged is counted (heli_testing.verdicts): the session fails when more than one real-time
test ends not judged.

Losses of the monitor: the counts are the monitor's, and a monitor that falls behind the writers' history
loses samples the stack published (seen in CI: every stream, the independent reference included, at
486-487 Hz, with no stall counter of the reference generator rising and no process short of CPU). The
reference generator counts what it publishes ('published (total)' on /diagnostics): when the monitor
received fewer references than that count rose by between the generator's reports around the window (by
more than RATE_TOLERANCE of them), the monitor lost them (retry_policy.observer_loss). The streams short by
no larger a share than the monitor lost of the references (plus the rate tolerance) are then not judged in
that attempt, and an attempt whose only failures they are is flown again; a stream short by more is judged
as above.

Bounds:
- rates: every stream 499.6-500.1 Hz of the declared 500 in the runs README reports: RATE_TOLERANCE 1 %
  (the grid publishers publish every period of their grid, so only a stall beyond 50 ms, counted as an
  overrun, loses stamps; the controller steps once per measurement).
- max |e1| from the true state, 5 runs on this machine with nothing else running (load average 1-7, the
  test's own processes; nodes on SCHED_FIFO 40 by the realtime_flight fixture): roll 0.012-0.031, pitch
  0.025-0.057, yaw 0.067-0.094 deg; every stream 499.9-500.0 Hz. 2026-12-24, `./heli bench realtime_spread
  --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %; docs/benchmarks/realtime_spread.md): roll
  0.0068-0.0109, pitch 0.0205-0.0371, yaw 0.054-0.078 deg. RT_E1_BOUND_DEG is 3x the largest of those ten
  per axis, rounded down: a loop whose latency or period doubled, or whose law changed, leaves it, while the
  spread of these runs stays inside.
"""

import os
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_offline.scenario import load_scenario
from heli_runtime import timeutil, wire
from heli_runtime.node_main import STOP_DUMP_S
from heli_runtime.param_schema import declared_defaults
from heli_runtime.topics import CONTROLLER_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE
from heli_testing import verdicts
from heli_testing.host_starvation import (
    SHORTEST_CRASH_STALL_S,
    SHORTEST_EXPLAINING_STALL_S,
    Failure,
    StarvationWatch,
    excess_share,
    slow_host,
    stream_short,
    sustained,
)
from heli_testing.retry_policy import decide, decide_starved, observer_loss, published_between

from heli_bringup.launcher import EXECUTABLES, launch, stuck_in_clean_up, with_command_key, write_parameter_file
from heli_bringup.stack_parameters import stack_parameters

NS = timeutil.NS_PER_S
WINDOW_S = 10.0
# From the first integrated true state (tick 1: until the controller answers promptly the plant holds and
# publishes its initial state, tick 0): the start-up transient (yaw) is over by then, and every node has
# reported on /diagnostics (1 Hz), so the window starts there.
TRACKING_AFTER_S = 5.0
RATE_TOLERANCE = 0.01
# max |e1| from the true state after 5 s (roll / pitch / yaw, deg). 2026-12-24, `./heli bench realtime_spread
# --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %): roll 0.0068-0.0109, pitch 0.0205-0.0371, yaw
# 0.054-0.078 deg; 3x the largest per axis, rounded down (the module docstring).
RT_E1_BOUND_DEG = (0.032, 0.11, 0.23)
STOP_WITHIN_S = 5.0
ATTEMPTS = 3
# The shortest stall of the loop that explains a tracking failure (the figures: heli_testing.host_starvation).
TRACKING_STALL_S = SHORTEST_EXPLAINING_STALL_S
OVERRUNS = 'overruns (backlog skipped)'
PUBLISHED = 'published (total)'      # the reference generator's count of the references it published
STALL_COUNTERS = {    # node: /diagnostics values that count stalls of that node (printed with the figures)
    'plant_simulator': (OVERRUNS,),
    'reference_generator': (OVERRUNS,),
    'rise_controller': ('measurements skipped to catch up (total)', 'own stalls (watchdog checks deferred)'),
}
# The chain each stream depends on: the processes whose stall can pause it.
CHAIN = {
    TRUE_STATE: ('plant_simulator',),
    MEASURED_STATE: ('plant_simulator', 'sensor_noise'),
    REFERENCE: ('reference_generator',),
    SERVO_COMMAND: ('plant_simulator', 'sensor_noise', 'rise_controller'),
    CONTROLLER_STATE: ('plant_simulator', 'sensor_noise', 'rise_controller'),
}
STREAMS = {   # topic: (type, declared rate in Hz, from the parameter file)
    TRUE_STATE: (AttitudeState, lambda p: p['plant_simulator']['state_rate']),
    MEASURED_STATE: (AttitudeState, lambda p: p['plant_simulator']['state_rate']),
    REFERENCE: (AttitudeReference, lambda p: p['reference_generator']['rate']),
    SERVO_COMMAND: (ServoCommand, lambda p: p['rise_controller']['rate']),
    CONTROLLER_STATE: (RiseControllerState, lambda p: p['rise_controller']['rate']),
}


def input_timeout_s(params):
    """The controller's input_timeout in the stack's parameters (its declared default where they omit it)."""
    return params['rise_controller'].get('input_timeout', declared_defaults('heli_control', 'rise_controller')
                                         ['input_timeout'])


class Monitor:
    """Every stream as CDR bytes (stamps, and the few fields the test reads, through heli_runtime.wire's
    decoders: the monitor shares two cores with the stack it measures), /diagnostics deserialised (4
    messages a second)."""

    def __init__(self, domain_id):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('test_realtime_monitor', context=self.context)
        self.stamps = {topic: [] for topic in STREAMS}
        self.true_eta = []              # (stamp ns, eta)
        self.first_integrated = None    # stamp ns of the first true state with tick >= 1
        self.crash = None               # stamp ns of the true state with status CRASHED
        self.reference = []             # (stamp ns, eta_r)
        self.modes = []                 # (stamp ns, mode) of servo_command
        self.reports = []               # (stamp ns, node name, {key: value})
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, (msg_type, _) in STREAMS.items():
            self.node.create_subscription(msg_type, topic, self._callback(topic), qos, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, qos)
        from rclpy.experimental import EventsExecutor  # keeps up with 2500 msg/s where the other one may not
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sampler = None             # a StarvationWatch sampled while the monitor spins

    def _callback(self, topic):
        stamps = self.stamps[topic]

        def on_bytes(data):
            stamps.append(wire.serialized_stamp_ns(data))

        def on_true_state(data):
            state = wire.decode_state(data)
            ns = timeutil.from_msg(state.header.stamp)
            stamps.append(ns)
            self.true_eta.append((ns, tuple(state.eta.tolist())))
            if self.first_integrated is None and state.tick >= 1:
                self.first_integrated = ns
            if state.status == AttitudeState.STATUS_CRASHED and self.crash is None:
                self.crash = ns

        def on_reference(data):
            reference = wire.decode_reference(data)
            ns = timeutil.from_msg(reference.header.stamp)
            stamps.append(ns)
            self.reference.append((ns, tuple(reference.eta_r.tolist())))

        def on_command(data):
            command = wire.decode_command(data)
            ns = timeutil.from_msg(command.header.stamp)
            stamps.append(ns)
            self.modes.append((ns, command.mode))
        return {TRUE_STATE: on_true_state, REFERENCE: on_reference, SERVO_COMMAND: on_command}.get(topic, on_bytes)

    def _on_diagnostics(self, msg):
        for s in msg.status:
            self.reports.append((timeutil.from_msg(msg.header.stamp), s.name, {kv.key: kv.value for kv in s.values}))

    def counters(self, node):
        """The newest stall counters of `node` ({key: int}), or None before its first report."""
        for _, name, values in reversed(self.reports):
            if name == node:
                return {k: int(values[k]) for k in STALL_COUNTERS[node] if k in values}
        return None

    def _spin_once(self):
        self.executor.spin_once(timeout_sec=0.05)
        if self.sampler is not None:
            self.sampler.sample_due()

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._spin_once()

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self._spin_once()
        return predicate()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _log_tails(log_dir):
    out = []
    for _, _, name in EXECUTABLES:
        path = log_dir / f'{name}.log'
        if path.exists():
            out.append(f'--- {name}.log\n' + '\n'.join(path.read_text().splitlines()[-8:]))
    return '\n'.join(out)


def true_e1_deg(true_eta, reference, start_ns, end_ns):
    """max |eta_r - eta| per axis, deg, over the true states stamped in [start, end), eta_r interpolated
    at each true state's stamp from the reference samples around it."""
    ref = sorted(reference)
    ref_t = np.array([t for t, _ in ref], dtype=np.int64)
    ref_v = np.array([v for _, v in ref])
    states = [(t, eta) for t, eta in true_eta if start_ns <= t < end_ns and ref_t[0] <= t <= ref_t[-1]]
    if len(states) < 1000:
        return None
    t = np.array([s for s, _ in states], dtype=np.int64)
    eta = np.array([e for _, e in states])
    eta_r = np.column_stack([np.interp(t - ref_t[0], ref_t - ref_t[0], ref_v[:, i]) for i in range(3)])
    return np.degrees(np.max(np.abs(eta_r - eta), axis=0))


def loop_delay_s(reports, start_ns, end_ns, period_s):
    """The largest loop delay, s, the plant reported for [start, end): its 1 Hz 'loop delay max (state
    periods)' of each report stamped from start to one report period past end."""
    delays = [int(v['loop delay max (state periods)']) for t, name, v in reports
              if name == 'plant_simulator' and start_ns <= t < end_ns + int(1.1 * NS)
              and str(v.get('loop delay max (state periods)', '')).isdigit()]
    return max(delays, default=0) * period_s


def fly(params, domain_id, log_dir):
    """One attempt: start the stack, observe it, stop it. Returns (figures, failures, problems, watch):
    failures (host_starvation.Failure) are those that starvation in their window may explain, problems
    those nothing but the code can."""
    log_dir.mkdir()
    parameter_file = write_parameter_file(with_command_key(params, log_dir), log_dir)
    env = dict(os.environ)
    assert env['ROS_DOMAIN_ID'] == str(domain_id)
    period_s = 1.0 / params['plant_simulator']['state_rate']
    timeout_s = input_timeout_s(params)
    failures, problems = [], []
    monitor = Monitor(domain_id)
    group = launch(parameter_file, env=env, log_dir=log_dir)
    try:
        monitor.sampler = watch = StarvationWatch(lambda: {name: proc.pid for name, proc, _ in group.children},
                                                  thread=False)
        start_ns = time.time_ns()
        started = monitor.spin_until(lambda: all(monitor.stamps.values()) or group.poll_failed(), timeout=30.0)
        assert not group.poll_failed(), f'a node exited: {group.poll_failed()}\n{_log_tails(log_dir)}'
        if not started:
            # Start-up: imports and discovery, four processes on two cores. A stream that never appears
            # in 30 s needs the host to hold its publisher off for much of that time.
            failures.append(sustained('not every stream appeared within 30 s: ' + ', '.join(
                f'{t} {len(s)}' for t, s in monitor.stamps.items()), start_ns, time.time_ns()))
            return None, failures, [_log_tails(log_dir)], watch
        gate_ns = time.time_ns()
        if not monitor.spin_until(lambda: monitor.first_integrated is not None, 30.0):
            # The start gate needs realtime_start_answers prompt answers in a row (0.1 s): 30 s without an
            # opening needs the host to hold the loop off throughout (host_starvation.sustained).
            failures.append(sustained('the plant never started integrating within 30 s: its start gate held it '
                                      '(the controller did not answer its states promptly)', gate_ns, time.time_ns()))
            return None, failures, [_log_tails(log_dir)], watch
        first_true = monitor.first_integrated
        monitor.spin_until(lambda: time.time_ns() - first_true >= TRACKING_AFTER_S * NS, 30.0)
        # Every node has reported once: the stall counters before the window.
        assert monitor.spin_until(lambda: all(monitor.counters(n) is not None for n in STALL_COUNTERS), 3.0), \
            'no /diagnostics from ' + ', '.join(n for n in STALL_COUNTERS if monitor.counters(n) is None)
        counters_before = {n: monitor.counters(n) for n in STALL_COUNTERS}
        window_start = time.time_ns()
        monitor.spin_for(WINDOW_S)
        window_end = time.time_ns()
        monitor.spin_for(1.2)     # messages stamped inside the window still in flight; a diagnostics report
        counters_after = {n: monitor.counters(n) for n in STALL_COUNTERS}
        assert not group.poll_failed(), f'a node exited: {group.poll_failed()}\n{_log_tails(log_dir)}'
    finally:
        t0 = time.monotonic()
        codes = group.stop(grace=STOP_WITHIN_S)
        stop_s = time.monotonic() - t0
        monitor.close()
        watch.stop()

    if monitor.crash is not None:
        # A crash: the rates, failsafes and tracking after it follow from it. A stall of the loop long
        # enough to explain it (the plant's loop delay up to its crash) is the host's only when a process
        # waited that long in the flight before it.
        what = (f'the plant crashed {(monitor.crash - first_true) / NS:.2f} s after it started integrating (the '
                f'window starts {TRACKING_AFTER_S:g} s after)')
        delay_s = loop_delay_s(monitor.reports, first_true, monitor.crash, period_s)
        what += f"; the plant's largest loop delay before it {1e3 * delay_s:.0f} ms"
        if delay_s >= SHORTEST_CRASH_STALL_S:
            failures.append(Failure(what, first_true, monitor.crash, delay_s))
        else:
            problems.append(what + f': a stall shorter than {1e3 * SHORTEST_CRASH_STALL_S:.0f} ms does not explain '
                            'a crash')
        problems.append(_log_tails(log_dir))
        return None, failures, problems, watch
    stalls = [f'{node} {key} +{counters_after[node][key] - counters_before[node][key]}'
              for node in STALL_COUNTERS for key in counters_before[node]
              if counters_after[node][key] > counters_before[node][key]]
    duration_s = (window_end - window_start) / NS
    rates, short = {}, []     # short: stream_short failures
    for topic, (_, declared) in STREAMS.items():
        rate = declared(params)
        stamps = np.array(monitor.stamps[topic])
        rates[topic] = int(np.count_nonzero((stamps >= window_start) & (stamps < window_end))) / duration_s
        if abs(rates[topic] - rate) > RATE_TOLERANCE * rate:
            what = f'{topic}: {rates[topic]:.1f} Hz, declared {rate:g} Hz'
            if rates[topic] < rate:    # the missing messages span this much of the window
                short.append(stream_short(what, window_start, window_end, (rate - rates[topic]) * duration_s / rate,
                                          CHAIN[topic]))
            else:                      # more messages than the grid holds: no stall makes those
                problems.append(what)
    # The monitor's own losses, from the reference generator's count of what it published between its
    # reports around the window against the references the monitor received stamped between them.
    observer_lost, monitor_count = None, 'no report of the reference generator around the window'
    counted = published_between(monitor.reports, 'reference_generator', PUBLISHED, window_start, window_end)
    if counted is not None:
        first, last, published = counted
        received = sum(1 for t in monitor.stamps[REFERENCE] if first < t <= last)
        observer_lost = observer_loss(received, published, RATE_TOLERANCE, 'references', 'the monitor')
        monitor_count = (f'the monitor received {received} of the {published} references the generator counted '
                         f'over {(last - first) / NS:.1f} s')
    excused = []
    for failure in short:
        # A stream short by no larger a share than the monitor lost of the references, give or take the rate
        # tolerance, may have lost them at the monitor too; one short by more is judged as usual.
        if observer_lost and failure.shortfall_share() <= observer_lost[1] + RATE_TOLERANCE:
            excused.append(failure)
        else:
            failures.append(failure)
    neutral = [ns for ns, mode in monitor.modes if window_start <= ns < window_end and mode != 0]
    if neutral:
        failures.append(Failure(f'{len(neutral)} failsafe (MODE_NEUTRAL) commands in the window, the first '
                                f'{(neutral[0] - window_start) / NS:.2f} s into it', neutral[0] - int(
                                    (timeout_s + period_s) * NS), neutral[0], timeout_s))
    e1 = true_e1_deg(monitor.true_eta, monitor.reference, window_start, window_end)
    delay_s = loop_delay_s(monitor.reports, window_start, window_end, period_s)
    if e1 is None:
        # The plant stopped: the longest the stream paused in the window (to its end), or the loop delay
        # that crashed it.
        stamps = [window_start] + [t for t, _ in monitor.true_eta if window_start <= t < window_end] + [window_end]
        paused_s = max(max(np.diff(stamps)) / NS, delay_s)
        what = f'{len(monitor.true_eta)} true states in all, too few in the window: the plant stopped'
        if paused_s >= SHORTEST_CRASH_STALL_S:
            failures.append(Failure(what, window_start, window_end, paused_s))
        else:
            problems.append(what)
        e1 = np.full(3, np.nan)
    for axis, value, bound in zip(('roll', 'pitch', 'yaw'), e1, RT_E1_BOUND_DEG):
        if not value <= bound:
            what = (f'{axis}: max |e1| = {value:.4f} deg > {bound} deg (largest loop delay the plant reported '
                    f'over the window {1e3 * delay_s:.0f} ms)')
            if delay_s >= TRACKING_STALL_S:
                failures.append(Failure(what, window_start, window_end, delay_s))
            else:
                # No stall long enough to cause it: only a host slow over the whole window explains it.
                failures.append(slow_host(what + f': every stall shorter than {1e3 * TRACKING_STALL_S:.0f} ms',
                                          window_start, window_end, max(delay_s, period_s),
                                          excess_share((value,), (bound,))))
    # A node whose clean-up was still running STOP_DUMP_S after SIGINT wrote its stack and ended itself
    # (status 1; heli_runtime.node_main.StallDump): rclpy's destroy_node was seen blocked there for good,
    # in C. Such an attempt is flown again with that dump as its evidence, as an unclean stop under `ros2
    # launch` is, and fails the test when every attempt has one; any other exit code, or a slow stop without
    # it, fails it at once.
    stuck = stuck_in_clean_up(codes, log_dir)
    if any(code != 0 and name not in stuck for name, code in codes.items()):
        problems.append(f'exit codes {codes}')
    if stop_s >= STOP_WITHIN_S and not stuck:
        problems.append(f'the stack took {stop_s:.1f} s to stop after SIGINT')
    stuck_clean_up = (f'{", ".join(stuck)} stuck in its clean-up {STOP_DUMP_S:g} s after SIGINT, ended with '
                      f'status 1 (its stack in its log)') if stuck else None
    # The evidence of the kind (retry_policy 'stuck_clean_up'): each node's own clean-up dump in its log.
    stuck_evidence = '; '.join(f'{name}.log holds the clean-up dump its watchdog writes {STOP_DUMP_S:g} s after the '
                               'stop signal' for name in stuck)
    for _, _, name in EXECUTABLES:
        if 'Traceback' in (log_dir / f'{name}.log').read_text():
            problems.append(f'{name}: a traceback in its output')
    window = watch.most_waited(0.35, window_start, window_end)
    print(f'realtime over {duration_s:.1f} s: ' + '; '.join(f'{t} {r:.1f} Hz' for t, r in rates.items())
          + f'; max |e1| from the true state, deg: roll {e1[0]:.4f}, pitch {e1[1]:.4f}, yaw {e1[2]:.4f} '
          f'(bound {RT_E1_BOUND_DEG}); loop delay max {1e3 * delay_s:.0f} ms; stopped in {stop_s:.2f} s; host '
          f'steal {watch.steal_percent():.1f} %; most waited for a CPU within 0.35 s of the window: '
          f"{', '.join(f'{n} {1e3 * w:.0f} ms' for n, w in sorted(window.items()))}; stall counters: "
          f"{', '.join(stalls) or 'none rose'}; {monitor_count}")
    lost = observer_lost[0] if excused else None
    if lost:
        print(f'{lost}; not judged in this attempt: ' + '; '.join(f.what for f in excused))
    if failures or problems or stuck_clean_up:
        problems.append(_log_tails(log_dir))
    return ({'rates': rates, 'e1_deg': e1, 'stop_s': stop_s, 'observer_lost': lost, 'stuck_clean_up': stuck_clean_up,
             'stuck_evidence': stuck_evidence, 'excused': [f.what for f in excused]}, failures, problems, watch)


def test_realtime_stack_rates_tracking_and_clean_stop(ros_domain_id, tmp_path, realtime_flight):
    params = realtime_flight.parameters(stack_parameters(load_scenario('paper'), 'realtime', 0.0))
    verdicts.flying()
    for attempt in range(1, ATTEMPTS + 1):
        with realtime_flight.observer():
            figures, failures, problems, watch = fly(params, ros_domain_id, tmp_path / f'attempt{attempt}')
        lost = figures and figures['observer_lost']
        stuck = figures and figures['stuck_clean_up']
        tails = problems[-1] if problems else ''
        if problems[:-1]:
            # A failure nothing but the code can cause: at once, whatever else happened.
            pytest.fail('; '.join(problems[:-1] + ([watch.judge(failures)[1]] if failures else []))
                        + f'\n(attempt {attempt}: not a starved host)\n{tails}')
        if failures:
            decision = decide_starved(failures, watch.samples, watch.steal_samples, attempt, ATTEMPTS)
        elif stuck:
            decision = decide('stuck_clean_up', figures['stuck_evidence'], attempt, ATTEMPTS, stuck)
        elif lost:
            # Every check but the rates passed, and the rates were measured by a monitor that lost samples
            # the stack published.
            decision = decide('observer_loss', lost, attempt, ATTEMPTS,
                              'not judged in this attempt: ' + '; '.join(figures['excused']))
        else:
            return
        verdicts.apply(decision, tails=tails)
        time.sleep(5.0)
