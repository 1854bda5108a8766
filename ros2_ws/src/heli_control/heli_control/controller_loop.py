"""The attitude controller's loop: every decision of the rise_controller node, without ROS.

`ControllerLoop` owns the law and what decides when it steps and on what: the input checks
(heli_control.input_checks), the lockstep pairing or the realtime schedule (heli_control.step_schedule),
the failsafe (heli_control.failsafe), the neutral command (heli_control.neutral), the gains read and checked
at configure and at run time, gain changes and resets pending until the next step, and the command in force
(the newest one handed out: what the servos hold).

Inputs are decoded samples (heli_runtime.wire: the attribute names of heli_msgs' messages) and the time
of their arrival in integer nanoseconds; each call returns the command to publish, or None. The caller
(the node, through heli_control.controller_output) publishes what it gets, signs it, times the calls and
reports on /diagnostics, with the level and message of `status`.

One driver per timing mode answers the inputs:
- `LockstepDriver`: the command for plant tick k is computed once the measurement of tick k and the
  reference stamped with the same time are both in; a retransmitted tick gets the same command again.
- `RealtimeDriver`: each new measurement is answered with the newest reference, a faster stream is
  decimated onto the control rate, a backlog is stepped on once at the watchdog tick, and the watchdog
  (called at the control rate) engages the failsafe on stale inputs and commands neutral while engaged.

Every restart of t0 (activation, reset, recovery from the failsafe, a plant holding its initial state) is
bumpless: the law restarts from the command in force, so its first command equals it. A gain change takes
effect as a whole at the next step, bumpless too (the law's set_gains).
"""

from heli_control.failsafe import ENGAGE, RECOVER, Failsafe
from heli_control.input_checks import REPEAT, InputChecker
from heli_control.laws.law import GainError
from heli_control.laws.registry import DEFAULT_LAW, law_named
from heli_control.neutral import NeutralCommand
from heli_control.step_schedule import LockstepPairing, RealtimeSchedule, restarts_t0

NS_PER_S = 1_000_000_000
CRASHED = 1          # heli_msgs/AttitudeState.STATUS_CRASHED (a test holds these to the .msg files)
MODE_ACTIVE = 0      # heli_msgs/ServoCommand.MODE_ACTIVE
MODE_NEUTRAL = 1     # heli_msgs/ServoCommand.MODE_NEUTRAL
OK, ERROR = 'ok', 'error'   # the levels `status` returns (the node maps them onto /diagnostics')


def stamp_ns(stamp):
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def set_stamp(stamp, ns):
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)


