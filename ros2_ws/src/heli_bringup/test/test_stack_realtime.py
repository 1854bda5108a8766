"""The stack in real time, as four separate processes (heli_bringup.launcher, as `./heli launch` starts it).

The paper's scenario in realtime mode, observed for 10 s after a 2 s warm-up by a monitor node in a
context of its own on the test's DDS domain:
- every stream is published at its declared rate within 5 % (true and measured state, reference, servo
  command and controller state: 500 Hz each), counted from the publishers' own stamps;
- tracking: max |e1| (rise_state.e1, from the measured state) after the first 3 s stays within
  RT_E1_BOUND_DEG per axis;
- SIGINT stops every process with status 0 within a few seconds.

RT_E1_BOUND_DEG, measured (not derived): max |e1| after 3 s from the measured state (what rise_state.e1
holds) in real time at the nominal rates (one process, events executor, 10 s, 500 Hz reached) was
0.088 / 0.128 / 0.53 deg (roll / pitch / yaw; lockstep: 0.012 / 0.029 / 0.11 deg from the true state; yaw
loses most, plausibly to the asynchronous sampling: each tick uses a measurement up to a period old). The bound is
0.5 / 0.5 / 1.5 deg, 3-6x that. Starved runs fail it: with one of the 2 cores taken by another job, the
separate-process stack reached only 200-230 Hz on the plant and gave 1.0-1.3 / 1.7-2.1 / 2.4-4.9 deg;
a broken loop (D = I diverges within 0.1 s, a stalled stream) gives degrees to tens of degrees.
"""

import os
import struct
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from heli_common import timeutil
from heli_common.topics import CONTROLLER_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE
from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand

from heli_bringup.launcher import EXECUTABLES, launch, write_parameter_file
from heli_bringup.scenario import load_scenario
from heli_bringup.stack_parameters import stack_parameters

# Separate processes at 500 Hz on two cores: a run the machine starves (another job on the cores, or the
# VM host: it took 20-30 % of the CPU during some full test runs) is run up to twice more, 5 s apart,
# before it counts as a failure; a defect fails every run.
pytestmark = pytest.mark.flaky(reruns=2, reruns_delay=5)

WARM_UP_S = 2.0
WINDOW_S = 10.0
TRACKING_AFTER_S = 3.0
RATE_TOLERANCE = 0.05
RT_E1_BOUND_DEG = (0.5, 0.5, 1.5)
STOP_WITHIN_S = 5.0

STREAMS = {   # topic: (type, declared rate in Hz, from the parameter file)
    TRUE_STATE: (AttitudeState, lambda p: p['plant_simulator']['state_rate']),
    MEASURED_STATE: (AttitudeState, lambda p: p['plant_simulator']['state_rate']),
    REFERENCE: (AttitudeReference, lambda p: p['reference_generator']['rate']),
    SERVO_COMMAND: (ServoCommand, lambda p: p['rise_controller']['rate']),
    CONTROLLER_STATE: (RiseControllerState, lambda p: p['rise_controller']['rate']),
}


class Monitor:
    def __init__(self, domain_id):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('test_realtime_monitor', context=self.context)
        self.stamps = {topic: [] for topic in STREAMS}
        self.e1 = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, (msg_type, _) in STREAMS.items():
            # Only the stamp is needed, except for rise_state: the others are taken as CDR bytes (no
            # deserialisation), to keep the observer's CPU away from the stack it measures.
            raw = topic != CONTROLLER_STATE
            self.node.create_subscription(msg_type, topic, self._callback(topic, raw), qos, raw=raw)
        from rclpy.experimental import EventsExecutor   # keeps up with 2500 msg/s where the other one may not
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _callback(self, topic, raw):
        stamps = self.stamps[topic]

        def on_bytes(data):
            # CDR: 4-byte encapsulation header (byte 1: 1 little-endian, 0 big-endian), then the message;
            # each stream's first field is std_msgs/Header, whose first field is the stamp (int32 sec,
            # uint32 nanosec).
            sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
            stamps.append(sec * timeutil.NS_PER_S + nanosec)

        def on_message(msg):
            ns = timeutil.from_msg(msg.header.stamp)
            stamps.append(ns)
            self.e1.append((ns, tuple(msg.e1)))
        return on_bytes if raw else on_message

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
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


