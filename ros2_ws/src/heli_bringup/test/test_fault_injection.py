"""Fault injection into the stack running as separate processes in real time (issue part 3).

Each test starts a `heli_record` subprocess (the bag), an in-test probe node (a Context of its own on
the test's DDS domain: servo_command, rise_state, true_state, measured_state, /diagnostics) and the four
nodes through heli_bringup.launcher.launch, injects one fault, and asserts its outcome; then it stops the
recorder with SIGINT and checks that no data was lost from the bag: the recorder exited 0, the bag holds
exactly the messages the probe received on each of its four stack topics over the time both were
listening, the plant's true_state never paused while the plant was flying (it publishes while the
controller or the noise node is dead), and rise_state ticks count 0, 1, 2, ... within each t0 segment.

Kill = SIGKILL of that child of the ProcessGroup; restart = the same executable with the same parameter
file (launcher.executable_path + ProcessGroup.start). Restart to first output takes 2-4 s on this
machine (Python start-up twice over, the .pth re-exec, then DDS discovery).

The physics that shapes the kill tests (measured offline with heli_sim.plant + heli_control.rise and in
these tests):
- Servo centre is far from hover trim in this model, and the trim depends on the attitude (delta_ped
  from -2.4 at eta = 0 to +0.6 at the paper's attitude at t = 11 s) and on the disturbance. So the kill
  tests fly the paper's scenario in hover: reference eta = 0, disturbance off, the paper's sensor noise
  (sigma 0.022 / 0.034 / 0.045 deg, rates a tenth), published gains, and the controller's
  `neutral_command` set to the hover trim `load_model('default').trim_command()` (about
  [-0.310, -0.082, -2.403]). With servo centre (the default, zeros) the helicopter crosses the 80 deg
  crash limit 0.3 s into the failsafe; with the paper's sine and disturbance the eta = 0 trim gives out
  within 0.6-0.8 s. (The default's semantics, servo-centre neutral commands, are asserted in
  test_failsafes.py.)
- Stale data: until `input_timeout` has passed the controller keeps computing, every tick, from the last
  measurement it got, so its integrators (Pi: beta per second) wind up on a frozen error. Offline, 0.05 s
  of that crashes the helicopter with the published gains, 0.25 s (the node's default timeout) puts it at
  60 deg yaw by the time the failsafe engages; 0.01-0.02 s is survivable. The noise-kill test therefore
  sets input_timeout = KILL_INPUT_TIMEOUT_S (0.02 s; the measurement stream's largest gap measured here
  was 8 ms, so it does not trip in normal running). See test_failsafes.py for the wind-up itself.
- The failsafe's hover trim holds this (open-loop unstable) helicopter for a few seconds: in real time
  roll and yaw drifted to about 15 deg over a 4 s failsafe. The noise node is restarted as soon as the
  failsafe is seen.
- Recovery (the controller's documented transition: integrators reset, t0 restarted) restarts the RISE
  law at delta(t0) = 0, servo centre, not at the trim it held: a bump of about 2.4 servo units on delta_ped,
  a few degrees of yaw before the loop settles.
- Controller killed: the plant holds the last command, one sample of a signal that chatters (the RISE
  sgn term and the noise: std about 0.02 / 0.01 / 0.07 servo units here; c12 W turns 0.02 on delta_lon into
  about 1 N m of yaw torque). The helicopter crashes 1.2-1.6 s after the kill (offline and in real time),
  before a restarted controller can be up (2-4 s): the plant declares the crash and stops, and the
  restarted controller, with no measurement, holds the failsafe. The test asserts that outcome (and, if a
  faster machine gets the controller back first, that the loop resumes from t0).

Figures and bounds: the constants below, each with what was measured.
"""

import collections
import math
import os
import signal
import subprocess
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from heli_common import timeutil
from heli_common.topics import (CONTROLLER_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, STREAM_QOS,
                                TRUE_STATE)
from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand

from heli_bringup import bag_io
from heli_bringup.launcher import EXECUTABLES, executable_path, launch, write_parameter_file
from heli_bringup.scenario import load_scenario
from heli_bringup.stack_parameters import stack_parameters

DEG = math.pi / 180.0
NS = timeutil.NS_PER_S
CONTROL_RATE = 500.0
TICK_S = 1.0 / CONTROL_RATE
KILL_INPUT_TIMEOUT_S = 0.02     # the controller's failsafe timeout in the noise-kill test (module docstring)
CONTROLLER_KILL_INPUT_TIMEOUT_S = 0.25   # the node's default: no input goes stale in that test
STARTUP_TIMEOUT_S = 40.0        # launch -> first rise_state (discovery of 4 processes on a busy machine)
WARM_UP_S = 3.0                 # first rise_state -> fault: the start-up transient has settled to < 1 deg
# Failsafe latency: first NEUTRAL command after the newest measurement, at most input_timeout + one tick;
# FAILSAFE_JITTER_S more for the timer of a process sharing 2 cores with five others (measured: ...).
FAILSAFE_JITTER_S = 0.03

