"""Several vehicles on one DDS domain (docs/vehicles.md): each stack under a namespace of its own, with its
own /clock and command key.

- the namespace rule (heli_runtime.namespaces.check_namespace) is the one rclpy applies, and a namespace
  outside it is refused in one line naming the value and the rule, by heli_launch and by `ros2 launch`,
  before anything starts;
- two lockstep vehicles in one process (the one-process harness, each on its own executor thread), each
  on its own clock, each equal to the offline run of its own scenario, neither refusing the other's
  /clock;
- two lockstep vehicles at once as separate processes, each recording, one under the genuine `ros2
  launch` with `record:=true` (heli_launch where the tools are absent), the other under `heli_launch
  --record`: each bag readable, from tick 0, on its own clock, equal to the offline run;
- two real-time vehicles at once as separate processes (at PAIR_CONTROL_RATE), each tracking within the
  pair's bound
  (PAIR_E1_BOUND_DEG, from the spread of ten flights of the pair), no failsafe, no refused command, the
  diagnostics named per vehicle, and the `record:=true` bag holding its own vehicle only.
"""

import importlib.util
import os
import shutil
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from heli_msgs.msg import AttitudeReference, AttitudeState, ServoCommand
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline
from heli_runtime import timeutil, wire
from heli_runtime.namespaces import NAMESPACE_RULE, check_namespace
from heli_testing import verdicts
from heli_testing.host_starvation import (
    SHORTEST_CRASH_STALL_S,
    Failure,
    StarvationWatch,
    excess_share,
    loop_stall,
    slow_host,
    stream_short,
    sustained,
)
from heli_testing.retry_policy import deaf_recorder, decide, decide_starved, observer_loss, published_between
from heli_testing.trajectories import assert_equals_offline
from heli_viz.layout import layout as vehicle_layout
from heli_viz.layout import topics as layout_topics

from heli_bringup.harness import Stack, TrajectoryCollector
from heli_bringup.launcher import executable_path

NS = 1_000_000_000


def _realtime_test_constant(name):
    """A constant of test_stack_realtime.py (read as bench/realtime_spread.py reads it)."""
    import ast
    from pathlib import Path
    tree = ast.parse((Path(__file__).parent / 'test_stack_realtime.py').read_text(encoding='utf-8'))
    return next(ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
                and any(getattr(t, 'id', None) == name for t in node.targets))


TRACKING_AFTER_S = _realtime_test_constant('TRACKING_AFTER_S')
# Two real-time stacks share the two cores. Ten flights of the pair at PAIR_CONTROL_RATE on 2026-12-25
# (`./heli bench realtime_spread --only pair --runs 10`, load average 3.9-6.9, host steal 0.0 %: all ten
# passed), max |e1| per vehicle over WINDOW_S: roll 0.0125-0.0526, pitch 0.0252-0.0714, yaw 0.0488-0.0950 deg;
# the bound is 3x the largest per axis, rounded down. A loop that lost the vehicle is degrees off.
PAIR_E1_BOUND_DEG = (0.15, 0.21, 0.28)
# The real-time pair flies at PAIR_CONTROL_RATE (control and state; physics 1 kHz), half the default, as
# the fault tests do: two stacks of four SCHED_FIFO nodes at 500 Hz, every stream signed, held 93 % of the
# project's two CPUs for 15 s in a fresh clone's wallclock pass (2026-12-25), and the fifo guard killed
# them (docs/vehicles.md).
PAIR_CONTROL_RATE = 250.0
BAD_NAMESPACES = {'a b': "the character ' ' is not allowed", '1abc': "the name '1abc' starts with a digit",
                  '/x//y': "it holds an empty name ('//')", 'veh1/': "it ends with '/'"}
NODES = ('plant_simulator', 'sensor_noise', 'reference_generator', 'rise_controller')
WINDOW_S = 4.0
ATTEMPTS = 2
STARTUP_TIMEOUT_S = 40.0
LOCKSTEP_FLIGHT_S = 40.0    # at most; the flight ends once both vehicles have sent LOCKSTEP_TICKS commands
LOCKSTEP_TICKS = 300
TOOLS = shutil.which('ros2') is not None and all(importlib.util.find_spec(m) for m in ('launch', 'launch_ros'))