class ControllerLoop:
    """The controller's decisions for one timing mode (`lockstep` true or false).

    `settings` holds the node's parameter values by name (rate, input_timeout, start_timeout, reference_jump_limit,
    max_measurement_lag, neutral_mode, neutral_command, neutral_time_constant). `active_command` and
    `neutral_command` are the two command samples the loop refills (heli_runtime.wire.CommandSample);
    `warn(text)` and `log(level, text)` report what the loop decides ('error', 'warn' or 'info')."""

    def __init__(self, lockstep, settings, active_command, neutral_command, warn=None, log=None):
        self.lockstep = lockstep
        self.rate = settings['rate']
        self.period_ns = int(round(NS_PER_S / self.rate))
        self.log = log or (lambda level, text: None)
        self.checks = InputChecker(lockstep, settings['reference_jump_limit'], settings['input_timeout'], warn)
        self.supervisor = Failsafe(self.period_ns, settings['input_timeout'] * NS_PER_S,
                                   settings.get('start_timeout', settings['input_timeout']) * NS_PER_S)
        self.neutral = NeutralCommand(settings['neutral_mode'], settings['neutral_command'],
                                      settings['neutral_time_constant'])
        # The registered law (heli_control.laws.registry) the `law` setting names, and its controller,
        # from configure on.
        self.registered_law = law_named(settings.get('law', DEFAULT_LAW))
        self.law = None
        self.active = False
        self.pending_gains = None
        self.pending_reset = False
        self.in_force = (0.0, 0.0, 0.0)     # the newest command handed out
        self.measurement = None             # newest accepted measurement and reference (samples)
        self.reference = None
        self.stepped_on = None              # (measurement, reference) of the newest step
        self.ticks = 0                      # steps of the law
        self.neutral_commands = 0
        # In-process observers of every step, called with (command, measurement, reference).
        self.command_listeners = []
        self._command = active_command
        self._neutral_command = neutral_command
        self.driver = (LockstepDriver if lockstep else RealtimeDriver)(self, settings)

    # ----- lifecycle -----

    def configure(self, parameters):
        """The law, with the gains read from `parameters` (values by name). Returns why they are refused
        ('parameter ...', logged; the law stays unconfigured), or None."""
        try:
            gains = self.registered_law.create_gains({name: parameters[name]
                                                      for name in self.registered_law.parameter_names})
        except GainError as exc:
            reason = f'parameter {exc}'
            self.log('error', f'configure refused: {reason}')
            return reason
        self.law = self.registered_law.compiled(gains, 1.0 / self.rate)
        self.log('info', f"configured: law {self.registered_law.name}, {'lockstep' if self.lockstep else 'realtime'} "
                         f'at {self.rate:g} Hz, gains {gains.describe()}')
        return None

    def cleanup(self):
        self.law = None

    def activate(self, now_ns):
        """Start commanding: t0 is the next step. Returns a command due at once (lockstep), or None."""
        self.law.reset(self.in_force)
        self.supervisor.activate(now_ns)
        self.active = True
        return self.driver.activated()

    def deactivate(self, now_ns):
        """Stop commanding; returns the neutral command to send once."""
        self.active = False
        self.supervisor.deactivate()
        return self.neutral_at(now_ns)

    # ----- run-time changes -----

    def propose_gains(self, changes):
        """A run-time set of parameters (values by name): its change of some of the law's gains checked
        as a whole against the gains in force (or pending), once configured (before, configure reads and
        checks them). Accepted gains take effect, bumpless, at the next step. Returns the refusal, or None."""
        gains = {name: list(changes[name]) for name in self.registered_law.parameter_names if name in changes}
        if not gains or self.law is None:
            return None
        try:
            self.pending_gains = (self.pending_gains or self.law.gains).replace(**gains)
        except GainError as exc:
            return str(exc)
        self.log('info', f'gains accepted, in effect (bumpless) from the next step: {self.pending_gains.describe()}')
        return None

    def request_reset(self):
        """t0, e2(t0), the integral of e2 and Pi restart at the next step (bumpless)."""
        self.pending_reset = True

    def apply(self, values):
        """Accepted run-time parameter values (by name) into the decision classes."""
        if 'input_timeout' in values:
            self.checks.jump_window_s = values['input_timeout']
            self.supervisor.timeout_ns = values['input_timeout'] * NS_PER_S
        if 'reference_jump_limit' in values:
            self.checks.jump_limit = values['reference_jump_limit']
        if 'max_measurement_lag' in values:
            self.driver.max_lag_changed(values['max_measurement_lag'] * NS_PER_S)
        if 'neutral_command' in values:
            self.neutral.trim = NeutralCommand(trim=values['neutral_command']).trim
        if 'neutral_mode' in values:
            self.neutral.mode = values['neutral_mode']
        if 'neutral_time_constant' in values:
            self.neutral.time_constant = float(values['neutral_time_constant'])

    # ----- inputs -----

    def on_measurement(self, sample, now_ns):
        return self.driver.on_measurement(sample, now_ns)

    def on_reference(self, sample, now_ns):
        return self.driver.on_reference(sample, now_ns)

    def on_watchdog(self, now_ns):
        """At the control rate (realtime): the pending backlog step, then the failsafe's check. Returns the
        commands to publish, in order (none, the step's, the failsafe's neutral, or both)."""
        return self.driver.on_watchdog(now_ns)

    def malformed(self, what, reason):
        self.checks.malformed(what, reason)

    def check_measurement(self, msg):
        """The input checks on a measurement sample: its stamp (ns), REPEAT, or None (refused)."""
        return self.checks.measurement(stamp_ns(msg.header.stamp), msg.eta, msg.eta_dot, msg.status == CRASHED,
                                       msg.tick)

    # ----- state -----

    @property
    def refused_inputs(self):
        return self.checks.refused

    @property
    def failsafe(self):
        return self.supervisor.engaged

    @property
    def lifecycle(self):
        return 'active' if self.active else ('inactive' if self.law else 'unconfigured')

    def status(self):
        """(level, message) for /diagnostics: ERROR in the failsafe, else OK: 'tracking', 'waiting for the
        first measurement and reference' (active, not yet both received), or the lifecycle state."""
        if self.failsafe:
            return ERROR, 'failsafe: inputs stale, neutral servos'
        if self.active and self.ticks == 0:
            missing = [name for name, t in self.supervisor.received_ns.items() if t is None]
            if missing:
                return OK, f"waiting for the first {' and '.join(missing)}"
        return OK, 'tracking' if self.active else self.lifecycle

    def diagnostics_stamp_ns(self):
        """Lockstep: the stamp of the newest accepted measurement (the node's own clock may stay on system
        time); None before the first one and in realtime (the node's clock then)."""
        if not self.lockstep or self.measurement is None:
            return None
        return stamp_ns(self.measurement.header.stamp)

    def diagnostic_values(self, now_ns):
        values = {}
        for name, received in self.supervisor.received_ns.items():
            values[f'age of newest {name} (s)'] = (now_ns - received) * 1e-9 if received is not None else 'never'
        values.update({f'refused inputs: {kind}': n for kind, n in self.checks.refused.items()})
        values['neutral commands (total)'] = self.neutral_commands
        values.update(self.driver.diagnostic_values())
        return values

    # ----- commands -----

    def neutral_at(self, stamp):
        command = self._neutral_command
        set_stamp(command.header.stamp, stamp)
        command.delta_lon, command.delta_lat, command.delta_ped = self.neutral.value().tolist()
        if self.measurement is not None:
            command.measurement_stamp = self.measurement.header.stamp
            command.measurement_tick = self.measurement.tick
        if self.reference is not None:
            command.reference_stamp = self.reference.header.stamp
        self.in_force = (command.delta_lon, command.delta_lat, command.delta_ped)
        self.neutral_commands += 1
        return command

    def step(self, stamp, meas, ref):
        """One step of the law on `meas` and `ref`, its command stamped `stamp` (ns)."""
        law = self.law
        if self.pending_gains is not None:
            law.set_gains(self.pending_gains)
            self.pending_gains = None
        if self.pending_reset:
            law.reset(self.in_force)
            self.pending_reset = False
        delta = law.advance(stamp / NS_PER_S, meas.eta, meas.eta_dot, ref.eta_r, ref.eta_r_dot)
        command = self._command
        set_stamp(command.header.stamp, stamp)
        command.delta_lon, command.delta_lat, command.delta_ped = delta
        command.measurement_stamp = meas.header.stamp     # a sample's stamp, never refilled
        command.measurement_tick = meas.tick
        command.reference_stamp = ref.header.stamp         # which reference: for a real-time bag's replay
        self.in_force = delta
        self.neutral.observe(delta, law.period)
        self.stepped_on = (meas, ref)
        self.ticks += 1
        for listener in self.command_listeners:
            listener(command, meas, ref)
        return command