# Recovery after a kill and restart: max |eta| (hover: |e1| from the true state) over the second after
# RECOVERY_WITHIN_S from the first tick of the recovered loop must be within RECOVERY_BOUND_DEG.
RECOVERY_WITHIN_S = 3.0
RECOVERY_BOUND_DEG = (1.0, 1.0, 2.0)
# Before the fault, a sanity bound (the loop is tracking): 3 s after start the hover transient leaves up to
# 3.2 deg of yaw (measured) in real time.
PRE_FAULT_BOUND_DEG = (2.0, 2.0, 5.0)
TRUE_STATE_MAX_GAP_S = 0.1      # the plant publishes at 500 Hz; no pause longer than this, ever

BAG_EDGE_S = 0.2                # bag vs probe: compared inside their common time span minus this margin


def fault_scenario():
    """The paper's scenario in hover (see the module docstring): reference eta = 0, no disturbance, the
    paper's 50 dB noise given as sigma (an SNR against a constant reference would be no noise)."""
    paper = load_scenario('paper')
    sigma_deg = np.degrees(paper.noise.sigma)
    return load_scenario('paper', {
        'reference': {'shape': 'constant'},
        'disturbance': {'enabled': False},
        'noise': {'sigma_eta_deg': sigma_deg[:3].tolist(), 'sigma_eta_dot_deg': sigma_deg[3:].tolist(),
                  'seed': int(paper.noise.seed)},
    })


def realtime_parameters(scenario, **controller):
    params = stack_parameters(scenario, 'realtime', 0.0)
    params['rise_controller'].update(controller)
    return params


def fault_parameters(input_timeout=KILL_INPUT_TIMEOUT_S):
    """The kill tests' stack: the hover scenario, hover-trim failsafe."""
    scenario = fault_scenario()
    return realtime_parameters(scenario, neutral_command=hover_trim(), input_timeout=input_timeout)


def hover_trim():
    return [float(v) for v in fault_scenario().model.trim_command()]


# ----- probe -------------------------------------------------------------------------------------------

Command = collections.namedtuple('Command', 'recv stamp mode delta measurement_tick')
RiseState = collections.namedtuple('RiseState', 'recv stamp tick t0 e1 integral pi')
State = collections.namedtuple('State', 'recv stamp tick status eta finite')
Report = collections.namedtuple('Report', 'recv stamp name level message values')


class Probe:
    """Subscribes the stack's outputs in a Context of its own (EventsExecutor: it keeps up with the
    ~2.5k msg/s of the stack); stores compact tuples, receive time in time.monotonic()."""

    def __init__(self, domain_id):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('fault_probe', context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.commands, self.rise_states, self.true_states, self.measured = [], [], [], []
        self.reports = []
        self.neutral_count = 0          # O(1) state for the predicates of spin_until (called per event)
        self.crash = None
        self.node.create_subscription(ServoCommand, SERVO_COMMAND, self._on_command, qos)
        self.node.create_subscription(RiseControllerState, CONTROLLER_STATE, self._on_rise_state, qos)
        self.node.create_subscription(AttitudeState, TRUE_STATE, self._on_state(self.true_states), qos)
        self.node.create_subscription(AttitudeState, MEASURED_STATE, self._on_state(self.measured), qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, qos)
        from rclpy.experimental import EventsExecutor
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_command(self, m):
        if m.mode == ServoCommand.MODE_NEUTRAL:
            self.neutral_count += 1
        self.commands.append(Command(time.monotonic(), timeutil.from_msg(m.header.stamp), m.mode,
                                     (m.delta_lon, m.delta_lat, m.delta_ped), m.measurement_tick))

    def _on_rise_state(self, m):
        self.rise_states.append(RiseState(time.monotonic(), timeutil.from_msg(m.header.stamp), m.tick,
                                          timeutil.from_msg(m.t0), tuple(m.e1), tuple(m.integral_e2),
                                          tuple(m.pi)))

    def _on_state(self, store):
        def on_message(m):
            values = (*m.eta, *m.eta_dot)
            state = State(time.monotonic(), timeutil.from_msg(m.header.stamp), m.tick, m.status, tuple(m.eta),
                          all(math.isfinite(v) for v in values))
            store.append(state)
            if m.status == AttitudeState.STATUS_CRASHED and store is self.true_states and self.crash is None:
                self.crash = state
        return on_message

    def _on_diagnostics(self, m):
        for s in m.status:
            self.reports.append(Report(time.monotonic(), timeutil.from_msg(m.header.stamp), s.name,
                                       s.level, s.message, {kv.key: kv.value for kv in s.values}))

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout, check_every=0.01):
        """Spin until `predicate()` holds (checked every `check_every` s, not per message: the probe must
        keep up with the stack) or `timeout` s have passed; returns the predicate's last value."""
        deadline = time.monotonic() + timeout
        next_check = 0.0
        while True:
            now = time.monotonic()
            if now >= next_check:
                if predicate():
                    return True
                next_check = now + check_every
            if now >= deadline:
                return predicate()
            self.executor.spin_once(timeout_sec=0.005)

    def lag(self):
        """Largest delay, s, from a true state's stamp (system time) to its reception by the probe."""
        offset = time.time() - time.monotonic()
        return max(s.recv + offset - s.stamp / NS for s in self.true_states) if self.true_states else 0.0

    def diagnostics(self, name, since=None):
        return [r for r in self.reports if r.name == name and (since is None or r.recv >= since)]

    def crashed(self):
        return self.crash is not None

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# ----- the stack, the recorder -------------------------------------------------------------------------

