"""The plant simulator's loop: every decision of the plant_simulator node, without ROS.

`PlantLoop` owns the plant (heli_sim.compiled_plant.make_plant), the transport delay line, the held command,
the crash, the end of the run, the counts of refused and stale commands, and its `guard`
(heli_sim.command_guard.CommandGuard), which authenticates the commands and reports on their writers.

Inputs are decoded samples (heli_runtime.wire), integer-nanosecond times and the subscriber count the
lockstep start waits for; each call returns what to publish: a `Publication` (the state of one tick, its
stamp, whether /clock and the pose go out with it, whether the run ends with it), None, or several in
order. The node publishes each, reports the end after the final one and fills /diagnostics from
`diagnostic_values` and `status`. Poses go out with the first publication of every n-th tick (`pose_rate`).

One driver per timing mode answers the inputs:
- `LockstepDriver`: the state of tick k goes out, and the command answering it (measurement_tick k)
  integrates to tick k + 1; any other command is stale, counted and dropped. Tick 0 goes out once
  true_state has had `lockstep_start_subscribers` subscribers at two timer checks in a row; the timer
  retransmits the current tick when the loop made no progress since its previous call. /clock goes out
  every `lockstep_clock_ticks`-th tick and with a retransmitted, the crash and the final tick.
- `RealtimeDriver`: a timer at the state rate. Until the start gate (heli_sim.closed_loop.StartGate)
  opens the initial state is held and published; then every tick due on the grid (TickSchedule) is
  integrated with the held command and published, a late call catching up, and the loop delay
  (heli_sim.closed_loop.LoopDelay) counted.
"""

import math
from typing import NamedTuple

from heli_runtime.attitude_pose import TickDecimator, decimation
from heli_runtime.schedule import TickSchedule

from heli_sim.actuators import actuators_from_parameters
from heli_sim.closed_loop import LoopDelay, StartGate
from heli_sim.command_guard import CommandGuard
from heli_sim.compiled_plant import make_plant
from heli_sim.delay import DelayLine
from heli_sim.disturbance import disturbance_from_parameters
from heli_sim.models.registry import load_model

NS_PER_S = 1_000_000_000
MODE_ACTIVE = 0                 # heli_msgs/ServoCommand.MODE_ACTIVE
STALE_COMMAND_NS = NS_PER_S // 10   # realtime: a held command older than this is stale (WARN)
OK, WARN, ERROR = 'ok', 'warn', 'error'   # the levels `status` returns (the node maps them onto /diagnostics')


def stamp_ns(stamp):
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


class Publication(NamedTuple):
    """The state of one tick to publish on true_state."""
    stamp_ns: int
    tick: int                   # the state's tick, in state periods
    x: tuple                    # the plant state (phi, theta, psi, phi_dot, theta_dot, psi_dot)
    crashed: bool
    clock: bool                 # /clock goes out with it (lockstep), stamped stamp_ns
    final: bool                 # the run ends with it (completed or crashed): report the end once it is out
    pose: bool = False          # its state's pose goes out with it (pose_rate)


class _Untimed:
    """The cycle monitor of a loop that is not timed."""

    def begin(self):
        return 0.0

    def end(self, started):
        pass