@pytest.fixture
def realtime_stack(ros_domain_id, tmp_path):
    params = stack_parameters(load_scenario('paper'), 'realtime', 0.0)
    parameter_file = write_parameter_file(params, tmp_path)
    env = dict(os.environ)
    assert env['ROS_DOMAIN_ID'] == str(ros_domain_id)
    monitor = Monitor(ros_domain_id)
    group = launch(parameter_file, env=env, log_dir=tmp_path)
    try:
        yield params, monitor, group, tmp_path
    finally:
        group.stop(grace=2.0)     # no-op when the test stopped it already
        monitor.close()


def test_realtime_stack_rates_tracking_and_clean_stop(realtime_stack):
    params, monitor, group, log_dir = realtime_stack
    started = monitor.spin_until(lambda: all(monitor.stamps.values()) or group.poll_failed(), timeout=30.0)
    assert not group.poll_failed(), f'a node exited: {group.poll_failed()}\n{_log_tails(log_dir)}'
    assert started, 'not every stream appeared within 30 s: ' + \
        ', '.join(f'{t} {len(s)}' for t, s in monitor.stamps.items()) + '\n' + _log_tails(log_dir)
    monitor.spin_for(WARM_UP_S)
    window_start = time.time_ns()
    monitor.spin_for(WINDOW_S)
    window_end = time.time_ns()
    monitor.spin_for(0.3)     # messages stamped inside the window still in flight
    assert not group.poll_failed(), f'a node exited: {group.poll_failed()}\n{_log_tails(log_dir)}'

    # ----- rates, from the publishers' stamps (system time: use_sim_time is off in realtime) -----
    duration_s = (window_end - window_start) / 1e9
    report, problems = [], []
    for topic, (_, declared) in STREAMS.items():
        rate = declared(params)
        stamps = np.array(monitor.stamps[topic])
        n = int(np.count_nonzero((stamps >= window_start) & (stamps < window_end)))
        measured = n / duration_s
        report.append(f'{topic} {measured:.1f} Hz (declared {rate:g})')
        if abs(measured - rate) > RATE_TOLERANCE * rate:
            problems.append(f'{topic}: {measured:.1f} Hz, declared {rate:g} Hz')
    print('realtime rates over %.1f s: %s' % (duration_s, '; '.join(report)))

    # ----- tracking, from the controller's own e1 -----
    e1 = monitor.e1
    t_first = e1[0][0]
    late = np.array([v for ns, v in e1 if ns - t_first >= TRACKING_AFTER_S * 1e9])
    assert len(late) > 1000, f'{len(late)} controller states after {TRACKING_AFTER_S:g} s'
    max_e1_deg = np.degrees(np.max(np.abs(late), axis=0))
    assert np.all(np.isfinite(max_e1_deg))
    print(f'realtime max |e1| after {TRACKING_AFTER_S:g} s, deg: roll {max_e1_deg[0]:.4f}, pitch '
          f'{max_e1_deg[1]:.4f}, yaw {max_e1_deg[2]:.4f} (bound {RT_E1_BOUND_DEG})')

    # ----- clean stop -----
    t0 = time.monotonic()
    codes = group.stop(grace=STOP_WITHIN_S)
    stop_s = time.monotonic() - t0
    print(f'stopped in {stop_s:.2f} s: {codes}')

    for axis, value, bound in zip(('roll', 'pitch', 'yaw'), max_e1_deg, RT_E1_BOUND_DEG):
        if not value <= bound:
            problems.append(f'{axis}: max |e1| = {value:.4f} deg > {bound} deg')
    if codes != {name: 0 for _, _, name in EXECUTABLES}:
        problems.append(f'exit codes {codes}')
    if stop_s >= STOP_WITHIN_S:
        problems.append(f'the stack took {stop_s:.1f} s to stop after SIGINT')
    for _, _, name in EXECUTABLES:
        if 'Traceback' in (log_dir / f'{name}.log').read_text():
            problems.append(f'{name}: a traceback in its output')
    assert not problems, '; '.join(problems) + f' (load average {os.getloadavg()[0]:.2f})\n' + _log_tails(log_dir)