PACKAGES = {name: (package, executable) for package, executable, name in EXECUTABLES}


class FaultStack:
    """Recorder subprocess, probe and the four node processes; `kill` and `restart` one node."""

    def __init__(self, params, domain_id, tmp_path, label='stack'):
        tmp_path = tmp_path / label
        tmp_path.mkdir()
        self.tmp = tmp_path
        self.env = os.environ.copy()
        assert self.env['ROS_DOMAIN_ID'] == str(domain_id)
        self.parameter_file = write_parameter_file(params, tmp_path)
        self.params = params
        self.bag_path = tmp_path / 'bag'
        self.recorder_log = open(tmp_path / 'recorder.log', 'w')
        self.recorder = subprocess.Popen(
            [str(executable_path('heli_bringup', 'heli_record')), '-o', str(self.bag_path), '--timing', 'realtime'],
            env=self.env, stdout=self.recorder_log, stderr=subprocess.STDOUT)
        self.probe = Probe(domain_id)
        self.group = launch(self.parameter_file, env=self.env, log_dir=tmp_path)
        self.killed = set()
        self.recorder_code = None
        self.codes = None

    def wait_running(self, timeout=STARTUP_TIMEOUT_S):
        """Until the loop runs and the recorder subscribes (it starts first but may come up last: about
        5 s of imports on a busy machine)."""
        node = self.probe.node
        ok = self.probe.spin_until(lambda: self.failed() or self.recorder.poll() is not None or (
            len(self.probe.rise_states) > 10 and node.count_subscribers('/' + CONTROLLER_STATE) >= 2), timeout)
        assert not self.failed(), f'a node exited: {self.failed()}\n{self.log_tails()}'
        assert self.recorder.poll() is None, f'heli_record exited: {self.recorder.returncode}\n{self.log_tails()}'
        assert ok, f'no rise_state or no recorder within {timeout:g} s\n{self.log_tails()}'

    def failed(self):
        return [(n, c) for n, c in self.group.poll_failed() if n not in self.killed]

    def child(self, name):
        return next(proc for n, proc, _ in reversed(self.group.children) if n == name)

    def kill(self, name):
        proc = self.child(name)
        proc.kill()
        proc.wait(timeout=5.0)
        self.killed.add(name)
        return time.monotonic()

    def restart(self, name):
        package, executable = PACKAGES[name]
        argv = [str(executable_path(package, executable)), '--ros-args', '--params-file', str(self.parameter_file)]
        self.group.start(f'{name}_restarted', argv, env=self.env, log_dir=self.tmp)
        return time.monotonic()

    def stop_recorder(self, timeout=10.0):
        self.recorder.send_signal(signal.SIGINT)
        try:
            self.recorder_code = self.recorder.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.recorder.kill()
            self.recorder_code = self.recorder.wait()
        self.recorder_log.close()
        return self.recorder_code

    def close(self):
        if self.codes is None:
            if self.recorder_code is None:
                self.stop_recorder()
            self.codes = self.group.stop(grace=3.0)
            self.probe.close()
        return self.codes

    def log_tails(self, lines=8):
        out = []
        for path in sorted(self.tmp.glob('*.log')):
            out.append(f'--- {path.name}\n' + '\n'.join(path.read_text(errors='replace').splitlines()[-lines:]))
        return '\n'.join(out)


@pytest.fixture
def make_stack(ros_domain_id, tmp_path):
    stacks = []

    def make(params, label='stack'):
        stack = FaultStack(params, ros_domain_id, tmp_path, label)
        stacks.append(stack)
        return stack
    yield make
    for stack in stacks:
        stack.close()