# ----- the namespace rule -----

@pytest.mark.parametrize('text', ['', '/', 'veh1', '/veh1', 'fleet/veh_2', '/_a/b__c', 'a b', '1abc', '/x//y',
                                  'veh1/', 'a-b', '~a', '/veh1/2x', 'a.b', 'A' * 200, 'A' * 199])
def test_the_namespace_rule_is_rclpy_s(text):
    """Accepted exactly when rclpy accepts the absolute form (the length bound is ours: 200 characters,
    room for the stack's names under it)."""
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace
    absolute = text if text.startswith('/') else '/' + text
    try:
        validate_namespace(absolute)
        valid = len(absolute) <= 200
    except InvalidNamespaceException:
        valid = False
    if valid:
        assert check_namespace(text) == ('' if absolute == '/' else absolute)
    else:
        with pytest.raises(ValueError) as refused:
            check_namespace(text)
        assert str(refused.value).startswith(f'namespace {text!r}: ') and NAMESPACE_RULE in str(refused.value)


def test_heli_launch_refuses_a_bad_namespace_in_one_line(capsys):
    """The installed heli_launch: status 2, one line, nothing started; the other forms in this process."""
    done = subprocess.run([str(executable_path('heli_bringup', 'heli_launch')), '--namespace', 'a b'],
                          capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stderr.splitlines()) == (2, [f"error: --namespace 'a b': {BAD_NAMESPACES['a b']}; "
                                                               f'{NAMESPACE_RULE}']), done.stderr
    from heli_bringup.launcher import main
    for text, problem in BAD_NAMESPACES.items():
        with pytest.raises(SystemExit) as exited:
            main(['--namespace', text, '--record', '/nonexistent/never_made'])
        assert exited.value.code == 2
        assert capsys.readouterr().err.splitlines() == [f'error: --namespace {text!r}: {problem}; {NAMESPACE_RULE}']


@pytest.mark.skipif(not TOOLS, reason='ROS 2 tools absent; ./heli tools SOURCE_DIR installs them')
def test_ros2_launch_refuses_a_bad_namespace_before_any_node(ros_domain_id):
    done = subprocess.run(['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py', 'namespace:=1abc'],
                          capture_output=True, text=True, timeout=90, start_new_session=True)
    out = done.stdout + done.stderr
    assert done.returncode == 1, (done.returncode, out)
    assert f"namespace '1abc': the name '1abc' starts with a digit; {NAMESPACE_RULE}" in out, out
    assert 'process started' not in out, out


# ----- lockstep: two vehicles, two clocks, each equal to offline -----

def test_two_lockstep_vehicles_in_one_domain_each_equal_offline(ros_domain_id):
    """Two stacks under veh_a and veh_b in one domain, flown at once (one executor thread each), with
    different scenarios (seeds and reference amplitudes): each run equals the offline run of its own
    scenario, each plant publishes its vehicle's clock and each reference generator listens to that one
    only (none refused a /clock going backwards: the other vehicle's), and each diagnostics name tells the
    vehicle."""
    scenarios = {'veh_a': load_scenario('paper', {'duration': 1.0}),
                 'veh_b': load_scenario('paper', {'duration': 1.0, 'noise.seed': 12345, 'disturbance.seed': 99,
                                                  'reference.amplitude_deg': [5.0, -8.0, 12.0]})}
    stacks, collectors, done = {}, {}, {}
    try:
        for name, scenario in scenarios.items():
            stacks[name] = Stack(scenario, domain_id=ros_domain_id, duration=scenario.duration, namespace=name)
            collectors[name] = TrajectoryCollector(stacks[name], scenario.control_ticks + 1)
        threads = [threading.Thread(target=lambda n=name: done.__setitem__(n, stacks[n].spin_until_done(60.0)))
                   for name in stacks]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(90.0)
        for name, stack in stacks.items():
            assert done.get(name), f'{name}: the lockstep run did not complete'
            assert [p.topic_name for p in stack.plant.publishers if p.topic_name.endswith('clock')] == \
                [f'/{name}/clock']
            assert {s.topic_name for s in stack.reference.subscriptions if s.topic_name.endswith('clock')} == \
                {f'/{name}/clock'}
            assert stack.reference.refused_clock == 0, f'{name} refused {stack.reference.refused_clock} /clock'
            assert stack.plant.diagnostics.name == f'{name}/plant_simulator'
            assert stack.plant.loop.refused_commands == 0
            # The ticks the plant applied, as run_stack keeps them (the controller also answers the final state).
            trajectory = collectors[name].trajectory({'completed': True})
            applied = stack.plant.loop.control_tick + (1 if stack.plant.loop.crashed else 0)
            assert_equals_offline(trajectory.window(end=trajectory.t[applied - 1]), run_offline(scenarios[name]))
    finally:
        for stack in stacks.values():
            stack.close()