class LockstepDriver:
    """Lockstep: a step when the measurement of a tick and the reference of its stamp are both in."""

    def __init__(self, loop, settings):
        self.loop = loop
        self.pairing = LockstepPairing()

    def activated(self):
        self.pairing.reset()
        return self._step()

    def max_lag_changed(self, max_lag_ns):
        pass

    def on_measurement(self, msg, now_ns):
        loop = self.loop
        ns = loop.check_measurement(msg)
        if ns is None:
            return None
        if ns is REPEAT:
            # The plant published this tick again: the same command again, if one was sent.
            command = self.pairing.repeat() if loop.active else None
            if command is not None:
                return command
        else:
            loop.measurement = msg
            self.pairing.add_measurement(msg.tick, ns, msg)
            loop.supervisor.received('measurement', now_ns)
        return self._step()

    def on_reference(self, msg, now_ns):
        loop = self.loop
        ns = loop.checks.reference(stamp_ns(msg.header.stamp), msg.eta_r, msg.eta_r_dot, msg.eta_r_ddot)
        if ns is None or ns is REPEAT:
            return None
        loop.reference = msg
        self.pairing.add_reference(ns, msg)
        loop.supervisor.received('reference', now_ns)
        return self._step()

    def on_watchdog(self, now_ns):
        return ()

    def _step(self):
        if not self.loop.active:
            return None
        pair = self.pairing.due()
        if pair is None:
            return None
        command = self.loop.step(*pair)
        self.pairing.answered(command)
        return command

    def diagnostic_values(self):
        return {}