# ----- checks ------------------------------------------------------------------------------------------

def finish_and_check_bag(stack, segments=None):
    """Stop the recorder (SIGINT), then the stack; check that no data was lost from the bag (module
    docstring). `segments`: the number of t0 segments rise_state must show (1 + recoveries)."""
    probe = stack.probe
    probe.spin_for(0.3)
    code = stack.stop_recorder()
    probe.spin_for(0.1)
    codes = stack.close()
    assert code == 0, f'heli_record exited with {code}\n{stack.log_tails()}'
    unexpected = {n: c for n, c in codes.items() if c != 0 and n not in stack.killed}
    assert not unexpected, f'exit codes {codes}\n{stack.log_tails()}'

    with bag_io.open_bag(stack.bag_path) as bag:
        assert not bag.recovered
        recorded = {name: [] for name in (TRUE_STATE, MEASURED_STATE, SERVO_COMMAND, CONTROLLER_STATE)}
        rise = []
        true_ticks = []
        for topic, _, data in bag.messages(topics=['/' + name for name in recorded]):
            msg = bag.decode(topic, data)
            name = topic[1:]
            stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
            recorded[name].append(stamp)
            if name == CONTROLLER_STATE:
                rise.append((msg.t0.sec * NS + msg.t0.nanosec, msg.tick))
            elif name == TRUE_STATE:
                true_ticks.append((stamp, msg.tick, msg.status))

    received = {TRUE_STATE: [s.stamp for s in probe.true_states], MEASURED_STATE: [s.stamp for s in probe.measured],
                SERVO_COMMAND: [c.stamp for c in probe.commands],
                CONTROLLER_STATE: [s.stamp for s in probe.rise_states]}
    report = []
    for name in recorded:
        bag_stamps, probe_stamps = recorded[name], received[name]
        assert bag_stamps, f'{name}: nothing recorded'
        lo = max(min(bag_stamps), min(probe_stamps)) + BAG_EDGE_S * NS
        hi = min(max(bag_stamps), max(probe_stamps)) - BAG_EDGE_S * NS
        in_bag = collections.Counter(s for s in bag_stamps if lo <= s <= hi)
        in_probe = collections.Counter(s for s in probe_stamps if lo <= s <= hi)
        missing, extra = in_probe - in_bag, in_bag - in_probe
        report.append(f'{name} {sum(in_bag.values())} ({sum(extra.values())} the probe missed)')
        # Every message the probe got is in the bag. The bag may hold more: a restarted publisher's first
        # messages reach whichever subscriber discovery matches first (volatile QoS).
        assert not missing, (f'{name}: over {(hi - lo) / NS:.1f} s the bag lacks {sum(missing.values())} of the '
                             f'{sum(in_probe.values())} messages the probe received')
        if name in (TRUE_STATE, CONTROLLER_STATE):
            twice = [s for s, n in collections.Counter(bag_stamps).items() if n > 1]
            assert not twice, f'{name}: {len(twice)} messages recorded twice'
    print('bag vs probe over the common span: ' + ', '.join(report) + f'; probe lag max {probe.lag() * 1e3:.1f} ms')

    # The plant never paused, whatever else was dead; its tick never went back.
    stamps = np.array([s for s, _, _ in true_ticks])
    gap = np.max(np.diff(stamps)) / NS
    assert gap <= TRUE_STATE_MAX_GAP_S, f'true_state paused for {gap:.3f} s'
    ticks = [t for _, t, _ in true_ticks]
    assert all(b >= a for a, b in zip(ticks, ticks[1:])), 'true_state tick went back'

    # rise_state: 0, 1, 2, ... within each t0 segment.
    by_t0 = collections.OrderedDict()
    for t0, tick in rise:
        by_t0.setdefault(t0, []).append(tick)
    for i, (t0, ticks) in enumerate(by_t0.items()):
        first = ticks[0] if i == 0 else 0   # the recorder may have joined after the very first tick
        assert ticks == list(range(first, first + len(ticks))), \
            f'rise_state segment {i} (t0 {t0}): ticks not contiguous from {first}'
    if segments is not None:
        assert len(by_t0) == segments, f'{len(by_t0)} t0 segments in the bag, expected {segments}'


def max_abs_eta_deg(states, start, end):
    """max |eta| per axis, deg, of true states received in [start, end) (monotonic seconds)."""
    window = [s.eta for s in states if start <= s.recv < end]
    assert window, f'no true state in [{start:.2f}, {end:.2f})'
    return np.degrees(np.max(np.abs(np.array(window)), axis=0))


def settle_time(states, start, bound_deg):
    """Seconds after `start` (monotonic) of the last true state outside `bound_deg`."""
    last = start
    for s in states:
        if s.recv >= start and np.any(np.abs(np.degrees(s.eta)) > bound_deg):
            last = s.recv
    return last - start