class PlantLoop:
    """The plant's decisions for one timing mode (`lockstep` true or false).

    `settings` holds the node's parameter values by name. `monitor` (begin() -> started, end(started))
    times the integration cycles, as the node's CycleMonitor; `warn(kind, text)` reports a refused command
    (the node throttles per kind) and `log(level, text)` what the loop decides ('error', 'info' or
    'debug'); `state_topic` names true_state in the log."""

    def __init__(self, lockstep, settings, monitor=None, warn=None, log=None, state_topic='true_state'):
        ratio = settings['physics_rate'] / settings['state_rate']
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"parameter physics_rate ({settings['physics_rate']:g}) must be an integer multiple "
                             f"of state_rate ({settings['state_rate']:g})")
        self.lockstep = lockstep
        self.substeps = int(round(ratio))
        self.attitude_limit = settings['attitude_limit']
        self.disturbance = disturbance_from_parameters(settings['disturbance_coefficients'],
                                                       settings['disturbance_seed'],
                                                       settings['disturbance_frequency'])
        # The servo model (parameters `actuators`, `actuator_*`), None for ideal actuators.
        self.actuators = actuators_from_parameters(settings)
        self.plant, self.integrator = make_plant(load_model(settings['model']), self.disturbance,
                                                 settings['physics_rate'], settings['initial_state'],
                                                 self.actuators)
        self.state_period_ns = int(round(NS_PER_S / settings['state_rate']))
        duration = settings['duration']
        self.end_tick = int(round(duration * settings['state_rate'])) if duration > 0 else None
        self.pose_ticks = TickDecimator(decimation(settings['state_rate'], settings['pose_rate']))

        self.command = (0.0, 0.0, 0.0)   # neutral until the first command arrives
        # The transport delay: each integrated tick applies the command held n ticks before.
        self.delay = DelayLine(settings['command_delay_ticks'], self.command)
        self.applied_command = self.command
        self.stamp_ns = 0                # stamp of the newest publication (lockstep: the /clock)
        self.command_stamp_ns = None
        self.command_received_ns = None  # arrival time of the newest accepted command
        self.control_tick = 0            # index of the published state, in state periods
        self.crashed = False
        self.crash_time = None
        self.done = False
        self.refused_commands = 0        # non-finite
        self.malformed_commands = 0      # samples that are not a ServoCommand
        self.stale_commands = 0
        self.security = None             # the security problem of the last diagnostics report, or None
        self.monitor = monitor or _Untimed()
        self.warn = warn or (lambda kind, text: None)
        self.log = log or (lambda level, text: None)
        self.guard = CommandGuard(settings, self.warn)
        if self.guard.verifier is None:
            self.log('warn', 'command_auth off: servo commands are not authenticated, any writer on servo_command '
                     'is obeyed')
        self.driver = (LockstepDriver if lockstep else RealtimeDriver)(self, settings, state_topic)

    # The guard's figures, read as the loop's (the harness's counters, /diagnostics).
    verifier = property(lambda self: self.guard.verifier)
    verifying_ns = property(lambda self: self.guard.verifying_ns)
    command_links = property(lambda self: self.guard.links)

    # ----- inputs -----

    def start(self, subscribers):
        """Lockstep: the publication of tick 0 if it is not out yet and true_state has the `subscribers`
        it waits for (the retransmit timer would publish it too, later); else None."""
        return self.driver.start(subscribers)

    def on_command(self, msg, now_ns, data=None):
        """A decoded servo command that arrived at `now_ns` as `data` (the bytes verified; None: `msg` as
        heli_runtime.wire serializes it): refused and counted (non-finite, stale, not authentic), or held."""
        values = (msg.delta_lon, msg.delta_lat, msg.delta_ped)
        if not (math.isfinite(values[0]) and math.isfinite(values[1]) and math.isfinite(values[2])):
            self.refused_commands += 1
            self.warn('non_finite', f'refused a non-finite servo command {values} ({self.refused_commands} so far)')
            return None
        return self.driver.on_command(msg, values, now_ns, data)

    def on_retransmit_timer(self, subscribers):
        """Lockstep, a steady timer: the current tick again if the loop made no progress since the previous
        call (start-up before discovery, or a lost sample), or None. `subscribers`: those true_state has."""
        return self.driver.on_retransmit_timer(subscribers)

    def on_timer(self, now_ns, time_until_next_call):
        """Realtime, the timer at the state rate: an iterator of the ticks to publish, each integrated just
        before it is handed out, so publish each before taking the next. `time_until_next_call()`: ns to
        the timer's next call (or None), read once, to put the tick grid on the timer's phase."""
        return self.driver.on_timer(now_ns, time_until_next_call)

    def malformed(self, reason):
        """A sample on servo_command that is not a ServoCommand (heli_runtime.wire's reason)."""
        self.malformed_commands += 1
        self.warn('malformed', f'refused a servo command that is not a message of its type: {reason} '
                  f'({self.malformed_commands} so far)')

    # ----- steps -----

    def hold(self, msg, command, now_ns):
        """Hold the accepted `command` (its values) of `msg`, received at `now_ns`."""
        self.command = command
        self.command_stamp_ns = stamp_ns(msg.header.stamp)
        self.command_received_ns = now_ns

    def integrate(self):
        """Advance one state tick (`substeps` physics steps) with the held command as it leaves the
        transport delay line; False once crashed."""
        self.applied_command = command = self.delay.push(self.command)
        plant = self.plant
        if plant.advance(command, self.substeps, self.attitude_limit):
            return True
        self.crashed = True
        self.crash_time = plant.t
        self.log('error', f'crash at t = {plant.t:.4f} s: state {tuple(round(v, 4) for v in plant.x)} beyond the '
                 f'attitude limit {self.attitude_limit:.4f} rad or not finite; integration stopped')
        return False

    def reached_end(self):
        return self.end_tick is not None and self.control_tick >= self.end_tick

    def publication(self, stamp, clock=False, final=False):
        """The current state, stamped `stamp` (ns), to publish; `final` ends the run with it."""
        self.stamp_ns = stamp
        if final:
            self.done = True
        tick = self.control_tick
        return Publication(stamp, tick, self.plant.x, self.crashed, clock, final, self.pose_ticks.due(tick))

    def describe_end(self):
        """The log line of the run's end."""
        return (f'run complete at tick {self.control_tick} '
                f'(t = {self.plant.t:.3f} s{", crashed" if self.crashed else ""})')

    # ----- diagnostics -----

    def diagnostic_values(self, now_ns, command_writers=0):
        """The loop's figures for /diagnostics at `now_ns` (the node's clock), with `command_writers`
        publishers on servo_command. Decides the security problem `status` reports until the next call:
        commands refused since the previous call, a second writer or a second link."""
        values = {'simulated time (s)': self.plant.t,
                  'command (delta_lon, delta_lat, delta_ped)': ', '.join(f'{v:.6g}' for v in self.command)}
        if self.delay.ticks:
            values['transport delay (ticks)'] = self.delay.ticks
            values['applied command (delayed)'] = ', '.join(f'{v:.6g}' for v in self.applied_command)
        if self.command_received_ns is None:
            values['age of held command (s)'] = 'never received: neutral'
        else:
            values['age of held command (s)'] = (now_ns - self.command_received_ns) * 1e-9
        values['refused commands (non-finite)'] = self.refused_commands
        values['refused commands (malformed)'] = self.malformed_commands
        values['stale commands (lockstep)'] = self.stale_commands
        values.update(self.driver.diagnostic_values())
        self.security = self.guard.report(values, command_writers)
        return values

    def status(self, now_ns):
        """(level, message) of the loop at `now_ns`, after `diagnostic_values`: level OK, WARN or ERROR."""
        if self.crashed:
            return ERROR, f'crashed at t = {self.crash_time:.4f} s: integration stopped'
        if self.security:
            return ERROR, self.security
        if self.done:
            return OK, 'run complete'
        level, message = self.driver.status(now_ns)
        off = level == OK and self.guard.verifier is None     # the opt-out stays visible while all is well
        return (WARN, f'{message}; command authentication off (command_auth off)') if off else (level, message)


