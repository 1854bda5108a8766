"""rise_controller: the RISE/SDU attitude law as a ROS 2 node (thin shell over heli_control.rise).

Subscribes the measured state and the reference, publishes the servo command and the controller's
internal state once per control tick.

realtime: a timer at `rate` computes from the newest measurement and reference (both held between
their arrivals). lockstep: the tick is the measurement's: the command for plant tick k is computed as
soon as the measurement of tick k and the reference stamped with the same time are both in.

Gains K, beta, alpha and the sign matrix D are parameters; a change is validated as a whole (refused
with the reason otherwise) and takes effect at the next tick. `~/reset` (std_srvs/Trigger) restarts t0.
Inputs with a non-finite field or a stamp older than the newest accepted one are dropped and counted,
never turned into a command.
"""

import math
import sys
from collections import OrderedDict

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_srvs.srv import Trigger

from heli_common import timeutil
from heli_common.node_main import run_node
from heli_common.params import ParameterSpec, declare_all, values
from heli_common.topics import (CONTROLLER_STATE, MEASURED_STATE, REFERENCE, RESET_SERVICE, SERVO_COMMAND,
                                STREAM_QOS, TIMING_MODES)
from heli_control.rise import GainError, RiseController, RiseGains
from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand

GAIN_PARAMETERS = ('k', 'beta', 'alpha', 'd')

PARAMETERS = [
    ParameterSpec('timing_mode', 'lockstep', 'lockstep: compute when the measurement of a plant tick and '
                  'its reference are in; realtime: a timer at rate', choices=TIMING_MODES, read_only=True),
    ParameterSpec('rate', 500.0, 'control rate, Hz (the integrators use the period 1/rate)', 1.0, 100000.0,
                  read_only=True),
    ParameterSpec('k', [2.8, 1.3, 4.75], 'K: diagonal of the linear gain, per axis (roll, pitch, yaw); > 0',
                  1.0e-9, 1.0e6, length=3),
    ParameterSpec('beta', [3.6, 1.5, 4.2], 'beta: diagonal of the signum gain, servo units/s; 0 turns the '
                  'RISE term off (PID of the same linear gains)', 0.0, 1.0e6, length=3),
    ParameterSpec('alpha', [1.0, 1.0, 1.0], 'alpha: diagonal of the integral gain, 1/s; >= 0.5 '
                  '(condition (44) of the paper)', 0.5, 1.0e6, length=3),
    ParameterSpec('d', [1.0, -1.0, -1.0], 'D: diagonal of the SDU sign matrix of the input gain g, '
                  'each +1 or -1 (default: diag(1, -1, -1), MODEL.md)', -1.0, 1.0, length=3),
    ParameterSpec('frame_id', 'world', 'frame_id of the published messages', read_only=True),
]


class RiseControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__('rise_controller', **kwargs)
        self._specs = declare_all(self, PARAMETERS)
        p = values(self, self._specs)
        try:
            gains = RiseGains.create(p['k'], p['beta'], p['alpha'], p['d'])
        except GainError as exc:
            raise ValueError(f'parameter {exc}') from None
        self.lockstep = p['timing_mode'] == 'lockstep'
        self.frame_id = p['frame_id']
        self.controller = RiseController(gains, 1.0 / p['rate'])
        self._pending_gains = None
        self._pending_reset = False

        self.measurement = None
        self.measurement_ns = None
        self.reference = None
        self.reference_ns = None
        self._references = OrderedDict()    # lockstep: stamp -> reference, the few newest
        self._answered = None               # lockstep: (tick, command, state) of the newest tick
        self.refused_inputs = {'non_finite': 0, 'out_of_order': 0}
        self.ticks = 0
        self.step_listeners = []            # in-process observers (the one-process harness)

        self.command_pub = self.create_publisher(ServoCommand, SERVO_COMMAND, STREAM_QOS)
        self.state_pub = self.create_publisher(RiseControllerState, CONTROLLER_STATE, STREAM_QOS)
        self.create_subscription(AttitudeState, MEASURED_STATE, self._on_measurement, STREAM_QOS)
        self.create_subscription(AttitudeReference, REFERENCE, self._on_reference, STREAM_QOS)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if not self.lockstep:
            self.create_timer(1.0 / p['rate'], self._on_timer)
        self.get_logger().info(f"{p['timing_mode']} at {p['rate']:g} Hz, gains {gains.describe()}")

    # ----- parameters and reset -----

    def _on_set_parameters(self, params):
        changed = {}
        for param in params:
            spec = self._specs.get(param.name)
            if spec is None:
                continue
            reason = spec.check(param.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            if param.name in GAIN_PARAMETERS:
                changed[param.name] = list(param.value)
        if changed:
            base = self._pending_gains or self.controller.gains
            try:
                self._pending_gains = base.replace(**changed)
            except GainError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.get_logger().info(f'gains accepted, in effect from the next tick: {self._pending_gains.describe()}')
        return SetParametersResult(successful=True)

    def _on_reset(self, request, response):
        self._pending_reset = True
        response.success = True
        response.message = 'reset: t0, e2(t0), the integral of e2 and Pi restart at the next tick'
        return response

    # ----- inputs -----

    def _accept(self, stamp, arrays, last_ns, what):
        ns = timeutil.from_msg(stamp)
        if not all(math.isfinite(v) for arr in arrays for v in arr):
            self.refused_inputs['non_finite'] += 1
            self.get_logger().warn(f'dropped a {what} with a non-finite field', throttle_duration_sec=1.0)
            return None
        if last_ns is not None and ns < last_ns:
            self.refused_inputs['out_of_order'] += 1
            self.get_logger().warn(f'dropped a {what} stamped {ns} ns, older than the newest {last_ns} ns',
                                   throttle_duration_sec=1.0)
            return None
        return ns

    def _on_measurement(self, msg):
        ns = self._accept(msg.header.stamp, (msg.eta, msg.eta_dot), self.measurement_ns, 'measurement')
        if ns is None:
            return
        self.measurement, self.measurement_ns = msg, ns
        if self.lockstep:
            self._lockstep_try()

    def _on_reference(self, msg):
        ns = self._accept(msg.header.stamp, (msg.eta_r, msg.eta_r_dot, msg.eta_r_ddot), self.reference_ns,
                          'reference')
        if ns is None:
            return
        self.reference, self.reference_ns = msg, ns
        if self.lockstep:
            self._references[ns] = msg
            while len(self._references) > 16:
                self._references.popitem(last=False)
            self._lockstep_try()

    # ----- ticks -----

    def _lockstep_try(self):
        meas = self.measurement
        if meas is None:
            return
        if self._answered is not None and self._answered[0] == (meas.tick, self.measurement_ns):
            # The plant published this tick again (retransmit): answer again with the same command.
            self.command_pub.publish(self._answered[1])
            return
        ref = self._references.get(self.measurement_ns)
        if ref is None:
            return
        command, state = self._compute(self.measurement_ns, meas, ref)
        self._answered = ((meas.tick, self.measurement_ns), command, state)

    def _on_timer(self):
        if self.measurement is None or self.reference is None:
            return   # nothing to act on yet: no command rather than one from made-up data
        self._compute(self.get_clock().now().nanoseconds, self.measurement, self.reference)

    def _compute(self, stamp_ns, meas, ref):
        if self._pending_gains is not None:
            self.controller.set_gains(self._pending_gains)
            self._pending_gains = None
        if self._pending_reset:
            self.controller.reset()
            self._pending_reset = False
        t = timeutil.to_seconds(stamp_ns)
        step = self.controller.step(t, meas.eta, meas.eta_dot, ref.eta_r, ref.eta_r_dot)
        stamp = timeutil.to_msg(stamp_ns)
        command = ServoCommand()
        command.header.stamp = stamp
        command.header.frame_id = self.frame_id
        command.delta_lon, command.delta_lat, command.delta_ped = (float(v) for v in step.delta)
        command.measurement_stamp = meas.header.stamp
        command.measurement_tick = meas.tick
        command.mode = ServoCommand.MODE_ACTIVE
        self.command_pub.publish(command)
        state = RiseControllerState()
        state.header.stamp = stamp
        state.header.frame_id = self.frame_id
        state.tick = step.tick
        state.t0 = timeutil.to_msg(int(round(step.t0 * timeutil.NS_PER_S)))
        state.e1, state.e2, state.e2_initial = step.e1.tolist(), step.e2.tolist(), step.e2_initial.tolist()
        state.integral_e2, state.pi = step.integral_e2.tolist(), step.pi.tolist()
        g = step.gains
        state.d, state.k, state.beta, state.alpha = g.d.tolist(), g.k.tolist(), g.beta.tolist(), g.alpha.tolist()
        state.delta = step.delta.tolist()
        self.state_pub.publish(state)
        self.ticks += 1
        for listener in self.step_listeners:
            listener(command, state, meas, ref)
        return command, state


def main(args=None):
    return run_node(RiseControllerNode, 'rise_controller', args)


if __name__ == '__main__':
    sys.exit(main())