def _fmt(v):
    return '/'.join(f'{x:.3f}' for x in v)


# ----- tests -------------------------------------------------------------------------------------------

def test_noise_node_killed_failsafe_then_recovery(make_stack):
    """Noise node SIGKILLed: the controller commands neutral_command (hover trim) with MODE_NEUTRAL within
    input_timeout (+ one tick) and reports ERROR; the noise node restarted, the loop recovers through a
    reset (rise_state tick 0 at a new t0, integrators zero) and tracking returns within RECOVERY_WITHIN_S."""
    trim = hover_trim()
    stack = make_stack(fault_parameters())
    probe = stack.probe
    stack.wait_running()
    neutral_at_start = probe.neutral_count     # the controller's start-up failsafe, before its inputs came
    probe.spin_for(WARM_UP_S)
    pre = max_abs_eta_deg(probe.true_states, time.monotonic() - 1.0, time.monotonic())
    assert probe.neutral_count == neutral_at_start and not probe.crashed(), \
        'failsafe or crash before the fault (input_timeout too short for the machine\'s scheduling?)'

    n_commands, n_neutral = len(probe.commands), probe.neutral_count
    t_kill = stack.kill('sensor_noise')
    assert probe.spin_until(lambda: probe.neutral_count > n_neutral, 2.0), f'no failsafe after the noise node was killed\n{stack.log_tails()}'
    n_rise = len(probe.rise_states)
    t_restart = stack.restart('sensor_noise')
    i_neutral = next(i for i in range(n_commands, len(probe.commands))
                     if probe.commands[i].mode == ServoCommand.MODE_NEUTRAL)
    first_neutral = probe.commands[i_neutral]
    last_measurement = max(s.stamp for s in probe.measured)
    latency = (first_neutral.stamp - last_measurement) / NS
    assert probe.spin_until(lambda: len(probe.rise_states) > n_rise or probe.crashed(), 25.0), \
        f'no recovery after the noise node was restarted\n{stack.log_tails()}'
    assert not probe.crashed(), f'the plant crashed in the failsafe\n{stack.log_tails()}'
    recovery = probe.rise_states[n_rise]
    t_recovered = recovery.recv
    probe.spin_for(RECOVERY_WITHIN_S + 1.0)
    after = max_abs_eta_deg(probe.true_states, t_recovered + RECOVERY_WITHIN_S, t_recovered + RECOVERY_WITHIN_S + 1.0)
    settle = settle_time(probe.true_states, t_recovered, np.array(RECOVERY_BOUND_DEG))
    failsafe_commands = [c for c in probe.commands[i_neutral:] if c.stamp < recovery.stamp]
    errors = [r for r in probe.diagnostics('rise_controller', since=t_kill)
              if first_neutral.stamp < r.stamp < recovery.stamp]
    peak = max_abs_eta_deg(probe.true_states, t_kill, t_recovered + RECOVERY_WITHIN_S)
    print(f'noise kill: failsafe {latency * 1e3:.1f} ms after the newest measurement; restart -> recovered loop '
          f'{t_recovered - t_restart:.2f} s (failsafe {t_recovered - first_neutral.recv:.2f} s); |eta| max deg: '
          f'before {_fmt(pre)}, failsafe and recovery {_fmt(peak)}, {RECOVERY_WITHIN_S:g}-{RECOVERY_WITHIN_S + 1:g} '
          f's after recovery {_fmt(after)}; within {RECOVERY_BOUND_DEG} deg {settle:.2f} s after recovery')

    assert latency > KILL_INPUT_TIMEOUT_S, f'failsafe {latency:.4f} s after the newest measurement: before the timeout'
    assert latency <= KILL_INPUT_TIMEOUT_S + TICK_S + FAILSAFE_JITTER_S, \
        f'failsafe {latency:.4f} s after the newest measurement: input_timeout {KILL_INPUT_TIMEOUT_S} s + one tick exceeded'
    assert errors and all(r.level == DiagnosticStatus.ERROR and 'failsafe' in r.message for r in errors), \
        [(r.level, r.message) for r in errors]
    assert all(c.mode == ServoCommand.MODE_NEUTRAL and list(c.delta) == trim for c in failsafe_commands), \
        'a failsafe command that is not the neutral command'
    span = (failsafe_commands[-1].stamp - failsafe_commands[0].stamp) / NS
    assert len(failsafe_commands) >= 0.8 * CONTROL_RATE * span, f'{len(failsafe_commands)} neutral commands in {span:.2f} s'
    assert recovery.tick == 0 and abs(recovery.t0 - recovery.stamp) <= 1000, 'recovery is not a reset at t0'
    assert recovery.integral == (0.0, 0.0, 0.0) and recovery.pi == (0.0, 0.0, 0.0)
    assert np.all(pre <= PRE_FAULT_BOUND_DEG), f'not tracking before the fault: {_fmt(pre)} deg'
    assert np.all(after <= RECOVERY_BOUND_DEG), \
        f'tracking not back {RECOVERY_WITHIN_S:g} s after recovery: max |e1| {_fmt(after)} deg > {RECOVERY_BOUND_DEG}'
    finish_and_check_bag(stack, segments=2)


