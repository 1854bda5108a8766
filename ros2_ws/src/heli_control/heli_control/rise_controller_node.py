"""rise_controller: the RISE/SDU attitude law as a managed (lifecycle) ROS 2 node.

The node converts messages and parameters and wires topics and timers to plain classes that hold the
logic: heli_control.rise (the law), heli_control.input_checks (which inputs are refused),
heli_control.step_schedule (when the law steps) and heli_control.failsafe (the realtime failsafe).

Subscribes the measured state and the reference, publishes the servo command and the controller's
internal state (rise_state, while it has a subscriber) once per control step, and /diagnostics once a
second.

Lifecycle: configure reads and validates the gains; activate starts commanding (t0 is the first step
after it); deactivate sends the neutral command once and stops. With `autostart` (default) the node
configures and activates itself at start-up, as a plain node would.

Timing: the law steps on the measurement's arrival in both modes (PX4's attitude loop is scheduled by
its sensor topic the same way): a step never reuses an old sample, and the command leaves as soon as
the measurement is in. lockstep: the command for plant tick k is computed as soon as the measurement
of tick k and the reference stamped with the same time are in. realtime: each new measurement is
answered with the newest reference; a faster stream is decimated onto `rate`; behind the stream (a
measurement older than `max_measurement_lag` on arrival: a backlog after a stall) every queued sample is
checked and counted and the newest is stepped on once, at the first tick of the wall-clock watchdog
timer (at `rate`) that finds no newer one; the same timer runs the failsafe.

Gains K, beta, alpha and the sign matrix D are parameters; a change is validated as a whole (refused
with the reason otherwise) and takes effect together at the next step, bumpless: at that step the new
gains give the command the old ones would have (RiseController.set_gains). `~/reset` (std_srvs/Trigger)
restarts t0 at the next step. Every restart of t0 (reset, activate, recovery from the failsafe) is
bumpless too: its first command equals the command in force, the newest one published.

The failsafe's and deactivation's command is `neutral_mode` (heli_control.neutral): by default the
low-pass filtered recent active commands (model-free), or servo centre, or explicit trim values.

Every command is signed when `command_key_file` names a key (heli_runtime.signing; a plant holding the
same key refuses unsigned, forged and replayed commands).
"""

import sys
import time

import numpy as np
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from std_srvs.srv import Trigger

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_runtime import timeutil
from heli_runtime.diagnostics import ERROR, OK, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.params import NodeParameters, declared
from heli_runtime.signing import CommandSigner, load_key_parameter
from heli_runtime.timeutil import NodeClock, set_stamp
from heli_runtime.topics import (
    CONTROLLER_STATE,
    MEASURED_STATE,
    REFERENCE,
    RESET_SERVICE,
    SERVO_COMMAND,
    stream_qos,
)
from heli_runtime.wire import (
    CommandSample,
    controller_state_bytes,
    decode_reference,
    decode_state,
    encode_command,
    reader,
)

from heli_control.compiled_rise import CompiledRiseController
from heli_control.failsafe import ENGAGE, RECOVER, Failsafe
from heli_control.input_checks import REPEAT, InputChecker
from heli_control.neutral import NeutralCommand
from heli_control.rise import GainError, RiseGains
from heli_control.step_schedule import LockstepPairing, RealtimeSchedule, restarts_t0

GAIN_PARAMETERS = ('k', 'beta', 'alpha', 'd')
CRASHED = AttitudeState.STATUS_CRASHED
NS_PER_S = timeutil.NS_PER_S

PARAMETERS = declared('heli_control', 'rise_controller')   # config/parameters/rise_controller.yaml


