"""plant_simulator: the helicopter model as a ROS 2 node (a thin shell over heli_sim.plant_loop.PlantLoop).

The loop holds every decision: it integrates the model with RK4 at `physics_rate` (the compiled step of
heli_sim.compiled_plant, equal to Plant.step to the bit), holding the latest servo command between updates
(zero-order hold), and says which true attitude/rate states go out at `state_rate`; it refuses non-finite,
stale and (with `command_key_file`) unauthenticated commands, detects the crash and ends the run. The node
declares the parameters (config/parameters/plant_simulator.yaml), takes the commands serialized
(heli_runtime.wire), hands each to the loop with its arrival time, runs the timers, publishes what the loop
returns (the state, serialized and signed as link `link_id`, /clock, the state's pose at `pose_rate`) and
reports on /diagnostics once a second.

timing_mode 'realtime': a wall-clock (or sim-clock, with use_sim_time) timer runs the physics steps. It
holds (and publishes) the initial state until the controller answers it promptly, `realtime_start_answers`
times in a row (heli_sim.closed_loop.StartGate), so integration begins on a loop that keeps up; /diagnostics
reports how old the applied command is (the loop delay, in state periods).
timing_mode 'lockstep': the plant owns /clock. It publishes /clock and the state of tick k, then waits
for the servo command computed from that tick's measurement (ServoCommand.measurement_tick == k) before
integrating to tick k+1. Nothing else paces the loop, so a lockstep run is deterministic and as fast as
the stack can compute. A steady-clock timer republishes tick k if nothing answers it (start-up, before
DDS discovery has matched every peer); with `lockstep_start_subscribers` n, tick 0 waits until n
subscribers of true_state are matched (a recorder that must hold the whole run). With
`lockstep_clock_ticks` n > 1, /clock goes out with every n-th tick only (and with a retransmitted, the crash
and the final tick): peers that take time from the stamps of the states they answer need no /clock, and the
loop saves a publication and its delivery per tick.
"""

import sys

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from heli_msgs.msg import AttitudeState, ServoCommand
from heli_runtime.diagnostics import ERROR, OK, WARN, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.params import NodeParameters, declared
from heli_runtime.pose_publisher import POSE, PosePublisher
from heli_runtime.stream_auth import STATE_TYPE, describe_signer, signed_encoder, writer_signer
from heli_runtime.timeutil import NodeClock, set_stamp
from heli_runtime.topics import CLOCK, CLOCK_QOS, SERVO_COMMAND, TRUE_STATE, stream_qos
from heli_runtime.topics import STREAM_QOS_OVERRIDES as QOS_OVERRIDES
from heli_runtime.wire import StateSample, decode_command, encode_state, reader

from heli_sim import plant_loop
from heli_sim.plant_loop import PlantLoop

PARAMETERS = declared('heli_sim', 'plant_simulator')   # config/parameters/plant_simulator.yaml
LEVELS = {plant_loop.OK: OK, plant_loop.WARN: WARN, plant_loop.ERROR: ERROR}   # /diagnostics' levels