def test_controller_killed_plant_holds_its_command(make_stack):
    """Controller SIGKILLed: no command from anyone; the plant goes on integrating and publishing with the
    last command held and reports that command and its age on /diagnostics (WARN while flying); the held
    command does not hold this helicopter (module docstring), so the plant declares a crash, says so once
    and stops; the restarted controller comes up and, with no measurement, commands the failsafe. Should
    the restart beat the crash (a faster machine), the loop must resume from t0 instead."""
    trim = hover_trim()
    stack = make_stack(fault_parameters(input_timeout=CONTROLLER_KILL_INPUT_TIMEOUT_S))
    probe = stack.probe
    stack.wait_running()
    neutral_at_start = probe.neutral_count
    probe.spin_for(WARM_UP_S)
    pre = max_abs_eta_deg(probe.true_states, time.monotonic() - 1.0, time.monotonic())
    assert probe.neutral_count == neutral_at_start and not probe.crashed(), 'failsafe or crash before the fault'

    t_kill = stack.kill('rise_controller')
    probe.spin_for(0.05)
    last = probe.commands[-1]
    n_commands, n_rise = len(probe.commands), len(probe.rise_states)
    t_restart = stack.restart('rise_controller')
    # The restarted controller's first command, active (the plant still flying) or neutral (its start-up
    # failsafe: no measurement yet, or none ever since the plant crashed).
    assert probe.spin_until(lambda: len(probe.commands) > n_commands, 15.0), \
        f'the restarted controller does not command\n{stack.log_tails()}'
    t_back = probe.commands[n_commands].recv
    probe.spin_for(2.0)
    crash = probe.crash
    resumed = probe.rise_states[n_rise] if len(probe.rise_states) > n_rise else None
    if resumed is not None:
        probe.spin_for(RECOVERY_WITHIN_S + 1.0)
    # The plant's reports while it held the dead controller's last command. The restarted controller may
    # reach the plant (its start-up failsafe: neutral commands) before the probe sees it: a report with
    # another command is past the hold.
    expected = ', '.join(f'{v:.6g}' for v in last.delta)
    reports = probe.diagnostics('plant_simulator', since=t_kill + 0.15)
    held = [r for r in reports if r.values['command (delta_lon, delta_lat, delta_ped)'] == expected]
    taken_over = [r for r in reports if r not in held]
    flying = [s for s in probe.true_states if t_kill <= s.recv < (crash.recv if crash else t_back)]
    print(f'controller kill: {"crash %.2f s after the kill" % (crash.recv - t_kill) if crash else "no crash"}; '
          f'restart -> first command {t_back - t_restart:.2f} s; plant reports while the controller was dead: '
          + '; '.join(f"{r.level[0] if isinstance(r.level, bytes) else r.level}/{r.message}/age "
                      f"{r.values['age of held command (s)']}" for r in held) + f'; |eta| max before {_fmt(pre)} deg')

    assert np.all(pre <= PRE_FAULT_BOUND_DEG), f'not tracking before the fault: {_fmt(pre)} deg'
    # While dead: no command from anyone.
    assert all(c.recv >= t_restart for c in probe.commands[n_commands:]), 'a command while the controller was dead'
    # The plant flew on, integrating and publishing at its rate, with the last command held ...
    span = flying[-1].recv - flying[0].recv
    assert len(flying) >= 0.8 * CONTROL_RATE * span, f'{len(flying)} true states in {span:.2f} s'
    assert len({s.eta for s in flying}) > 0.9 * len(flying), 'the plant stopped integrating'
    # ... and said so: the held command, its age growing from the last command, WARN (ERROR once crashed).
    assert held, 'no /diagnostics report from the plant while the controller was dead'
    assert all(r.recv > held[-1].recv for r in taken_over), 'the held command came back'
    for r in held:
        age = float(r.values['age of held command (s)'])
        since_last = (r.stamp - last.stamp) / NS
        assert abs(age - since_last) < 0.05, f'age of held command {age:.3f} s, last command {since_last:.3f} s before'
        if crash is not None and r.recv > crash.recv + 0.01:
            assert r.level == DiagnosticStatus.ERROR and r.message.startswith('crashed'), (r.level, r.message)
        elif crash is None or r.recv < crash.recv - 0.01:
            assert r.level == DiagnosticStatus.WARN and r.message == 'holding a stale servo command', (r.level, r.message)

    if crash is not None:
        # Said once, then silence on true_state; the restarted controller holds the failsafe.
        assert sum(s.status == AttitudeState.STATUS_CRASHED for s in probe.true_states) == 1
        assert probe.true_states[-1].status == AttitudeState.STATUS_CRASHED, 'true states after the crash'
        assert resumed is None
        back = probe.commands[n_commands:]
        assert back and all(c.mode == ServoCommand.MODE_NEUTRAL and list(c.delta) == trim for c in back)
        assert probe.spin_until(lambda: any(r.level == DiagnosticStatus.ERROR for r in
                                            probe.diagnostics('rise_controller', since=t_back)), 2.0)
        report = next(r for r in probe.diagnostics('rise_controller', since=t_back) if r.level == DiagnosticStatus.ERROR)
        assert 'failsafe' in report.message and report.values['lifecycle'] == 'active'
        finish_and_check_bag(stack, segments=1)
    else:
        assert resumed is not None and resumed.tick == 0 and abs(resumed.t0 - resumed.stamp) <= 1000
        after = max_abs_eta_deg(probe.true_states, resumed.recv + RECOVERY_WITHIN_S, resumed.recv + RECOVERY_WITHIN_S + 1.0)
        assert np.all(after <= RECOVERY_BOUND_DEG), f'tracking not back after the controller restart: {_fmt(after)} deg'
        finish_and_check_bag(stack, segments=2)