STALLED_RETRANSMITS = 3   # retransmits of one tick in a row before the lockstep plant reports a stall


class LockstepDriver:
    """Lockstep: the plant advances one tick per answer to its newest published tick."""

    def __init__(self, loop, settings, state_topic):
        self.loop = loop
        self.clock_ticks = settings['lockstep_clock_ticks']
        self.start_subscribers = settings['lockstep_start_subscribers']
        self.state_topic = state_topic
        self.last_seen_tick = None       # tick of the newest publication (None: tick 0 is not out yet)
        self.tick_at_last_check = None   # control tick at the previous retransmit check
        self.retransmits = 0
        self.unanswered = 0              # retransmits of the current tick in a row (0 once it is answered)
        self.ready_checks, self._waiting_logged = 0, False   # start checks in a row that found the subscribers

    def start(self, subscribers):
        if self.loop.control_tick == 0 and self.last_seen_tick is None and self.start_subscribers == 0:
            return self._tick()
        return None

    def _subscribers_ready(self, subscribers):
        """Lockstep start, at a retransmit check: true_state had lockstep_start_subscribers matched subscribers
        at this check and the one before (a subscriber's side of a match can complete after this side's)."""
        self.ready_checks = self.ready_checks + 1 if subscribers >= self.start_subscribers else 0
        if self.start_subscribers == 0 or self.ready_checks >= 2:
            return True
        if subscribers < self.start_subscribers and not self._waiting_logged:
            self._waiting_logged = True
            self.loop.log('info', f'lockstep: tick 0 waits for {self.start_subscribers} subscribers of '
                                  f'{self.state_topic} ({subscribers} matched)')
        return False

    def _tick(self, retransmit=False, final=False):
        """The publication of the current tick (of the crash, once crashed)."""
        loop = self.loop
        tick = self.last_seen_tick = loop.control_tick
        if loop.crashed:
            return loop.publication(int(round(loop.crash_time * NS_PER_S)), True, final)
        clock = retransmit or tick % self.clock_ticks == 0 or loop.reached_end()
        return loop.publication(tick * loop.state_period_ns, clock, final)

    def on_retransmit_timer(self, subscribers):
        loop = self.loop
        if loop.done or (self.last_seen_tick is None and not self._subscribers_ready(subscribers)):
            return None
        publication = None
        if self.tick_at_last_check == loop.control_tick or self.last_seen_tick is None:
            if self.last_seen_tick is not None:
                self.retransmits += 1
                self.unanswered += 1
                loop.log('debug', f'lockstep: no answer for tick {loop.control_tick}; publishing it again')
            publication = self._tick(retransmit=True)
        self.tick_at_last_check = loop.control_tick
        return publication

    def on_command(self, msg, command, now_ns, data):
        loop = self.loop
        if loop.done or loop.crashed or msg.measurement_tick != loop.control_tick:
            loop.stale_commands += 1   # a retransmitted answer for a tick already advanced
            return None
        if not loop.guard.authentic(msg, data):
            return None
        loop.hold(msg, command, now_ns)
        started = loop.monitor.begin()
        ok = loop.integrate()
        loop.monitor.end(started)
        if ok:
            loop.control_tick += 1
        self.unanswered = 0
        return self._tick(final=not ok or loop.reached_end())

    def on_timer(self, now_ns, time_until_next_call):
        return ()

    def diagnostic_values(self):
        return {'retransmitted ticks (lockstep)': self.retransmits,
                'retransmits of the current tick (lockstep)': self.unanswered}

    def status(self, now_ns):
        # A lockstep loop has no failsafe: with an answer missing (a stopped stream, a silent peer) it waits
        # for good, and says so once the tick has gone out STALLED_RETRANSMITS times more without one.
        if self.unanswered >= STALLED_RETRANSMITS and not self.loop.done:
            return WARN, (f'waiting: no answer for tick {self.loop.control_tick} after {self.unanswered} '
                          f'retransmits')
        return OK, 'integrating'


