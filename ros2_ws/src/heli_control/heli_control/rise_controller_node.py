"""rise_controller: the RISE/SDU attitude law as a managed (lifecycle) ROS 2 node.

A thin shell around heli_control.controller_loop.ControllerLoop, which holds every decision (input
checks, the lockstep pairing or the realtime schedule, the failsafe, the neutral command, pending gain
changes and resets). The node declares the parameters (config/parameters/rise_controller.yaml), takes the
measured state and the reference serialized (heli_runtime.wire), hands each sample to the loop with its
arrival time, and publishes what the loop returns: the servo command (signed when `command_key_file`
names a key, heli_runtime.signing) and, after each step, the controller's internal state (rise_state,
while it has a subscriber); /diagnostics once a second.

Lifecycle: configure reads and validates the gains; activate starts commanding (t0 is the first step
after it); deactivate sends the neutral command once and stops. With `autostart` (default) the node
configures and activates itself at start-up, as a plain node would. In realtime a wall-clock timer at
`rate` runs the loop's watchdog (a backlog's step, the failsafe). `~/reset` (std_srvs/Trigger) restarts
t0 at the next step; gains change at run time as a whole, bumpless.
"""

import sys
import time

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from std_srvs.srv import Trigger

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_runtime import timeutil
from heli_runtime.diagnostics import ERROR, OK, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.params import NodeParameters, declared
from heli_runtime.signing import CommandSigner, load_key_parameter
from heli_runtime.timeutil import NodeClock
from heli_runtime.topics import CONTROLLER_STATE, MEASURED_STATE, REFERENCE, RESET_SERVICE, SERVO_COMMAND, stream_qos
from heli_runtime.wire import (
    CommandSample,
    decode_reference,
    decode_state,
    encode_command,
    reader,
)

from heli_control.controller_loop import ControllerLoop
from heli_control.controller_state import ControllerStatePublisher
from heli_control.rise import GainError, RiseGains

GAIN_PARAMETERS = ('k', 'beta', 'alpha', 'd')
NS_PER_S = timeutil.NS_PER_S
PARAMETERS = declared('heli_control', 'rise_controller')   # config/parameters/rise_controller.yaml