# ----- message loss -----

LOSS_FRACTION = 0.3
LOSS_WARM_UP_S = 5.0
LOSS_WINDOW_S = 4.0
LOSS_MAX_FACTOR = 3.0


def _loss_run(make_stack, drop_fraction, label):
    scenario = load_scenario('paper', {'noise.drop_fraction': drop_fraction, 'noise.drop_seed': 3})
    stack = make_stack(realtime_parameters(scenario), label)
    probe = stack.probe
    stack.wait_running()
    t_first = probe.rise_states[0].recv
    probe.spin_until(lambda: False, t_first + LOSS_WARM_UP_S + LOSS_WINDOW_S - time.monotonic())
    start, end = t_first + LOSS_WARM_UP_S, t_first + LOSS_WARM_UP_S + LOSS_WINDOW_S
    e1 = np.array([s.e1 for s in probe.rise_states if start <= s.recv < end])
    rms = np.degrees(np.sqrt(np.mean(e1 ** 2, axis=0)))
    n_true = sum(1 for s in probe.true_states if start <= s.recv < end)
    n_meas = sum(1 for s in probe.measured if start <= s.recv < end)
    noise = probe.diagnostics('sensor_noise')[-1].values
    rise_rate = len(e1) / LOSS_WINDOW_S
    crashed = probe.crashed()
    finish_and_check_bag(stack, segments=1)
    return {'rms': rms, 'forwarded': n_meas / max(n_true, 1), 'rise_rate': rise_rate, 'crashed': crashed,
            'dropped': int(noise['dropped on purpose (drop_fraction)']), 'total': int(noise['forwarded (total)'])}


def test_measurement_loss_degrades_tracking_boundedly(make_stack):
    base = _loss_run(make_stack, 0.0, 'no_loss')
    lossy = _loss_run(make_stack, LOSS_FRACTION, 'loss')
    factor = lossy['rms'] / base['rms']
    print(f'message loss {LOSS_FRACTION:g}: RMS |e1| deg {_fmt(base["rms"])} -> {_fmt(lossy["rms"])} '
          f'(factor {_fmt(factor)}); measured_state forwarded {base["forwarded"]:.3f} -> {lossy["forwarded"]:.3f}; '
          f'rise_state {base["rise_rate"]:.0f} / {lossy["rise_rate"]:.0f} Hz; noise node dropped '
          f'{lossy["dropped"]} of {lossy["dropped"] + lossy["total"]}')
    assert not base['crashed'] and not lossy['crashed']
    assert abs(lossy['forwarded'] - (1 - LOSS_FRACTION)) < 0.05
    frac = lossy['dropped'] / (lossy['dropped'] + lossy['total'])
    assert abs(frac - LOSS_FRACTION) < 0.03, f'the noise node dropped {frac:.3f}'
    assert np.all(factor <= LOSS_MAX_FACTOR), f'tracking degraded by {_fmt(factor)} > {LOSS_MAX_FACTOR}'


# ----- flood of bad messages -----

FLOOD_RATE = 1000.0
FLOOD_S = 5.0
FLOOD_RATE_TOLERANCE = 0.05
FLOOD_BOUND_DEG = (1.0, 1.0, 2.0)


