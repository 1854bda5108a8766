"""The controller's failsafe on a stale reference alone (README: "with no accepted measurement or
reference for input_timeout the controller enters the failsafe"): the measurements go on at their rate,
the reference stops. A realtime RiseControllerNode and a test node feeding it, on one executor in a
context and DDS domain of their own.

Expected: the first MODE_NEUTRAL command (neutral_command) comes after input_timeout and within one
tick more (FAILSAFE_JITTER_S allowed for the shared machine, as in test_failsafes.py, plus the time this
process's main thread waited for a CPU meanwhile, from /proc/self/task/<pid>/schedstat); the log names the
reference; /diagnostics says ERROR, failsafe, with the reference's age past the timeout and the
measurement's fresh; every command from then on is neutral while the reference is stale, however many
measurements arrive; the reference back, the loop recovers through a reset (tick 0 at a new t0,
integrators zero).
"""

import math
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from heli_control.rise_controller_node import RiseControllerNode
from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_runtime import timeutil
from heli_runtime.topics import CONTROLLER_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, STREAM_QOS

# Judged against the wall clock: ./heli test runs this file alone, after the rest.
pytestmark = pytest.mark.wallclock

TICK_S = 0.002                  # the controller's default 500 Hz
TIMEOUT_S = 0.2
FAILSAFE_JITTER_S = 0.015       # as test_failsafes.py: measured 0.1-2 ms past timeout + tick on an idle machine
NEUTRAL = [0.05, -0.1, 0.2]


def run_queue_wait_s():
    """Seconds this process's main thread, which spins the controller, has waited for a CPU
    (/proc/self/task/<pid>/schedstat, field 2): ready to run while the machine ran something else."""
    import os
    with open(f'/proc/self/task/{os.getpid()}/schedstat') as fh:
        return int(fh.read().split()[1]) * 1e-9


class Feed:
    """Measurements and references every 5 ms from a timer (system-time stamps, a slow sine reference)."""

    def __init__(self, node, period=0.005):
        self.meas_pub = node.create_publisher(AttitudeState, MEASURED_STATE, STREAM_QOS)
        self.ref_pub = node.create_publisher(AttitudeReference, REFERENCE, STREAM_QOS)
        self.reference = True
        self.tick = 0
        self.last_reference_ns = None
        self.measurements_while_stale = 0
        self.timer = node.create_timer(period, self._publish)

    def _publish(self):
        now = time.time_ns()
        self.tick += 1
        meas = AttitudeState(eta=[0.001, -0.002, 0.003], eta_dot=[0.0, 0.0, 0.0], tick=self.tick)
        meas.header.stamp = timeutil.to_msg(now)
        self.meas_pub.publish(meas)
        if self.reference:
            t = now * 1e-9
            ref = AttitudeReference(eta_r=[0.1 * math.sin(0.5 * t), 0.0, 0.0],
                                    eta_r_dot=[0.05 * math.cos(0.5 * t), 0.0, 0.0],
                                    eta_r_ddot=[-0.025 * math.sin(0.5 * t), 0.0, 0.0])
            ref.header.stamp = timeutil.to_msg(now)
            self.ref_pub.publish(ref)
            self.last_reference_ns = now
        else:
            self.measurements_while_stale += 1