class RealtimeDriver:
    """Realtime: the held initial state until the start gate opens, then every tick due on the grid."""

    def __init__(self, loop, settings, state_topic):
        self.loop = loop
        backlog = max(1, int(settings['realtime_max_backlog'] * settings['state_rate'] + 1e-9))
        self.schedule = TickSchedule(loop.state_period_ns, backlog)
        self.start_gate = StartGate(settings['realtime_start_answers'])
        self.loop_delay = LoopDelay()
        self.commanded = False           # the start gate opened (integration started)
        self.command_tick = 0            # the state tick the held command answers

    def start(self, subscribers):
        return None

    def on_retransmit_timer(self, subscribers):
        return None

    def on_command(self, msg, command, now_ns, data):
        if not self.loop.guard.authentic(msg, data):
            return None
        self.loop.hold(msg, command, now_ns)
        self.command_tick = msg.measurement_tick
        if not self.commanded and msg.mode == MODE_ACTIVE:
            self.commanded = self.start_gate.answered(stamp_ns(msg.measurement_stamp))
            if self.commanded:
                self.loop.log('info', f'realtime: integration starts; {self.start_gate.describe()}')
        return None

    def on_timer(self, now_ns, time_until_next_call):
        """Every state tick due by the clock since integration began is integrated (`substeps` RK4 steps
        with the held command) and handed out, stamped with its grid time origin + k / state_rate. A late
        timer call thus catches up instead of losing periods, so the stream keeps its declared rate and
        simulated time keeps up with the clock. A backlog beyond `realtime_max_backlog` is skipped, counted
        as an overrun, rather than integrated open-loop or let the node fall ever further behind."""
        loop = self.loop
        if loop.crashed or loop.done:
            return
        if not self.commanded:
            # Until the start gate opens (peers still starting, DDS discovery, a controller still working
            # through a queue of old states), hold the initial state and keep publishing it: integrated
            # open-loop on the first command, the model's bias G diverges within about 0.5 s.
            self.start_gate.published(now_ns)
            yield loop.publication(now_ns)
            return
        started = loop.monitor.begin()
        schedule = self.schedule
        if not schedule.started:
            # The grid on the timer's own phase (TickSchedule.start_on_timer): each call publishes the
            # tick of its scheduled time, not the previous one.
            schedule.start_on_timer(now_ns + (time_until_next_call() or 0), loop.control_tick + 1)
        for tick in schedule.due(now_ns):
            self.loop_delay.integrated(loop.control_tick, self.command_tick)
            ok = loop.integrate()
            if ok:
                loop.control_tick = tick
            final = not ok or loop.reached_end()
            yield loop.publication(schedule.stamp_ns(tick), final=final)
            if final:
                break
        loop.monitor.end(started)

    def diagnostic_values(self):
        values = {'overruns (backlog skipped)': self.schedule.overruns}
        largest, late = self.loop_delay.report()
        values['loop delay max (state periods)'] = 'none integrated' if largest is None else largest
        values['ticks integrated with a command 2+ periods old (total)'] = late
        if not self.commanded:
            values['start gate'] = self.start_gate.describe()
        return values

    def status(self, now_ns):
        received = self.loop.command_received_ns
        if received is not None and now_ns - received > STALE_COMMAND_NS:
            return WARN, 'holding a stale servo command'
        if not self.commanded:
            return OK, 'holding the initial state until the controller answers promptly'
        return OK, 'integrating'