class Flooder:
    """A foreign publisher in the probe's context: every 1/FLOOD_RATE s one measured_state with a NaN and
    one reference stamped 10 s in the past."""

    def __init__(self, probe):
        self.node = Node('foreign_flooder', context=probe.context)
        self.meas_pub = self.node.create_publisher(AttitudeState, MEASURED_STATE, STREAM_QOS)
        self.ref_pub = self.node.create_publisher(AttitudeReference, REFERENCE, STREAM_QOS)
        self.sent_nan = self.sent_old = 0
        self.timer = None
        probe.executor.add_node(self.node)

    def start(self):
        self.timer = self.node.create_timer(1.0 / FLOOD_RATE, self._publish)

    def stop(self):
        self.node.destroy_timer(self.timer)

    def _publish(self):
        now = time.time_ns()
        m = AttitudeState()
        m.header.stamp = timeutil.to_msg(now)
        m.eta = [0.0, math.nan, 0.0]
        m.tick = 10 ** 9 + self.sent_nan
        self.meas_pub.publish(m)
        self.sent_nan += 1
        r = AttitudeReference()
        r.header.stamp = timeutil.to_msg(now - 10 * NS)
        r.eta_r = [0.5, 0.5, 0.5]
        self.ref_pub.publish(r)
        self.sent_old += 1


def test_flood_of_bad_messages_is_refused_and_the_loop_holds(make_stack):
    stack = make_stack(realtime_parameters(load_scenario('paper')))
    probe = stack.probe
    flooder = Flooder(probe)
    stack.wait_running()
    assert probe.spin_until(lambda: flooder.meas_pub.get_subscription_count() >= 1
                            and flooder.ref_pub.get_subscription_count() >= 1, 10.0)
    probe.spin_for(WARM_UP_S)
    # Counters before: the controller's newest report, then the flood starts right after it.
    n = len(probe.diagnostics('rise_controller'))
    assert probe.spin_until(lambda: len(probe.diagnostics('rise_controller')) > n, 2.0)
    before = probe.diagnostics('rise_controller')[-1].values
    i_rise, i_cmd = len(probe.rise_states), len(probe.commands)
    t_start = time.monotonic()
    flooder.start()
    probe.spin_for(FLOOD_S)
    flooder.stop()
    t_end = time.monotonic()
    n = len(probe.diagnostics('rise_controller'))
    assert probe.spin_until(lambda: len(probe.diagnostics('rise_controller')) > n + 1, 3.0)
    after = probe.diagnostics('rise_controller')[-1].values

    refused_nan = int(after['refused inputs: non_finite']) - int(before['refused inputs: non_finite'])
    refused_old = int(after['refused inputs: out_of_order']) - int(before['refused inputs: out_of_order'])
    flood_rise = [s for s in probe.rise_states[i_rise:] if t_start + 0.2 <= s.recv < t_end]
    stamps = np.array([s.stamp for s in flood_rise])
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / NS)
    commands = probe.commands[i_cmd:]
    e1 = np.degrees(np.max(np.abs(np.array([s.e1 for s in flood_rise])), axis=0))
    sent_rate = flooder.sent_nan / (t_end - t_start)
    print(f'flood: sent {flooder.sent_nan} NaN measurements and {flooder.sent_old} old references in '
          f'{t_end - t_start:.2f} s ({sent_rate:.0f} Hz each); refused {refused_nan} non-finite, {refused_old} '
          f'out-of-order; rise_state {rate:.1f} Hz during the flood; max |e1| {_fmt(e1)} deg')
    assert sent_rate >= 0.9 * FLOOD_RATE, f'the flood reached only {sent_rate:.0f} Hz'
    assert refused_nan == flooder.sent_nan, f'{refused_nan} of {flooder.sent_nan} NaN measurements refused'
    assert refused_old == flooder.sent_old, f'{refused_old} of {flooder.sent_old} old references refused'
    assert all(all(math.isfinite(v) for v in c.delta) for c in commands)
    assert all(c.mode == ServoCommand.MODE_ACTIVE for c in commands), 'failsafe during the flood'
    assert all(c.measurement_tick < 10 ** 9 for c in commands), 'a command computed from a flood message'
    assert abs(rate - CONTROL_RATE) <= FLOOD_RATE_TOLERANCE * CONTROL_RATE, f'rise_state at {rate:.1f} Hz'
    assert np.all(e1 <= FLOOD_BOUND_DEG), f'max |e1| {_fmt(e1)} deg during the flood'
    assert not probe.crashed()
    probe.executor.remove_node(flooder.node)
    flooder.node.destroy_node()
    finish_and_check_bag(stack, segments=1)
