"""plant_simulator: the helicopter model as a ROS 2 node (a thin shell over heli_sim.plant.Plant).

Integrates the model with RK4 at `physics_rate` (the compiled step of heli_sim.compiled_plant, equal to
Plant.step to the bit), holding the latest servo command between updates
(zero-order hold), and publishes the true attitude/rate state at `state_rate`.

timing_mode 'realtime': a wall-clock (or sim-clock, with use_sim_time) timer runs the physics steps. It
holds (and publishes) the initial state until the controller answers it promptly, `realtime_start_answers`
times in a row (heli_sim.closed_loop.StartGate), so integration begins on a loop that keeps up; /diagnostics
reports how old the applied command is (the loop delay, in state periods).
timing_mode 'lockstep': the plant owns /clock. It publishes /clock and the state of tick k, then waits
for the servo command computed from that tick's measurement (ServoCommand.measurement_tick == k) before
integrating to tick k+1. Nothing else paces the loop, so a lockstep run is deterministic and as fast as
the stack can compute. A steady-clock timer republishes tick k if nothing answers it (start-up, before
DDS discovery has matched every peer); with `lockstep_start_subscribers` n, tick 0 waits until n
subscribers of true_state are matched (a recorder that must hold the whole run).
With `lockstep_clock_ticks` n > 1, /clock goes out with every
n-th tick only (and with a retransmitted, the crash and the final tick): peers that take time from the
stamps of the states they answer need no /clock, and the loop saves a publication and its delivery
per tick.
"""

import math
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from heli_msgs.msg import AttitudeState, ServoCommand
from heli_runtime import timeutil
from heli_runtime.diagnostics import ERROR, OK, WARN, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.params import NodeParameters, declared
from heli_runtime.schedule import TickSchedule
from heli_runtime.signing import CommandVerifier, load_key_parameter
from heli_runtime.timeutil import NodeClock
from heli_runtime.topics import CLOCK, CLOCK_QOS, SERVO_COMMAND, TRUE_STATE, stream_qos
from heli_runtime.wire import StateSample, decode_command, encode_state, reader

from heli_sim.closed_loop import LoopDelay, StartGate
from heli_sim.compiled_plant import make_plant
from heli_sim.delay import DelayLine
from heli_sim.disturbance import Disturbance
from heli_sim.model import load_model

PARAMETERS = declared('heli_sim', 'plant_simulator')   # config/parameters/plant_simulator.yaml