class RealtimeDriver:
    """Realtime: a step on each new measurement (decimated onto the rate), a backlog stepped on once at the
    watchdog tick, the failsafe checked at every watchdog tick."""

    def __init__(self, loop, settings):
        self.loop = loop
        self.schedule = RealtimeSchedule(loop.period_ns, settings['max_measurement_lag'] * NS_PER_S)

    def activated(self):
        self.schedule.restart()
        return None

    def max_lag_changed(self, max_lag_ns):
        self.schedule.max_lag_ns = max_lag_ns

    def on_measurement(self, msg, now_ns):
        loop = self.loop
        ns = loop.check_measurement(msg)
        if ns is None:
            return None
        loop.measurement = msg
        if self.schedule.offer(ns, now_ns):
            return self._step(ns, now_ns)
        loop.supervisor.received('measurement', now_ns)   # a backlog sample, pending for the watchdog
        return None

    def on_reference(self, msg, now_ns):
        loop = self.loop
        ns = loop.checks.reference(stamp_ns(msg.header.stamp), msg.eta_r, msg.eta_r_dot, msg.eta_r_ddot,
                                   check_jump=not loop.supervisor.engaged)
        if ns is None:
            return None
        loop.reference = msg
        loop.supervisor.received('reference', now_ns)
        return None

    def on_watchdog(self, now_ns):
        """The step on a pending backlog measurement (the executor has delivered the queue by now), then
        the failsafe's check; in the failsafe, the neutral command."""
        loop = self.loop
        if not loop.active:
            return ()
        commands = []
        pending = self.schedule.take_pending()
        if pending is not None:
            command = self._step(pending, now_ns)
            if command is not None:
                commands.append(command)
        verdict = loop.supervisor.watchdog(now_ns)
        if verdict is not None:
            if verdict is ENGAGE:
                loop.log('error', f'failsafe: {loop.supervisor.describe_stale(now_ns)}; commanding neutral servos')
            commands.append(loop.neutral_at(now_ns))
        return commands

    def _step(self, ns, now_ns):
        loop = self.loop
        if not loop.active or loop.reference is None:
            loop.supervisor.received('measurement', now_ns)
            return None
        verdict = loop.supervisor.on_measurement(now_ns)
        if verdict is None:
            return None     # the reference is stale: the watchdog engages (or holds) the failsafe
        if verdict is RECOVER:
            loop.pending_reset = True
            self.schedule.restart()
            loop.log('warn', 'recovered from failsafe: fresh inputs; t0 restarts now, from the neutral command '
                             'in force')
        if not self.schedule.due(ns):
            return None
        if restarts_t0(loop.measurement.tick):
            loop.pending_reset = True       # the plant holds its initial state: no wind-up meanwhile
        return loop.step(now_ns, loop.measurement, loop.reference)

    def diagnostic_values(self):
        return {
            'missed ticks, no new measurement (total)': self.schedule.missed_ticks,
            'decimated measurements (total)': self.schedule.decimated,
            'measurements skipped to catch up (total)': self.schedule.skipped_behind,
            'own stalls (watchdog checks deferred)': self.loop.supervisor.own_stalls,
        }