class RiseControllerNode(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__('rise_controller', **kwargs)
        self.params = NodeParameters(self, PARAMETERS, on_change=self._on_parameter_change,
                                     on_applied=lambda values: self.loop.apply(values))
        p = self.params.values()
        self.lockstep = p['timing_mode'] == 'lockstep'
        self.frame_id = p['frame_id']
        self._configure_error = None        # why the last configure failed (a parameter)
        warnings = ThrottledWarnings(self.get_logger())
        self.loop = ControllerLoop(self.lockstep, p, CommandSample.blank(self.frame_id, ServoCommand.MODE_ACTIVE),
                                   CommandSample.blank(self.frame_id, ServoCommand.MODE_NEUTRAL),
                                   warn=warnings.warn, log=self._log)
        key_file = p['command_key_file']
        self.signer = CommandSigner(load_key_parameter(key_file), p['link_id']) if key_file else None
        self.signing_ns = 0                 # time inside the signer (its cost, on /diagnostics)
        self.monitor = CycleMonitor(p['rate'])
        self._node_clock = NodeClock(self)  # the node's clock as integer ns, use_sim_time honoured
        publish_qos, subscribe_qos = stream_qos(p['stream_reliability'])
        self.command_pub = self.create_publisher(ServoCommand, SERVO_COMMAND, publish_qos)
        self.state_pub = self.create_publisher(RiseControllerState, CONTROLLER_STATE, publish_qos)
        self.internals = ControllerStatePublisher(self.state_pub, self.frame_id)
        # In-process observers of every step with the controller state message (command, state,
        # measurement, reference); observers of the commands alone subscribe to the loop.
        self.step_listeners = self.internals.listeners
        loop = self.loop
        self.on_measurement_data = reader(decode_state, lambda sample: self._answer(loop.on_measurement, sample),
                                          lambda reason: loop.malformed('measurement', reason))
        self.on_reference_data = reader(decode_reference, lambda sample: self._answer(loop.on_reference, sample),
                                        lambda reason: loop.malformed('reference', reason))
        self.create_subscription(AttitudeState, MEASURED_STATE, self.on_measurement_data, subscribe_qos, raw=True)
        self.create_subscription(AttitudeReference, REFERENCE, self.on_reference_data, subscribe_qos, raw=True)
        if not self.lockstep:
            self.create_timer(1.0 / p['rate'], self._on_watchdog)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        # lockstep: stamped with the newest accepted measurement's time (its own clock may stay on system
        # time); before the first one, and in realtime, with the node's clock.
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics, stamp_ns=self._lockstep_stamp_ns)
        if p['autostart']:
            self.trigger_configure()
            if self.loop.law is None:
                raise ValueError(self._configure_error or 'configuration failed: see the log above')
            self.trigger_activate()

    def _log(self, level, text):
        # One call site per severity: rclpy's logger refuses a second severity from the same line.
        if level == 'error':
            self.get_logger().error(text)
        else:
            self.get_logger().warn(text)

    # ----- lifecycle -----

    def on_configure(self, state):
        try:
            gains = RiseGains.create(*(self.params[name] for name in GAIN_PARAMETERS))
        except GainError as exc:
            # Kept for autostart: construction then fails with this one line, naming the parameter.
            self._configure_error = f'parameter {exc}'
            self.get_logger().error(f'configure refused: {self._configure_error}')
            return TransitionCallbackReturn.FAILURE
        self._configure_error = None
        self.loop.configure(gains)
        self.get_logger().info(f"configured: {'lockstep' if self.lockstep else 'realtime'} at "
                               f'{self.loop.rate:g} Hz, gains {gains.describe()}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self.get_logger().info('active: commanding the servos; t0 is the next step')
        self._answer(lambda now: self.loop.activate(now))
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        self._publish(self.loop.deactivate(self._node_clock.now_ns()))
        self.get_logger().info('inactive: neutral servo command sent once; no further commands')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        self.loop.cleanup()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        if self.loop.active:
            self._publish(self.loop.deactivate(self._node_clock.now_ns()))
        return TransitionCallbackReturn.SUCCESS

    # ----- parameters and reset -----

    def _on_parameter_change(self, changes):
        """Validates a run-time set across parameters: the gains as a whole, once configured."""
        gains = {name: list(changes[name]) for name in GAIN_PARAMETERS if name in changes}
        if not gains or self.loop.law is None:
            return None   # unconfigured: configure will read (and check) them
        try:
            pending = self.loop.propose_gains(**gains)
        except GainError as exc:
            return str(exc)
        self.get_logger().info(f'gains accepted, in effect (bumpless) from the next step: {pending.describe()}')
        return None

    def _on_reset(self, request, response):
        self.loop.request_reset()
        response.success = True
        response.message = 'reset: t0, e2(t0), the integral of e2 and Pi restart at the next step'
        return response

    # ----- inputs and commands -----

    def _answer(self, handler, *sample):
        """Hand an input to the loop; publish the command it returns, and rise_state after a step."""
        started = self.monitor.begin()
        ticks = self.loop.ticks
        command = handler(*sample, self._node_clock.now_ns())
        if command is not None:
            self._publish(command)
            if self.loop.ticks != ticks:
                self.internals.publish(command, self.loop.law, self.loop.stepped_on)
            self.monitor.end(started)

    def _on_watchdog(self):
        started = self.monitor.begin()
        ticks = self.loop.ticks
        commands = self.loop.on_watchdog(self._node_clock.now_ns())
        for command in commands:
            self._publish(command)
            if command.mode == ServoCommand.MODE_ACTIVE and self.loop.ticks != ticks:
                self.internals.publish(command, self.loop.law, self.loop.stepped_on)
        if commands:
            self.monitor.end(started)

    def _publish(self, command):
        if command is None:
            return
        if self.signer is not None:
            started = time.perf_counter_ns()
            self.signer.sign(command)
            self.signing_ns += time.perf_counter_ns() - started
        self.command_pub.publish(encode_command(command))

    # ----- diagnostics -----

    def _lockstep_stamp_ns(self):
        if not self.lockstep or self.loop.measurement is None:
            return None
        return timeutil.from_msg(self.loop.measurement.header.stamp)

    def _diagnostics(self, elapsed):
        loop = self.loop
        values = self.monitor.report(elapsed)
        values.update(loop.diagnostic_values(self.get_clock().now().nanoseconds))
        values['command signing'] = f'on, link {self.signer.link_id}' if self.signer else 'off (no command_key_file)'
        if self.signer is not None:
            values['command signing time (s, total)'] = f'{self.signing_ns * 1e-9:.6f}'
        values['neutral mode'] = loop.neutral.mode
        values['lifecycle'] = loop.lifecycle
        if loop.failsafe:
            return ERROR, 'failsafe: inputs stale, neutral servos', values
        if not loop.active:
            return OK, values['lifecycle'], values
        return OK, 'tracking', values


def main(args=None):
    return run_node(RiseControllerNode, 'rise_controller', args)


if __name__ == '__main__':
    sys.exit(main())