@pytest.fixture
def rig(ros_domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    ctl = RiseControllerNode(context=ctx, parameter_overrides=[
        Parameter('timing_mode', value='realtime'), Parameter('input_timeout', value=TIMEOUT_S),
        Parameter('neutral_mode', value='trim'), Parameter('neutral_command', value=NEUTRAL),
        Parameter('command_auth', value='off')])   # the bench's samples are unsigned
    node = Node('reference_failsafe_bench', context=ctx)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    out = {'commands': [], 'states': [], 'diagnostics': []}
    node.create_subscription(ServoCommand, SERVO_COMMAND, out['commands'].append, qos)
    node.create_subscription(RiseControllerState, CONTROLLER_STATE, out['states'].append, qos)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: out['diagnostics'].extend(
        s for s in m.status if s.name == 'rise_controller'), qos)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(ctl)
    executor.add_node(node)

    def spin_until(predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.005)
        return predicate()
    try:
        yield ctl, node, out, spin_until
    finally:
        executor.shutdown()
        ctl.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_failsafe_on_a_stale_reference_alone_and_recovery(rig, capfd):
    ctl, node, out, spin_until = rig
    feed = Feed(node)
    assert spin_until(lambda: feed.meas_pub.get_subscription_count() and feed.ref_pub.get_subscription_count(),
                      10.0), 'no discovery'
    assert spin_until(lambda: len(out['states']) > 50, 10.0), 'the realtime controller does not command'
    commands = out['commands']
    assert all(c.mode == ServoCommand.MODE_ACTIVE for c in commands[-40:])

    # The reference stops; the measurements go on.
    feed.reference = False
    last_reference_ns = feed.last_reference_ns
    waited_before = run_queue_wait_s()
    n = len(commands)
    assert spin_until(lambda: any(c.mode == ServoCommand.MODE_NEUTRAL for c in commands[n:]), TIMEOUT_S + 2.0), \
        'no failsafe with the reference stale'
    waited = run_queue_wait_s() - waited_before
    i_first = next(i for i in range(n, len(commands)) if commands[i].mode == ServoCommand.MODE_NEUTRAL)
    latency = (timeutil.from_msg(commands[i_first].header.stamp) - last_reference_ns) * 1e-9
    print(f'stale reference: first neutral command {latency * 1e3:.1f} ms after the last reference; the '
          f'process waited {waited * 1e3:.1f} ms for a CPU meanwhile')
    # The time the host kept this process from running (run-queue wait, measured) is added to the bound:
    # a starved watchdog is late by that much, a defect by more.
    bound = TIMEOUT_S + TICK_S + FAILSAFE_JITTER_S + waited
    assert TIMEOUT_S < latency <= bound, f'failsafe {latency:.4f} s after the last reference; bound {bound:.4f} s'
    assert all(c.mode == ServoCommand.MODE_ACTIVE for c in commands[n:i_first])

    # In the failsafe for a second of fresh measurements: neutral commands only, ERROR on /diagnostics.
    n_diag = len(out['diagnostics'])
    stale_from = feed.measurements_while_stale
    assert spin_until(lambda: len(out['diagnostics']) > n_diag and feed.measurements_while_stale > stale_from + 100,
                      3.0)
    in_failsafe = commands[i_first:]
    assert all(c.mode == ServoCommand.MODE_NEUTRAL and [c.delta_lon, c.delta_lat, c.delta_ped] == NEUTRAL
               for c in in_failsafe), 'an active command while the reference was stale'
    report = out['diagnostics'][-1]
    values = {kv.key: kv.value for kv in report.values}
    assert report.level == DiagnosticStatus.ERROR and 'failsafe' in report.message, (report.level, report.message)
    assert float(values['age of newest reference (s)']) > TIMEOUT_S, values
    assert float(values['age of newest measurement (s)']) < TIMEOUT_S, values
    n_states = len(out['states'])

    # The reference back: recovery through a reset.
    feed.reference = True
    n = len(commands)
    assert spin_until(lambda: any(c.mode == ServoCommand.MODE_ACTIVE for c in commands[n:])
                      and len(out['states']) > n_states + 10, 2.0), 'no recovery'
    first = out['states'][n_states]
    assert first.tick == 0 and abs(timeutil.from_msg(first.t0) - timeutil.from_msg(first.header.stamp)) <= 1000
    # Bumpless: the integrators restart so that the first command equals the neutral one in force.
    assert list(first.integral_e2) == [0.0, 0.0, 0.0]
    assert list(first.pi) == [d * v for d, v in zip(first.d, NEUTRAL)]
    err = capfd.readouterr().err
    assert 'failsafe: no accepted reference for' in err and 'no accepted measurement' not in err, err