# Ten processes and two recorders at full lockstep speed. Twice (fresh clones' CI runs of 2026-12-25, 10:06
# beside the first pass's other worker, and 12:29 in the pass that runs alone) veh_c's recorder, under the
# genuine `ros2 launch`, took two messages of each topic and then none, while its loop flew on (the test
# counted its 300 commands) and the recorder stopped cleanly at SIGINT; the other vehicle's bag was complete.
# Not traced; a shared-memory port that a peer judged dead and rebuilt while its listener lived on would
# give exactly that (docs/timing_and_qos.md, "A restarted process and Fast DDS's shared memory"). Such a
# flight is flown once more (heli_testing.retry_policy kind 'deaf_recorder', its evidence the per-topic
# counts of the recorder's own bag against the commands counted; a second such flight fails the test), and any other
# shortfall of a bag fails at once.
LOCKSTEP_ATTEMPTS = 2
VEHICLES = {'veh_c': '/veh_c', 'fleet_veh_d': '/fleet/veh_d'}


def _fly_two_lockstep_vehicles(ros_domain_id, out):
    """Both vehicles launched (see the test), flown until each has sent LOCKSTEP_TICKS commands, stopped:
    ({vehicle: exit status}, {vehicle: commands counted})."""
    heli_launch = str(executable_path('heli_bringup', 'heli_launch'))
    launches = {'veh_c': (['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py', 'timing:=lockstep',
                           'namespace:=veh_c', 'record:=true', f'record_dir:={out / "veh_c"}'] if TOOLS else
                          [heli_launch, '--timing', 'lockstep', '--namespace', 'veh_c', '--record',
                           str(out / 'veh_c')]),
                'fleet_veh_d': [heli_launch, '--timing', 'lockstep', '--namespace', '/fleet/veh_d', '--record',
                                str(out / 'fleet_veh_d')]}
    out.mkdir(parents=True, exist_ok=True)
    logs = {name: open(out / f'{name}.log', 'w') for name in launches}
    procs = {}
    # The commands each vehicle's controller sent (not true_state: the plant's tick 0 waits for the
    # recorder's subscription to it, which another subscriber would stand in for).
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    node = Node('vehicles_test_commands', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    commands = {name: [0] for name in VEHICLES}
    for name, ns in VEHICLES.items():
        node.create_subscription(ServoCommand, f'{ns}/servo_command',
                                 lambda _, c=commands[name]: c.__setitem__(0, c[0] + 1),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    try:
        for name, argv in launches.items():
            procs[name] = subprocess.Popen(argv, stdout=logs[name], stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + LOCKSTEP_FLIGHT_S
        while time.monotonic() < deadline and min(c[0] for c in commands.values()) < LOCKSTEP_TICKS:
            executor.spin_once(timeout_sec=0.1)
    finally:
        codes = {name: _stop(proc) for name, proc in procs.items()}
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for log in logs.values():
            log.close()
    return codes, {name: c[0] for name, c in commands.items()}


@pytest.mark.wallclock
def test_two_lockstep_vehicles_as_processes_record_each_equal_offline(ros_domain_id, tmp_path):
    """Two lockstep vehicles at once, each recording, until both have sent LOCKSTEP_TICKS commands: veh_c under the
    genuine `ros2 launch ... timing:=lockstep namespace:=veh_c record:=true` (heli_launch where the tools
    are absent), /fleet/veh_d under `heli_launch --timing lockstep --namespace /fleet/veh_d --record DIR`.
    Each bag is readable and holds its vehicle from tick 0 (the plant waits for the recorder) on its own
    clock topic, every recorded tick equals the offline run, neither reference generator refused a /clock
    (the other vehicle's ticks), and both stop with status 0."""
    from heli_bags.reader import open_bag
    from heli_bags.stack import read_trajectory
    from heli_offline.fast_simulation import run_fast
    offline = run_fast(load_scenario('paper'))
    for attempt in range(1, LOCKSTEP_ATTEMPTS + 1):
        out = tmp_path / f'attempt{attempt}'
        codes, commands = _fly_two_lockstep_vehicles(ros_domain_id, out)
        deaf = []
        for name, ns in VEHICLES.items():
            assert codes[name] == 0, (out / f'{name}.log').read_text()[-3000:]
            bag = open_bag(out / name)
            assert f'{ns}/clock' in bag.topics and '/clock' not in bag.topics, sorted(bag.topics)
            # The vehicle's Foxglove layout (`python -m heli_viz.layout --namespace NS`) reads its bag: every
            # topic it names but the live server's own e1 is recorded.
            wanted = set(layout_topics(vehicle_layout(ns))) - {f'{ns}/tracking_error'}
            assert wanted and wanted <= set(bag.topics), sorted(wanted - set(bag.topics))
            assert all(t.startswith(f'{ns}/') or t in ('/diagnostics', '/parameter_events') for t in wanted), wanted
            recorded = read_trajectory(bag)
            ticks = np.round(recorded.t / 0.002).astype(int)
            assert ticks[0] == 0 and np.array_equal(ticks, np.arange(len(ticks))), f'{name}: ticks {ticks[:5]}...'
            lines = [line for line in (out / f'{name}.log').read_text().splitlines() if ' messages (' in line]
            if len(ticks) < LOCKSTEP_TICKS - 10:
                what = f'{name}: {len(ticks)} ticks recorded, {commands[name]} commands seen; the recorder: {lines}'
                evidence = deaf_recorder({topic: info.count for topic, info in bag.topics.items()},
                                         [f'{ns}/{topic}' for topic in ('true_state', 'measured_state', 'reference',
                                                                        'servo_command')],
                                         commands[name], LOCKSTEP_TICKS)
                deaf.append((what, evidence))
                continue
            for field in ('eta', 'eta_dot', 'eta_r', 'delta'):
                diff = np.max(np.abs(getattr(recorded, field) - getattr(offline, field)[ticks]))
                assert diff <= 1e-9, f'{name} {field}: max |recorded - offline| {diff:.3e}'
            refused = [dict((kv.key, kv.value) for kv in s.values).get('refused inputs: /clock backwards')
                       for _, _, data in bag.messages(topics=['/diagnostics'])
                       for s in bag.decode('/diagnostics', data).status if s.name == f'{ns[1:]}/reference_generator']
            assert refused and set(refused) == {'0'}, f'{name}: /clock refused {refused}'
        if not deaf:
            return
        what, evidence = deaf[0]
        if any(e is None for _, e in deaf):
            evidence = None
            what = '; '.join(w for w, e in deaf if e is None)
        verdicts.apply(decide('deaf_recorder', evidence, attempt, LOCKSTEP_ATTEMPTS, what))
        time.sleep(2.0)


# ----- real time: two vehicles as processes, recorded -----

class _Observer:
    """Each vehicle's true states and references (stamp ns, angles) and the shared /diagnostics, in a context
    of its own: the flight's live observer, on SCHED_FIFO below the nodes when they use it."""

    def __init__(self, domain_id, namespaces):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('vehicles_test_observer', context=self.context)
        self.states = {ns: [] for ns in namespaces}       # (stamp ns, tick, eta)
        self.references = {ns: [] for ns in namespaces}   # (stamp ns, eta_r)
        self.reports = []                                 # (stamp ns, name, level, message, {key: value})
        self.sampler = None                               # a StarvationWatch's sample_due, called while spinning
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for ns in namespaces:
            self.node.create_subscription(AttitudeState, f'/{ns}/true_state', self._on_state(self.states[ns]), qos,
                                          raw=True)
            self.node.create_subscription(AttitudeReference, f'/{ns}/reference',
                                          self._on_reference(self.references[ns]), qos, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, qos)
        from rclpy.experimental import EventsExecutor
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    @staticmethod
    def _on_state(store):
        def on_data(data):
            s = wire.decode_state(data)
            store.append((timeutil.from_msg(s.header.stamp), s.tick, tuple(s.eta.tolist())))
        return on_data

    @staticmethod
    def _on_reference(store):
        def on_data(data):
            r = wire.decode_reference(data)
            store.append((timeutil.from_msg(r.header.stamp), tuple(r.eta_r.tolist())))
        return on_data

    def _on_diagnostics(self, msg):
        self.reports += [(timeutil.from_msg(msg.header.stamp), s.name, s.level, s.message,
                          {kv.key: kv.value for kv in s.values}) for s in msg.status]

    def loop_delay_s(self, ns, start_ns, end_ns):
        """The largest loop delay, s, vehicle `ns`'s plant reported for [start, end) (500 Hz state periods)."""
        delays = [int(v['loop delay max (state periods)']) for t, name, _, _, v in self.reports
                  if name == f'{ns}/plant_simulator' and start_ns <= t < end_ns + int(1.1 * NS)
                  and str(v.get('loop delay max (state periods)', '')).isdigit()]
        return max(delays, default=0) * 0.002

    def first_integrated(self, ns):
        return next((stamp for stamp, tick, _ in self.states[ns] if tick >= 1), None)

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if self.sampler is not None:
                self.sampler()
        return predicate()

    def tracking(self, ns, start_ns, end_ns):
        """max |e1| per axis, deg, over the true states stamped in [start, end), the reference interpolated
        at each one's stamp (as test_stack_realtime.py judges it), and how many states that is."""
        refs = sorted(self.references[ns])
        ref_t = np.array([t for t, _ in refs], dtype=np.int64)
        ref_v = np.array([v for _, v in refs])
        window = [(t, eta) for t, _, eta in self.states[ns] if start_ns <= t < end_ns and ref_t[0] <= t <= ref_t[-1]]
        if not window:
            return np.full(3, np.inf), 0
        t = np.array([w for w, _ in window], dtype=np.int64) - ref_t[0]
        eta_r = np.column_stack([np.interp(t, ref_t - ref_t[0], ref_v[:, i]) for i in range(3)])
        return np.degrees(np.max(np.abs(eta_r - np.array([e for _, e in window])), axis=0)), len(window)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _stop(proc, timeout=20.0):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.wait()


def _node_pids(procs):
    """{'<vehicle>/<node>': pid} of the stack nodes under each launch process (not the recorder: an observer)."""
    import psutil
    found = {}
    for name, proc in procs.items():
        try:
            children = psutil.Process(proc.pid).children(recursive=True)
        except psutil.Error:
            continue
        for child in children:
            try:
                executable = os.path.basename(child.cmdline()[1]) if len(child.cmdline()) > 1 else ''
            except psutil.Error:
                continue
            if executable in NODES:
                found[f'{name}/{executable}'] = child.pid
    return found


def _fly_two(launches, domain_id, log_dir):
    """One attempt: both vehicles started, observed over the common window, stopped. Returns (failures that
    starvation in their window may explain, problems only the code can, the StarvationWatch, the observer's
    demonstrated losses). Called on the observers' SCHED_FIFO priority where the nodes use theirs: the
    observer's DDS threads, made here, take it too."""
    log_dir.mkdir()
    logs = {name: open(log_dir / f'{name}.log', 'w') for name in launches}
    procs, failures, problems, lost = {}, [], [], []
    observer = _Observer(domain_id, list(launches))
    watch = StarvationWatch(lambda: _node_pids(procs), thread=False)
    observer.sampler = watch.sample_due
    try:
        started_ns = time.time_ns()
        for name, argv in launches.items():
            procs[name] = subprocess.Popen(argv, stdout=logs[name], stderr=subprocess.STDOUT,
                                           start_new_session=True)
        flying = observer.spin_until(lambda: all(observer.first_integrated(n) for n in launches) or any(
            p.poll() is not None for p in procs.values()), STARTUP_TIMEOUT_S)
        if any(p.poll() is not None for p in procs.values()):
            problems.append(f'a launch exited: {[p.poll() for p in procs.values()]}')
        elif not flying:
            failures.append(sustained(f'not both vehicles integrating within {STARTUP_TIMEOUT_S:g} s', started_ns,
                                      time.time_ns()))
        else:
            last = max(observer.first_integrated(n) for n in launches)
            end = last + int((TRACKING_AFTER_S + WINDOW_S) * NS)
            observer.spin_until(lambda: time.time_ns() > end + int(1.2 * NS), 30.0)
            if any(p.poll() is not None for p in procs.values()):
                problems.append(f'a launch exited during the flight: {[p.poll() for p in procs.values()]}')
    finally:
        codes = {name: _stop(proc) for name, proc in procs.items()}
        observer.close()
        for log in logs.values():
            log.close()
    tails = '\n'.join(f'--- {n}\n' + '\n'.join((log_dir / f'{n}.log').read_text().splitlines()[-12:])
                      for n in launches)
    # After a start-up that did not happen (a starved host), a slow stop follows from it: it is that failure's.
    if codes != {name: 0 for name in launches} and not failures:
        problems.append(f'exit codes {codes}')
    if failures or problems:
        return failures, problems + ([tails] if problems else []), watch, lost
    # One window for both, from TRACKING_AFTER_S after the later start: the vehicles fly side by side in it
    # (the other one's start-up, imports and discovery on the same two cores, is over).
    start, end = last + int(TRACKING_AFTER_S * NS), last + int((TRACKING_AFTER_S + WINDOW_S) * NS)
    for name in launches:
        e1, count = observer.tracking(name, start, end)
        delay_s = observer.loop_delay_s(name, start, end)
        print(f'{name}: max |e1| roll/pitch/yaw {np.round(e1, 4).tolist()} deg over {count} true states; the '
              f"plant's largest loop delay {1e3 * delay_s:.0f} ms; host steal {watch.steal_percent():.1f} %")
        # The observer's count: a shortfall is the observer's loss as often as the stack's (never evidence for
        # a failure); the tracking is judged on the states it received, at least half of them.
        expected = int(WINDOW_S * PAIR_CONTROL_RATE)
        if count < 0.5 * expected:
            # The reference generator's own count of what it published against what the observer received:
            # an observer that lost them measured nothing (retry_policy 'observer_loss').
            span = published_between([(t, n, v) for t, n, _, _, v in observer.reports],
                                     f'{name}/reference_generator', 'published (total)', start, end)
            loss = span and observer_loss(sum(span[0] <= t <= span[1] for t, _ in observer.references[name]),
                                          span[2], 0.01, observer=f'the observer of {name}')
            if loss:
                lost.append(loss[0])
                continue
            failures.append(stream_short(f'{name}: {count} of {expected} true states in the window', start, end,
                                         (expected - count) / PAIR_CONTROL_RATE))
        for axis, value, bound in zip(('roll', 'pitch', 'yaw'), e1, PAIR_E1_BOUND_DEG):
            if not value <= bound:
                what = f'{name} {axis}: max |e1| {value:.4f} deg > {bound} deg'
                failures.append(loop_stall(what, start, end, delay_s) or slow_host(
                    what, start, end, max(delay_s, 0.002), excess_share((value,), (bound,))))
    names = {r[1] for r in observer.reports}
    if not {f'{ns}/{node}' for ns in launches for node in NODES} <= names:
        problems.append(f'diagnostics names: {sorted(names)}')
    for stamp, name, level, message, _ in observer.reports:
        if level >= DiagnosticStatus.ERROR and start <= stamp < end + NS:
            if name.endswith('/rise_controller'):   # a failsafe: its inputs paused for input_timeout
                failures.append(Failure(f'{name}: ERROR {message}', stamp - int(1.25 * NS), stamp, 0.25))
            elif name.endswith('/plant_simulator') and message.startswith('crashed'):
                # A crash: the host's only after a stall of the loop long enough to explain it.
                ns = name.split('/')[0]
                delay_s = observer.loop_delay_s(ns, observer.first_integrated(ns), stamp)
                if delay_s >= SHORTEST_CRASH_STALL_S:
                    failures.append(Failure(f'{name}: {message} (loop delay {1e3 * delay_s:.0f} ms)',
                                            observer.first_integrated(ns), stamp, delay_s))
                else:
                    problems.append(f'{name}: {message}; its largest loop delay {1e3 * delay_s:.0f} ms')
                break
            elif name.endswith('/plant_simulator'):  # refused commands, a second writer: never the host's
                problems.append(f'{name}: ERROR {message}')
    return failures, problems + ([tails] if problems else []), watch, lost


def pair_parameter_file(directory):
    """The pair's parameter file: the paper's scenario at PAIR_CONTROL_RATE, real time, no end (keyed
    `/**/<node>`: it serves either namespace)."""
    from heli_bringup.launcher import write_parameter_file
    from heli_bringup.stack_parameters import stack_parameters
    scenario = load_scenario('paper', {'control_rate': PAIR_CONTROL_RATE})
    return write_parameter_file(stack_parameters(scenario, 'realtime', 0.0), directory)


def test_two_realtime_vehicles_track_side_by_side_and_record(ros_domain_id, tmp_path, realtime_flight):
    """veh_a under `ros2 launch ... namespace:=veh_a record:=true` (heli_launch where the tools are absent),
    veh_b under `heli_launch --namespace /veh_b`, both real time with the settings README says to run with:
    over WINDOW_S from TRACKING_AFTER_S after the later one's first integrated state, each tracks within
    PAIR_E1_BOUND_DEG; no controller fails safe and no plant reports an
    ERROR (a refused command, a second writer); the reports name their vehicle; both stop with status 0,
    and veh_a's bag reads back as its own flight. A failed attempt is flown again (ATTEMPTS in all) only
    when starvation of the nodes or the host in each failure's window explains it (heli_testing.retry_policy,
    as test_stack_realtime.py), and ends not judged when every attempt was so starved."""
    from heli_bags.reader import open_bag
    from heli_bags.stack import read_trajectory
    settings = ['--rt-priority', '40', '--gc-mode', 'freeze'] if realtime_flight.fifo else []
    heli_launch = str(executable_path('heli_bringup', 'heli_launch'))
    params = str(pair_parameter_file(tmp_path))
    verdicts.flying()
    for attempt in range(1, ATTEMPTS + 1):
        bag = tmp_path / f'bag_a{attempt}'
        launches = {
            'veh_a': (['ros2', 'launch', 'heli_bringup', 'heli_stack.launch.py', 'namespace:=veh_a', 'record:=true',
                       f'record_dir:={bag}', f'params_file:={params}', *realtime_flight.launch_arguments()]
                      if TOOLS else
                      [heli_launch, '--namespace', 'veh_a', '--record', str(bag), '--params-file', params, *settings]),
            'veh_b': [heli_launch, '--namespace', '/veh_b', '--params-file', params, *settings]}
        with realtime_flight.observer():
            failures, problems, watch, lost = _fly_two(launches, ros_domain_id, tmp_path / f'attempt{attempt}')
        if problems:
            raise AssertionError('\n'.join(problems + [f.what for f in failures]))
        if lost and not failures:
            verdicts.apply(decide('observer_loss', '; '.join(lost), attempt, ATTEMPTS))
            time.sleep(3.0)
            continue
        if not failures:
            break
        decision = decide_starved(failures, watch.samples, watch.steal_samples, attempt, ATTEMPTS)
        verdicts.apply(decision)
        time.sleep(3.0)
    # record:=true: a bag of veh_a alone, readable as a flight (the namespace found from its topics).
    recorded = open_bag(bag)
    assert {'/veh_a/true_state', '/veh_a/servo_command', '/veh_a/reference'} <= set(recorded.topics), \
        sorted(recorded.topics)
    assert not [t for t in recorded.topics if t.startswith('/veh_b/') or t == '/true_state'], sorted(recorded.topics)
    assert len(read_trajectory(recorded).t) > 500
    print(f'ros2 launch used: {TOOLS}')