class RiseControllerNode(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__('rise_controller', **kwargs)
        self.params = NodeParameters(self, PARAMETERS, on_change=self._on_parameter_change,
                                     on_applied=self._apply_parameters)
        p = self.params.values()
        self.lockstep = p['timing_mode'] == 'lockstep'
        self.rate = p['rate']
        self.frame_id = p['frame_id']
        self.period_ns = timeutil.period_ns(self.rate)
        self.controller = None
        self.active = False
        self._pending_gains = None
        self._pending_reset = False
        self._configure_error = None        # why the last configure failed (a parameter)

        warnings = ThrottledWarnings(self.get_logger())
        self.checks = InputChecker(self.lockstep, p['reference_jump_limit'], p['input_timeout'], warnings.warn)
        self.pairing = LockstepPairing()
        self.schedule = RealtimeSchedule(self.period_ns, p['max_measurement_lag'] * NS_PER_S)
        self.supervisor = Failsafe(self.period_ns, p['input_timeout'] * NS_PER_S)
        self.neutral = NeutralCommand(p['neutral_mode'], p['neutral_command'], p['neutral_time_constant'])
        self._in_force = (0.0, 0.0, 0.0)    # the newest command published (what the servos hold)
        key_file = p['command_key_file']
        self.signer = CommandSigner(load_key_parameter(key_file), p['link_id']) if key_file else None
        self.signing_ns = 0              # time inside the signer (its cost, on /diagnostics)
        self.measurement = None             # newest accepted measurement and reference (messages)
        self.reference = None
        self.ticks = 0
        self.neutral_commands = 0
        self.monitor = CycleMonitor(self.rate)
        # In-process observers (the one-process harness, tests) of every step: command listeners are called
        # with (command, measurement, reference), step listeners also with the controller state message,
        # which is filled for them even while nobody subscribes to rise_state.
        self.command_listeners = []
        self.step_listeners = []
        self._node_clock = NodeClock(self)  # the node's clock as integer ns, use_sim_time honoured

        # One active and one neutral command (heli_runtime.wire samples, published as their bytes) and one
        # controller state message (filled for step listeners only), refilled at every step: building
        # them anew would cost more than the law's step. In-process listeners that keep a value past the
        # call must copy it.
        self._command = CommandSample.blank(self.frame_id, ServoCommand.MODE_ACTIVE)
        self._neutral_command = CommandSample.blank(self.frame_id, ServoCommand.MODE_NEUTRAL)
        self._state = RiseControllerState()
        self._state.header.frame_id = self.frame_id
        self._state_gains = None            # the RiseGains whose values _state holds
        self._wire_gains = None             # the RiseGains whose values _wire_gain_values lists
        self._wire_gain_values = None

        publish_qos, subscribe_qos = stream_qos(p['stream_reliability'])
        self.command_pub = self.create_publisher(ServoCommand, SERVO_COMMAND, publish_qos)
        self.state_pub = self.create_publisher(RiseControllerState, CONTROLLER_STATE, publish_qos)
        if self.lockstep:
            on_measurement, on_reference = self._on_lockstep_measurement, self._on_lockstep_reference
        else:
            on_measurement, on_reference = self._on_realtime_measurement, self._on_realtime_reference
        # Both streams are taken serialized and read by heli_runtime.wire, which costs a fraction of
        # rclpy's conversion into message objects; the handlers read the samples as they would messages.
        self.on_measurement_data = reader(decode_state, on_measurement,
                                          lambda reason: self.checks.malformed('measurement', reason))
        self.on_reference_data = reader(decode_reference, on_reference,
                                        lambda reason: self.checks.malformed('reference', reason))
        self.create_subscription(AttitudeState, MEASURED_STATE, self.on_measurement_data, subscribe_qos, raw=True)
        self.create_subscription(AttitudeReference, REFERENCE, self.on_reference_data, subscribe_qos, raw=True)
        if not self.lockstep:
            self.create_timer(1.0 / self.rate, self._on_watchdog)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        # lockstep: stamped with the newest accepted measurement's time (its own clock may stay on system
        # time); before the first one, and in realtime, with the node's clock.
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics, stamp_ns=self._lockstep_stamp_ns)
        if p['autostart']:
            self.trigger_configure()
            if self.controller is None:
                raise ValueError(self._configure_error or 'configuration failed: see the log above')
            self.trigger_activate()

    # ----- state shown to tests, the harness and diagnostics -----

    @property
    def refused_inputs(self):
        return self.checks.refused

    @property
    def failsafe(self):
        return self.supervisor.engaged

    @property
    def own_stalls(self):
        return self.supervisor.own_stalls

    @property
    def decimated(self):
        return self.schedule.decimated

    @property
    def skipped_behind(self):
        return self.schedule.skipped_behind

    @property
    def missed_ticks(self):
        return self.schedule.missed_ticks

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
        self.controller = CompiledRiseController(gains, 1.0 / self.rate)
        self.get_logger().info(f"configured: {'lockstep' if self.lockstep else 'realtime'} at "
                               f'{self.rate:g} Hz, gains {gains.describe()}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self.controller.reset(self._in_force)   # bumpless: the first command equals the one in force
        self.pairing.reset()
        self.schedule.restart()
        self.supervisor.activate(self.get_clock().now().nanoseconds)
        self.active = True
        self.get_logger().info('active: commanding the servos; t0 is the next step')
        if self.lockstep:
            self._lockstep_step()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        self.active = False
        self.supervisor.deactivate()
        self._publish_neutral()
        self.get_logger().info('inactive: neutral servo command sent once; no further commands')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        self.controller = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        if self.active:
            self.active = False
            self.supervisor.deactivate()
            self._publish_neutral()
        return TransitionCallbackReturn.SUCCESS

    # ----- parameters and reset -----

    def _on_parameter_change(self, changes):
        """Validates a run-time set across parameters: the gains as a whole, once configured."""
        gains = {name: list(changes[name]) for name in GAIN_PARAMETERS if name in changes}
        if not gains or self.controller is None:
            return None   # unconfigured: configure will read (and check) them
        base = self._pending_gains or self.controller.gains
        try:
            self._pending_gains = base.replace(**gains)
        except GainError as exc:
            return str(exc)
        self.get_logger().info(f'gains accepted, in effect (bumpless) from the next step: '
                               f'{self._pending_gains.describe()}')
        return None

    def _apply_parameters(self, values):
        """Pushes accepted run-time values into the logic classes."""
        if 'input_timeout' in values:
            self.checks.jump_window_s = values['input_timeout']
            self.supervisor.timeout_ns = values['input_timeout'] * NS_PER_S
        if 'reference_jump_limit' in values:
            self.checks.jump_limit = values['reference_jump_limit']
        if 'max_measurement_lag' in values:
            self.schedule.max_lag_ns = values['max_measurement_lag'] * NS_PER_S
        if 'neutral_command' in values:
            self.neutral.trim = NeutralCommand(trim=values['neutral_command']).trim
        if 'neutral_mode' in values:
            self.neutral.mode = values['neutral_mode']
        if 'neutral_time_constant' in values:
            self.neutral.time_constant = float(values['neutral_time_constant'])

    def _on_reset(self, request, response):
        self._pending_reset = True
        response.success = True
        response.message = 'reset: t0, e2(t0), the integral of e2 and Pi restart at the next step'
        return response

    # ----- lockstep -----

    def _on_lockstep_measurement(self, msg):
        ns = self.checks.measurement(timeutil.from_msg(msg.header.stamp), msg.eta, msg.eta_dot,
                                     msg.status == CRASHED, msg.tick)
        if ns is None:
            return
        if ns is REPEAT:
            # The plant published this tick again (retransmit): the same command again, if one was sent
            # (signed anew: the plant refuses a timestamp it has seen).
            command = self.pairing.repeat() if self.active else None
            if command is not None:
                self._publish_command(command)
                return
        else:
            self.measurement = msg
            self.pairing.add_measurement(msg.tick, ns, msg)
            self.supervisor.received('measurement', self._node_clock.now_ns())
        self._lockstep_step()

    def _on_lockstep_reference(self, msg):
        ns = self.checks.reference(timeutil.from_msg(msg.header.stamp), msg.eta_r, msg.eta_r_dot, msg.eta_r_ddot)
        if ns is None or ns is REPEAT:
            return
        self.reference = msg
        self.pairing.add_reference(ns, msg)
        self.supervisor.received('reference', self._node_clock.now_ns())
        self._lockstep_step()

    def _lockstep_step(self):
        if not self.active:
            return
        pair = self.pairing.due()
        if pair is not None:
            self.pairing.answered(self._compute(*pair))

    # ----- realtime -----

    def _on_realtime_measurement(self, msg):
        ns = self.checks.measurement(timeutil.from_msg(msg.header.stamp), msg.eta, msg.eta_dot,
                                     msg.status == CRASHED, msg.tick)
        if ns is None:
            return
        self.measurement = msg
        now = self.get_clock().now().nanoseconds
        if self.schedule.offer(ns, now):
            self._realtime_step(ns, now)
        else:
            self.supervisor.received('measurement', now)   # a backlog sample, pending for the watchdog

    def _realtime_step(self, ns, now):
        """The newest measurement (stamped `ns`) is usable: step the law on it if the schedule says so."""
        if not self.active or self.reference is None:
            self.supervisor.received('measurement', now)
            return
        verdict = self.supervisor.on_measurement(now)
        if verdict is None:
            return      # the reference is stale: the watchdog engages (or holds) the failsafe
        if verdict is RECOVER:
            self._pending_reset = True
            self.schedule.restart()
            self.get_logger().warn('recovered from failsafe: fresh inputs; t0 restarts now, from the neutral '
                                   'command in force')
        if self.schedule.due(ns):
            if restarts_t0(self.measurement.tick):
                self._pending_reset = True      # the plant holds its initial state: no wind-up meanwhile
            self._compute(now, self.measurement, self.reference)

    def _on_realtime_reference(self, msg):
        ns = self.checks.reference(timeutil.from_msg(msg.header.stamp), msg.eta_r, msg.eta_r_dot, msg.eta_r_ddot,
                                   check_jump=not self.supervisor.engaged)
        if ns is None:
            return
        self.reference = msg
        self.supervisor.received('reference', self.get_clock().now().nanoseconds)

    def _on_watchdog(self):
        """At `rate`: the step on a pending backlog measurement (the executor has delivered the queue by
        now), then the failsafe's watchdog; in the failsafe, the neutral command every tick."""
        if not self.active:
            return
        now = self.get_clock().now().nanoseconds
        pending = self.schedule.take_pending()
        if pending is not None:
            self._realtime_step(pending, now)
        verdict = self.supervisor.watchdog(now)
        if verdict is None:
            return
        if verdict is ENGAGE:
            self.get_logger().error(f'failsafe: {self.supervisor.describe_stale(now)}; commanding neutral servos')
        started = self.monitor.begin()
        self._publish_neutral(now)
        self.monitor.end(started)

    # ----- commands -----

    def _publish_neutral(self, stamp_ns=None):
        command = self._neutral_command
        set_stamp(command.header.stamp, self._node_clock.now_ns() if stamp_ns is None else stamp_ns)
        command.delta_lon, command.delta_lat, command.delta_ped = self.neutral.value().tolist()
        if self.measurement is not None:
            command.measurement_stamp = self.measurement.header.stamp
            command.measurement_tick = self.measurement.tick
        self._publish_command(command)
        self.neutral_commands += 1

    def _publish_command(self, command):
        self._in_force = (command.delta_lon, command.delta_lat, command.delta_ped)
        if self.signer is not None:
            started = time.perf_counter_ns()
            self.signer.sign(command)
            self.signing_ns += time.perf_counter_ns() - started
        self.command_pub.publish(encode_command(command))

    def _compute(self, stamp_ns, meas, ref):
        started = self.monitor.begin()
        if self._pending_gains is not None:
            self.controller.set_gains(self._pending_gains)
            self._pending_gains = None
        if self._pending_reset:
            self.controller.reset(self._in_force)   # bumpless: this step's command equals the one in force
            self._pending_reset = False
        controller = self.controller
        delta = controller.advance(stamp_ns / NS_PER_S, meas.eta, meas.eta_dot, ref.eta_r, ref.eta_r_dot)
        command = self._command
        set_stamp(command.header.stamp, stamp_ns)
        command.delta_lon, command.delta_lat, command.delta_ped = delta
        command.measurement_stamp = meas.header.stamp   # a sample's stamp, never refilled
        command.measurement_tick = meas.tick
        self._publish_command(command)
        self.neutral.observe(delta, controller.period)
        # rise_state goes out while someone subscribes to it (a recorder, a tool): with nobody matched, its
        # publication (the largest message of the loop) would cost time for nothing. The count is DDS's matched
        # subscriptions, remote ones included, read at every step, so a subscriber gets every step from
        # its match on. It goes out serialized; the message object is filled only for step listeners.
        subscribed = self.state_pub.get_subscription_count() > 0
        state = self._state
        if subscribed or self.step_listeners:
            e1, e2, e2_initial, integral_e2, pi, delta_ = controller.internals()
            g = controller.gains
            t0_ns = int(round(controller.t0 * NS_PER_S))
        if subscribed:
            if g is not self._wire_gains:    # a RiseGains is immutable: its values are listed on change only
                self._wire_gains = g
                self._wire_gain_values = [float(v) for row in (g.d, g.k, g.beta, g.alpha) for v in row]
            values = np.concatenate((e1, e2, e2_initial, integral_e2, pi)).tolist()
            values += self._wire_gain_values
            values += delta_.tolist()
            self.state_pub.publish(controller_state_bytes(self.frame_id, stamp_ns, controller.tick - 1, t0_ns,
                                                          values))
        if self.step_listeners:
            set_stamp(state.header.stamp, stamp_ns)
            state.tick = controller.tick - 1
            set_stamp(state.t0, t0_ns)
            # Written into the message's own float64[3] arrays (a setter would make a new array each).
            state.e1[:], state.e2[:], state.e2_initial[:] = e1, e2, e2_initial
            state.integral_e2[:], state.pi[:], state.delta[:] = integral_e2, pi, delta_
            if g is not self._state_gains:  # copied into the message on change only
                state.d, state.k, state.beta, state.alpha = g.d, g.k, g.beta, g.alpha
                self._state_gains = g
        self.ticks += 1
        self.monitor.end(started)
        for listener in self.command_listeners:
            listener(command, meas, ref)
        for listener in self.step_listeners:
            listener(command, state, meas, ref)
        return command

    # ----- diagnostics -----

    def _lockstep_stamp_ns(self):
        if not self.lockstep or self.measurement is None:
            return None
        return timeutil.from_msg(self.measurement.header.stamp)

    def _diagnostics(self, elapsed):
        now = self.get_clock().now().nanoseconds
        values = self.monitor.report(elapsed)
        for name, received in self.supervisor.received_ns.items():
            values[f'age of newest {name} (s)'] = (now - received) * 1e-9 if received is not None else 'never'
        values.update({f'refused inputs: {kind}': n for kind, n in self.checks.refused.items()})
        values['neutral commands (total)'] = self.neutral_commands
        if not self.lockstep:
            values['missed ticks, no new measurement (total)'] = self.schedule.missed_ticks
            values['decimated measurements (total)'] = self.schedule.decimated
            values['measurements skipped to catch up (total)'] = self.schedule.skipped_behind
            values['own stalls (watchdog checks deferred)'] = self.supervisor.own_stalls
        values['command signing'] = f'on, link {self.signer.link_id}' if self.signer else 'off (no command_key_file)'
        if self.signer is not None:
            values['command signing time (s, total)'] = f'{self.signing_ns * 1e-9:.6f}'
        values['neutral mode'] = self.neutral.mode
        values['lifecycle'] = 'active' if self.active else ('inactive' if self.controller else 'unconfigured')
        if self.supervisor.engaged:
            return ERROR, 'failsafe: inputs stale, neutral servos', values
        if not self.active:
            return OK, values['lifecycle'], values
        return OK, 'tracking', values


def main(args=None):
    return run_node(RiseControllerNode, 'rise_controller', args)


if __name__ == '__main__':
    sys.exit(main())
