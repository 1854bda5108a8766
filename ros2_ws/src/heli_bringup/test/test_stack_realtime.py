"""The stack in real time, as four separate processes (heli_bringup.launcher, as `./heli launch` starts it).

The paper's scenario in realtime mode, observed for 10 s after a 2 s warm-up by a monitor node in a
context of its own on the test's DDS domain:
- every stream is published at its declared rate within 5 % (true and measured state, reference, servo
  command and controller state: 500 Hz each), counted from the publishers' own stamps;
- tracking: max |e1| (rise_state.e1, from the measured state) after the first 3 s stays within
  RT_E1_BOUND_DEG per axis;
- SIGINT stops every process with status 0 within a few seconds.

RT_E1_BOUND_DEG: the lockstep run of the same scenario has max |e1| after 3 s of about 0.012 / 0.029 /
0.11 deg (roll / pitch / yaw, true state) and the measured e1 adds the sensor noise (sigma 0.02-0.04 deg).
Real-time runs on 2 busy cores measured about 0.03 / 0.07 / 0.22 deg (scheduling jitter of the 500 Hz loops
and the plant's 1 kHz timer, and stale measurements between ticks). The bound is 1 / 1 / 2 deg: about
10x margin over what was measured, and still one to two orders of magnitude below the 10-20 deg swing of
the reference, so a broken loop (D = I diverges within 0.1 s, a stalled stream leaves degrees of error)
fails it.
"""

import math
import signal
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

WARM_UP_S = 2.0
WINDOW_S = 10.0
TRACKING_AFTER_S = 3.0
RATE_TOLERANCE = 0.05
RT_E1_BOUND_DEG = (1.0, 1.0, 2.0)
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
            self.node.create_subscription(msg_type, topic, self._callback(topic), qos)
        from rclpy.experimental import EventsExecutor   # keeps up with 2500 msg/s where the other one may not
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _callback(self, topic):
        stamps = self.stamps[topic]

        def on_message(msg):
            ns = timeutil.from_msg(msg.header.stamp)
            stamps.append(ns)
            if topic == CONTROLLER_STATE:
                self.e1.append((ns, tuple(msg.e1)))
        return on_message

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
    import os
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
    assert len(late) > 1000
    max_e1_deg = np.degrees(np.max(np.abs(late), axis=0))
    print(f'realtime max |e1| after {TRACKING_AFTER_S:g} s, deg: roll {max_e1_deg[0]:.4f}, pitch '
          f'{max_e1_deg[1]:.4f}, yaw {max_e1_deg[2]:.4f} (bound {RT_E1_BOUND_DEG})')

    # ----- clean stop -----
    t0 = time.monotonic()
    codes = group.stop(grace=STOP_WITHIN_S)
    stop_s = time.monotonic() - t0
    print(f'stopped in {stop_s:.2f} s: {codes}')

    assert not problems, '; '.join(problems) + '\n' + _log_tails(log_dir)
    for axis, value, bound in zip(('roll', 'pitch', 'yaw'), max_e1_deg, RT_E1_BOUND_DEG):
        assert value <= bound, f'{axis}: max |e1| = {value:.4f} deg > {bound} deg'
    assert all(math.isfinite(v) for v in max_e1_deg)
    assert codes == {name: 0 for _, _, name in EXECUTABLES}, f'exit codes {codes}\n{_log_tails(log_dir)}'
    assert stop_s < STOP_WITHIN_S, f'the stack took {stop_s:.1f} s to stop after SIGINT'
    for _, _, name in EXECUTABLES:
        assert 'Traceback' not in (log_dir / f'{name}.log').read_text(), _log_tails(log_dir)
