"""rise_controller: the attitude controller as a managed (lifecycle) ROS 2 node, flying the registered law
its `law` parameter names (heli_control.laws.registry; `rise`, the paper's RISE/SDU law, by default).

A thin shell around heli_control.controller_loop.ControllerLoop (every decision),
heli_control.input_auth.InputAuth (only inputs signed with `command_key_file`'s key reach the loop) and
heli_control.controller_output.ControllerOutput (hands each sample to the loop with its arrival time; sends
the servo command, signed, and the law's internals). It declares its parameters, then its law's gains.

Lifecycle: configure validates the gains; activate starts commanding (t0 is the first step after it);
deactivate sends the neutral command once. With `autostart` (default) the node configures and
activates itself. In realtime a timer at `rate` runs the loop's watchdog. `~/reset` (std_srvs/Trigger)
restarts t0 at the next step; gains change at run time as a whole, bumpless."""

import sys
from copy import copy
from functools import partial

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from std_srvs.srv import Trigger

from heli_msgs.msg import AttitudeReference, AttitudeState, ServoCommand
from heli_runtime.diagnostics import ERROR, OK, WARN, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.params import NodeParameters, declared, descriptor
from heli_runtime.stream_auth import verified_reader
from heli_runtime.timeutil import NodeClock
from heli_runtime.topics import MEASURED_STATE, REFERENCE, RESET_SERVICE, SERVO_COMMAND, stream_qos
from heli_runtime.topics import STREAM_QOS_OVERRIDES as QOS_OVERRIDES
from heli_runtime.wire import CommandSample, decode_reference, decode_state

from heli_control import controller_loop
from heli_control.controller_loop import ControllerLoop
from heli_control.controller_output import ControllerOutput
from heli_control.controller_state import ControllerStatePublisher, message_class
from heli_control.input_auth import InputAuth
from heli_control.laws.registry import declarations_for_node

PARAMETERS = declared('heli_control', 'rise_controller')   # config/parameters/rise_controller.yaml
LAW = PARAMETERS['law']
LEVELS = {controller_loop.OK: OK, 'warn': WARN, controller_loop.ERROR: ERROR}   # /diagnostics' levels


class RiseControllerNode(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__('rise_controller', **kwargs)
        self.params = NodeParameters(self, self._declarations(),
                                     on_change=lambda changes: self.loop.propose_gains(changes),
                                     on_applied=lambda values: self.loop.apply(values))
        p = self.params.values()
        self.lockstep = p['timing_mode'] == 'lockstep'
        self.frame_id = p['frame_id']
        self._configure_error = None        # why the last configure failed (a parameter)
        warn = ThrottledWarnings(self.get_logger()).warn
        self.loop = loop = ControllerLoop(
            self.lockstep, p, CommandSample.blank(self.frame_id, ServoCommand.MODE_ACTIVE),
            CommandSample.blank(self.frame_id, ServoCommand.MODE_NEUTRAL), warn=warn, log=self._log)
        self.auth = InputAuth(p, warn, self._log)
        self.monitor = CycleMonitor(p['rate'])
        self._node_clock = NodeClock(self)  # the node's clock as integer ns, use_sim_time honoured
        publish_qos, subscribe_qos = stream_qos(p['stream_reliability'])
        self.command_pub = self.create_publisher(ServoCommand, SERVO_COMMAND, copy(publish_qos),
                                                 qos_overriding_options=QOS_OVERRIDES)
        law = loop.registered_law
        self.state_pub = self.create_publisher(message_class(law.state_type), law.state_topic, copy(publish_qos),
                                               qos_overriding_options=QOS_OVERRIDES)
        self.internals = ControllerStatePublisher(self.state_pub, self.frame_id, law)
        # In-process observers of every step with the controller state message (command, state,
        # measurement, reference); observers of the commands alone subscribe to the loop.
        self.step_listeners = self.internals.listeners
        # The publisher's publish is looked up at each command: an observer may wrap it.
        self.output = ControllerOutput(loop, lambda data: self.command_pub.publish(data), self.internals,
                                       self.monitor, self._node_clock.now_ns, self.auth.signer)
        # The subscriptions' callbacks take serialized samples (a benchmark calls them directly).
        self.on_measurement_data = self._subscribe(AttitudeState, MEASURED_STATE, decode_state, loop.on_measurement,
                                                   'measurement', subscribe_qos, self.auth.measurement)
        self.on_reference_data = self._subscribe(AttitudeReference, REFERENCE, decode_reference, loop.on_reference,
                                                 'reference', subscribe_qos, self.auth.reference)
        if not self.lockstep:
            self.create_timer(1.0 / p['rate'], self._on_watchdog)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics, stamp_ns=loop.diagnostics_stamp_ns)
        if p['autostart']:
            self.trigger_configure()
            if loop.law is None:
                raise ValueError(self._configure_error or 'configuration failed: see the log above')
            self.trigger_activate()

    def _declarations(self):
        """The node's declarations under the law its `law` parameter names (declared first, fixed at start-up:
        the law decides which gains the node has)."""
        name = self.declare_parameter(LAW.name, LAW.default, descriptor(LAW)).value
        given = {other: override.value for other, override in self._parameter_overrides.items()}
        declarations = declarations_for_node(name, given)
        self.undeclare_parameter(LAW.name)   # NodeParameters declares it again, with its guard
        return declarations

    def _subscribe(self, msg_type, topic, decode, handler, what, qos, guard):
        """A raw subscription whose samples, decoded and let through by `guard`, the output hands to the
        loop's `handler`; its callback."""
        on_data = verified_reader(decode, guard.admit, partial(self.output.answer, handler),
                                  partial(self.loop.malformed, what))
        self.create_subscription(msg_type, topic, on_data, copy(qos), raw=True, qos_overriding_options=QOS_OVERRIDES)
        return on_data

    signing_ns = property(lambda self: self.output.signing_ns)   # time inside the command signer (ns, total)
    def _log(self, level, text):
        # One call site per severity: rclpy's logger refuses a second severity from the same line.
        if level == 'error':
            self.get_logger().error(text)
        elif level == 'info':
            self.get_logger().info(text)
        else:
            self.get_logger().warn(text)

    def on_configure(self, state):
        self._configure_error = self.loop.configure(self.params)   # kept for autostart's one-line error
        return TransitionCallbackReturn.FAILURE if self._configure_error else TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self.get_logger().info('active: commanding the servos; t0 is the next step')
        self.output.answer(self.loop.activate)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        self.output.deactivate()
        self.get_logger().info('inactive: neutral servo command sent once; no further commands')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        self.loop.cleanup()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        if self.loop.active:
            self.output.deactivate()
        return TransitionCallbackReturn.SUCCESS

    def _on_watchdog(self):
        self.output.watchdog()

    def _on_reset(self, request, response):
        self.loop.request_reset()
        response.success = True
        response.message = 'reset: t0, e2(t0), the integral of e2 and Pi restart at the next step'
        return response

    def _diagnostics(self, elapsed):
        values = self.monitor.report(elapsed)
        values.update(self.output.diagnostic_values(self.get_clock().now().nanoseconds))
        level, message = self.auth.status(*self.loop.status(), values, self.count_publishers(MEASURED_STATE),
                                          self.count_publishers(REFERENCE))
        return LEVELS[level], message, values


def main(args=None):
    return run_node(RiseControllerNode, 'rise_controller', args)


if __name__ == '__main__':
    sys.exit(main())