class PlantSimulatorNode(Node):
    def __init__(self, **kwargs):
        super().__init__('plant_simulator', **kwargs)
        self.params = NodeParameters(self, PARAMETERS, on_change=self._on_parameter_change)
        p = self.params.values()
        self.lockstep = p['timing_mode'] == 'lockstep'
        self.monitor = CycleMonitor(p['state_rate'])
        self.loop = PlantLoop(self.lockstep, p, self.monitor, ThrottledWarnings(self.get_logger()).warn, self._log,
                              state_topic=TRUE_STATE)
        self.state_listeners = []        # in-process observers (the one-process harness)
        self.done_listeners = []         # called once when the run completes or crashes

        # The state goes out serialized and the commands are taken serialized (heli_runtime.wire: a
        # fraction of the cost of rclpy's message objects). One state sample and one /clock message,
        # refilled for every tick. (In-process listeners that keep a state must copy it.)
        self._node_clock = NodeClock(self)
        self._state = StateSample.blank(p['frame_id'])
        self.signer = writer_signer(p, STATE_TYPE)   # true states signed with the commands' key
        self._encode = signed_encoder(encode_state, self.signer)
        self._clock_msg = ClockMsg()
        publish_qos, subscribe_qos = stream_qos(p['stream_reliability'])
        self.state_pub = self.create_publisher(AttitudeState, TRUE_STATE, publish_qos,
                                               qos_overriding_options=QOS_OVERRIDES)
        self.on_command_data = reader(decode_command, self._on_command, self.loop.malformed, with_data=True)
        self.create_subscription(ServoCommand, SERVO_COMMAND, self.on_command_data, subscribe_qos, raw=True,
                                 qos_overriding_options=QOS_OVERRIDES)
        self.poses = PosePublisher(self, POSE, p['frame_id'], p['body_marker']) if p['pose_rate'] > 0 else None
        if self.lockstep:
            self.clock_pub = self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
            self.create_timer(p['lockstep_retransmit_period'], self._on_retransmit_timer,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._tick_timer = self.create_timer(1.0 / p['state_rate'], self._on_tick_timer)
        # Stamped with the node's time: in lockstep the simulated time of the newest /clock it published.
        self.diagnostics = DiagnosticsPublisher(
            self, self._diagnostics, stamp_ns=(lambda: self.loop.stamp_ns) if self.lockstep else None)
        loop = self.loop
        self.get_logger().info(
            f"{p['timing_mode']}: model '{loop.plant.model.name}', {loop.integrator} at {p['physics_rate']:g} Hz, "
            f"state at {p['state_rate']:g} Hz, disturbance {loop.disturbance.describe()}")

    def _on_parameter_change(self, changes):
        if 'attitude_limit' in changes:
            self.loop.attitude_limit = changes['attitude_limit']

    def _log(self, level, text):
        # One call site per severity: rclpy's logger refuses a second severity from the same line.
        if level == 'error':
            self.get_logger().error(text)
        elif level == 'debug':
            self.get_logger().debug(text)
        elif level == 'warn':
            self.get_logger().warn(text)
        else:
            self.get_logger().info(text)

    def start(self):
        """Lockstep: publish the initial state (tick 0); the retransmit timer would do it too, later."""
        self._publish(self.loop.start(self.state_pub.get_subscription_count()))

    def _on_command(self, msg, data):
        self._publish(self.loop.on_command(msg, self._node_clock.now_ns(), data))

    def _on_retransmit_timer(self):
        self._publish(self.loop.on_retransmit_timer(self.state_pub.get_subscription_count()))

    def _on_tick_timer(self):
        for publication in self.loop.on_timer(self._node_clock.now_ns(), self._tick_timer.time_until_next_call):
            self._publish(publication)

    def _publish(self, publication):
        """The state of a publication from the loop (and /clock with it); the run's end after its final one."""
        if publication is None:
            return
        msg = self._state
        stamp_ns = publication.stamp_ns
        set_stamp(msg.header.stamp, stamp_ns)
        msg.eta, msg.eta_dot = publication.x[0:3], publication.x[3:6]
        msg.tick = publication.tick
        msg.status = AttitudeState.STATUS_CRASHED if publication.crashed else AttitudeState.STATUS_OK
        if publication.clock:
            set_stamp(self._clock_msg.clock, stamp_ns)   # the state's stamp
            self.clock_pub.publish(self._clock_msg)
        self.state_pub.publish(self._encode(msg))
        if publication.pose:
            self.poses.publish(stamp_ns, publication.x)
        for listener in self.state_listeners:
            listener(msg)
        if publication.final:
            self.get_logger().info(self.loop.describe_end())
            for listener in self.done_listeners:
                listener()

    def _diagnostics(self, elapsed):
        # In lockstep the node's own clock does not follow the /clock it publishes: rate per wall second.
        values = self.monitor.report(None if self.lockstep else elapsed)
        now_ns = self.get_clock().now().nanoseconds
        values.update(self.loop.diagnostic_values(now_ns, self.count_publishers(SERVO_COMMAND)))
        describe_signer(self.signer, values, 'true state')
        level, message = self.loop.status(now_ns)
        return LEVELS[level], message, values


def main(args=None):
    return run_node(PlantSimulatorNode, 'plant_simulator', args)


if __name__ == '__main__':
    sys.exit(main())