class PlantSimulatorNode(Node):
    def __init__(self, **kwargs):
        super().__init__('plant_simulator', **kwargs)
        self.params = NodeParameters(self, PARAMETERS, on_change=self._on_parameter_change)
        p = self.params.values()
        ratio = p['physics_rate'] / p['state_rate']
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"parameter physics_rate ({p['physics_rate']:g}) must be an integer multiple of "
                             f"state_rate ({p['state_rate']:g})")
        self.substeps = int(round(ratio))
        self.lockstep = p['timing_mode'] == 'lockstep'
        self.clock_ticks = p['lockstep_clock_ticks']
        self.attitude_limit = p['attitude_limit']
        self.frame_id = p['frame_id']
        coeffs = p['disturbance_coefficients']
        if len(coeffs) == 6:
            # The coefficients rule; the seed names them (in the log and diagnostics) only when they are
            # its draw, as with the scenario parameter files, which give both.
            seed = p['disturbance_seed']
            drawn = seed >= 0 and Disturbance.from_seed(seed).coefficients.reshape(-1).tolist() == list(coeffs)
            disturbance = Disturbance([coeffs[0:2], coeffs[2:4], coeffs[4:6]], p['disturbance_frequency'],
                                      seed=seed if drawn else None)
        elif len(coeffs) == 1 and p['disturbance_seed'] >= 0:
            disturbance = Disturbance.from_seed(p['disturbance_seed'], p['disturbance_frequency'])
        elif len(coeffs) == 1:
            disturbance = Disturbance.none()
        else:
            raise ValueError(f'parameter disturbance_coefficients: expected 6 values (or [0.0]), got {coeffs!r}')
        self.plant, integrator = make_plant(load_model(p['model']), disturbance, p['physics_rate'],
                                            p['initial_state'])
        self.state_period_ns = timeutil.period_ns(p['state_rate'])
        self.end_tick = int(round(p['duration'] * p['state_rate'])) if p['duration'] > 0 else None

        self.command = (0.0, 0.0, 0.0)   # neutral until the first command arrives
        # The transport delay: each integrated tick applies the command held n ticks before.
        self.delay = DelayLine(p['command_delay_ticks'], self.command)
        self.applied_command = self.command
        self._clock_ns = 0               # stamp of the newest published state (lockstep: the /clock)
        self.command_stamp_ns = None
        self.control_tick = 0            # index of the published state, in state periods
        self.crashed = False
        self.crash_time = None
        self.done = False
        self.refused_commands = 0        # non-finite
        self.malformed_commands = 0      # samples that are not a ServoCommand
        self.stale_commands = 0
        key_file = p['command_key_file']
        self.verifier = CommandVerifier(load_key_parameter(key_file), p['command_max_skew']) if key_file else None
        self.verifying_ns = 0            # time inside the verifier (its cost, on /diagnostics)
        self._refused_reported = 0       # verifier refusals up to the previous diagnostics report
        self.command_links = set()       # link ids of the applied commands
        self.command_writers = 0         # publishers on servo_command, at the last diagnostics report
        self.commanded = False           # realtime: the start gate opened (integration started)
        self.command_tick = 0            # realtime: the state tick the held command answers
        self.command_received_ns = None  # node-clock time of the newest accepted command
        self._warnings = ThrottledWarnings(self.get_logger())
        self.monitor = CycleMonitor(p['state_rate'])
        self.state_listeners = []        # in-process observers (the one-process harness)
        self.done_listeners = []         # called once when the run completes or crashes

        # The state goes out serialized and the commands are taken serialized (heli_runtime.wire: a
        # fraction of the cost of rclpy's message objects). One state sample and one /clock message,
        # refilled for every tick. (In-process listeners that keep a state must copy it.)
        self._node_clock = NodeClock(self)
        self._state = StateSample.blank(self.frame_id)
        self._clock_msg = ClockMsg()
        publish_qos, subscribe_qos = stream_qos(p['stream_reliability'])
        self.state_pub = self.create_publisher(AttitudeState, TRUE_STATE, publish_qos)
        self.on_command_data = reader(decode_command, self._on_command, self._refuse_malformed)
        self.create_subscription(ServoCommand, SERVO_COMMAND, self.on_command_data, subscribe_qos, raw=True)
        if self.lockstep:
            self.clock_pub = self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
            self._answered_tick = -1
            self._last_seen_tick = None
            self._tick_at_last_check = None
            self.retransmits = 0
            self.start_subscribers = p['lockstep_start_subscribers']
            self._waiting_logged = False
            self.create_timer(p['lockstep_retransmit_period'], self._retransmit,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            backlog = max(1, int(p['realtime_max_backlog'] * p['state_rate'] + 1e-9))
            self.schedule = TickSchedule(self.state_period_ns, backlog)
            self.start_gate = StartGate(p['realtime_start_answers'])
            self.loop_delay = LoopDelay()
            self._tick_timer = self.create_timer(1.0 / p['state_rate'], self._physics_tick)
        # Stamped with the node's time: in lockstep the simulated time of the newest /clock it published.
        self.diagnostics = DiagnosticsPublisher(
            self, self._diagnostics, stamp_ns=self._published_clock_ns if self.lockstep else None)
        self.get_logger().info(
            f"{p['timing_mode']}: model '{self.plant.model.name}', {integrator} at {p['physics_rate']:g} Hz, "
            f"state at {p['state_rate']:g} Hz, disturbance {disturbance.describe()}")

    def _on_parameter_change(self, changes):
        if 'attitude_limit' in changes:
            self.attitude_limit = changes['attitude_limit']
        return None

    # ----- common -----

    def _state_msg(self, stamp_ns):
        """The state of the current tick, stamped `stamp_ns` (the node's one StateSample; eta and eta_dot
        are tuples)."""
        msg = self._state
        timeutil.set_stamp(msg.header.stamp, stamp_ns)
        x = self.plant.x
        msg.eta = x[0:3]
        msg.eta_dot = x[3:6]
        msg.tick = self.control_tick
        msg.status = AttitudeState.STATUS_CRASHED if self.crashed else AttitudeState.STATUS_OK
        return msg

    def _published_clock_ns(self):
        return self._clock_ns

    def _publish_state(self, stamp_ns, clock=True):
        self._clock_ns = stamp_ns
        msg = self._state_msg(stamp_ns)
        if self.lockstep and clock:
            timeutil.set_stamp(self._clock_msg.clock, stamp_ns)   # the state's stamp
            self.clock_pub.publish(self._clock_msg)
        self.state_pub.publish(encode_state(msg))
        for listener in self.state_listeners:
            listener(msg)

    def _valid_command(self, msg):
        values_ = (msg.delta_lon, msg.delta_lat, msg.delta_ped)
        if not (math.isfinite(values_[0]) and math.isfinite(values_[1]) and math.isfinite(values_[2])):
            self.refused_commands += 1
            self._warnings.warn('non_finite', f'refused a non-finite servo command {values_} '
                                f'({self.refused_commands} so far)')
            return None
        return values_

    def _integrate(self, substeps):
        """Advance one state tick (`substeps` physics steps) with the held command as it leaves the
        transport delay line; False once crashed."""
        self.applied_command = command = self.delay.push(self.command)
        if self.plant.advance(command, substeps, self.attitude_limit):
            return True
        self.crashed = True
        self.crash_time = self.plant.t
        self.get_logger().error(
            f'crash at t = {self.plant.t:.4f} s: state {tuple(round(v, 4) for v in self.plant.x)} beyond the '
            f'attitude limit {self.attitude_limit:.4f} rad or not finite; integration stopped')
        return False

    # ----- lockstep -----

    def start(self):
        """Publish the initial state (tick 0); the retransmit timer would do it too, later."""
        if self.lockstep and self.control_tick == 0 and self._last_seen_tick is None and self._subscribers_ready():
            self._publish_tick()

    def _subscribers_ready(self):
        """Lockstep start: true_state has the lockstep_start_subscribers matched subscribers it waits for."""
        matched = self.state_pub.get_subscription_count()
        if matched >= self.start_subscribers:
            return True
        if not self._waiting_logged:
            self._waiting_logged = True
            self.get_logger().info(f'lockstep: tick 0 waits for {self.start_subscribers} subscribers of '
                                   f'{TRUE_STATE} ({matched} matched)')
        return False

    def _publish_tick(self, retransmit=False):
        self._last_seen_tick = self.control_tick
        if self.crashed:
            self._publish_state(int(round(self.crash_time * timeutil.NS_PER_S)))
            return
        tick = self.control_tick
        clock = (retransmit or tick % self.clock_ticks == 0
                 or (self.end_tick is not None and tick >= self.end_tick))
        self._publish_state(tick * self.state_period_ns, clock)

    def _retransmit(self):
        """Steady-clock timer: publish the current tick again if the loop made no progress since the
        previous call (start-up before discovery, or a lost sample)."""
        if self.done or (self._last_seen_tick is None and not self._subscribers_ready()):
            return
        if self._tick_at_last_check == self.control_tick or self._last_seen_tick is None:
            if self._last_seen_tick is not None:
                self.retransmits += 1
                self.get_logger().debug(f'lockstep: no answer for tick {self.control_tick}; publishing it again')
            self._publish_tick(retransmit=True)
        self._tick_at_last_check = self.control_tick

    def _authentic(self, msg):
        """True if the command may be applied: signed with the key and newer than the last accepted one
        of its link (always true without a key). A refusal is counted and logged (throttled)."""
        if self.verifier is None:
            self.command_links.add(msg.link_id)
            return True
        started = time.perf_counter_ns()
        reason = self.verifier.check(msg)
        self.verifying_ns += time.perf_counter_ns() - started
        if reason is None:
            self.command_links.add(msg.link_id)
            return True
        self._warnings.warn(reason, f'refused a servo command: {self.verifier.last_refusal} '
                            f'({self.verifier.refused[reason]} {reason} so far)')
        return False

    def _refuse_malformed(self, reason):
        self.malformed_commands += 1
        self._warnings.warn('malformed', f'refused a servo command that is not a message of its type: {reason} '
                            f'({self.malformed_commands} so far)')

    def _on_command(self, msg):
        command = self._valid_command(msg)
        if command is None:
            return
        if not self.lockstep:
            if not self._authentic(msg):
                return
            self.command = command
            self.command_tick = msg.measurement_tick
            self.command_stamp_ns = timeutil.from_msg(msg.header.stamp)
            self.command_received_ns = self._node_clock.now_ns()
            if not self.commanded and msg.mode == ServoCommand.MODE_ACTIVE:
                self.commanded = self.start_gate.answered(timeutil.from_msg(msg.measurement_stamp))
                if self.commanded:
                    self.get_logger().info(f'realtime: integration starts; {self.start_gate.describe()}')
            return
        if self.done or self.crashed or msg.measurement_tick != self.control_tick:
            self.stale_commands += 1   # a retransmitted answer for a tick already advanced
            return
        if not self._authentic(msg):
            return
        self.command = command
        self.command_stamp_ns = timeutil.from_msg(msg.header.stamp)
        self.command_received_ns = self._node_clock.now_ns()
        started = self.monitor.begin()
        ok = self._integrate(self.substeps)
        self.monitor.end(started)
        if ok:
            self.control_tick += 1
        self._publish_tick()
        if not ok or (self.end_tick is not None and self.control_tick >= self.end_tick):
            self._finish()

    def _finish(self):
        self.done = True
        self.get_logger().info(f'run complete at tick {self.control_tick} '
                               f'(t = {self.plant.t:.3f} s{", crashed" if self.crashed else ""})')
        for listener in self.done_listeners:
            listener()

    # ----- real time -----

    def _physics_tick(self):
        """Realtime: runs at the state rate; every state tick due by the clock since integration began
        is integrated (`substeps` RK4 steps with the held command) and published, stamped with its grid
        time origin + k / state_rate. A late timer call thus catches up instead of losing periods, so
        the stream keeps its declared rate and simulated time keeps up with the clock. A backlog beyond
        `realtime_max_backlog` is skipped, counted as an overrun, rather than integrated open-loop or let
        the node fall ever further behind."""
        if self.crashed or self.done:
            return
        now = self._node_clock.now_ns()
        if not self.commanded:
            # Until the start gate opens (peers still starting, DDS discovery, a controller still working
            # through a queue of old states), hold the initial state and keep publishing it: integrated
            # open-loop on the first command, the model's bias G diverges within about 0.5 s.
            self.start_gate.published(now)
            self._publish_state(now)
            return
        started = self.monitor.begin()
        if not self.schedule.started:
            # The grid on the timer's own phase (TickSchedule.start_on_timer): each call publishes the
            # tick of its scheduled time, not the previous one.
            until = self._tick_timer.time_until_next_call()
            self.schedule.start_on_timer(now + (until or 0), self.control_tick + 1)
        for tick in self.schedule.due(now):
            self.loop_delay.integrated(self.control_tick, self.command_tick)
            ok = self._integrate(self.substeps)
            if ok:
                self.control_tick = tick
            self._publish_state(self.schedule.stamp_ns(tick))
            if not ok or (self.end_tick is not None and self.control_tick >= self.end_tick):
                self._finish()
                break
        self.monitor.end(started)

    # ----- diagnostics -----

    def _security_report(self, values):
        """Adds the command-authentication figures to `values`; the ERROR message if commands were
        refused since the previous report or a second writer is on servo_command, else None."""
        self.command_writers = self.count_publishers(SERVO_COMMAND)
        values['servo_command writers'] = self.command_writers
        values['command links seen'] = ', '.join(map(str, sorted(self.command_links))) or 'none'
        problems = []
        if self.command_writers > 1:
            problems.append(f'{self.command_writers} writers on servo_command (expected one controller)')
        if len(self.command_links) > 1:
            problems.append(f'commands from {len(self.command_links)} links '
                            f'({", ".join(map(str, sorted(self.command_links)))})')
        if self.verifier is None:
            values['command authentication'] = 'off (no command_key_file): any writer is obeyed'
            return '; '.join(problems) or None
        values['command authentication'] = 'on (HMAC-SHA256)'
        values['accepted signed commands'] = self.verifier.accepted
        values['command verification time (s, total)'] = f'{self.verifying_ns * 1e-9:.6f}'
        for reason, n in self.verifier.refused.items():
            values[f'refused commands: {reason}'] = n
        new = self.verifier.refused_total - self._refused_reported
        self._refused_reported = self.verifier.refused_total
        if new:
            problems.insert(0, f'{new} servo commands refused since the last report '
                            f'(last: {self.verifier.last_refusal})')
        return '; '.join(problems) or None

    def _diagnostics(self, elapsed):
        # In lockstep the node's own clock does not follow the /clock it publishes: rate per wall second.
        values = self.monitor.report(None if self.lockstep else elapsed)
        values['simulated time (s)'] = self.plant.t
        values['command (delta_lon, delta_lat, delta_ped)'] = ', '.join(f'{v:.6g}' for v in self.command)
        if self.delay.ticks:
            values['transport delay (ticks)'] = self.delay.ticks
            values['applied command (delayed)'] = ', '.join(f'{v:.6g}' for v in self.applied_command)
        if self.command_received_ns is None:
            values['age of held command (s)'] = 'never received: neutral'
        else:
            values['age of held command (s)'] = (self.get_clock().now().nanoseconds - self.command_received_ns) * 1e-9
        values['refused commands (non-finite)'] = self.refused_commands
        values['refused commands (malformed)'] = self.malformed_commands
        values['stale commands (lockstep)'] = self.stale_commands
        if self.lockstep:
            values['retransmitted ticks (lockstep)'] = self.retransmits
        else:
            values['overruns (backlog skipped)'] = self.schedule.overruns
            largest, late = self.loop_delay.report()
            values['loop delay max (state periods)'] = 'none integrated' if largest is None else largest
            values['ticks integrated with a command 2+ periods old (total)'] = late
            if not self.commanded:
                values['start gate'] = self.start_gate.describe()
        security = self._security_report(values)
        if self.crashed:
            return ERROR, f'crashed at t = {self.crash_time:.4f} s: integration stopped', values
        if security:
            return ERROR, security, values
        if self.done:
            return OK, 'run complete', values
        if not self.lockstep and self.command_received_ns is not None and \
                self.get_clock().now().nanoseconds - self.command_received_ns > 0.1 * timeutil.NS_PER_S:
            return WARN, 'holding a stale servo command', values
        if not self.lockstep and not self.commanded:
            return OK, 'holding the initial state until the controller answers promptly', values
        return OK, 'integrating', values


def main(args=None):
    return run_node(PlantSimulatorNode, 'plant_simulator', args)


if __name__ == '__main__':
    sys.exit(main())
