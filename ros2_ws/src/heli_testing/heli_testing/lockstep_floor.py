"""The bare-rclpy floor of the stack's lockstep loop: the same graph with no computation.

Four nodes named like the stack's, on one executor in their own context, with the stack's topics,
message types, QoS and lockstep hand-off, each publishing as soon as its input is in:

    plant     /clock + true_state (tick k)  on the servo command answering tick k-1
    noise     measured_state                on true_state (the header and tick passed through)
    reference reference                     on /clock (stamped with the clock)
    control   servo_command + rise_state    once the measurement and the reference of one stamp are in
                                            (rise_state only while it has a subscriber, as the stack)

No physics, noise, law or diagnostics: each node fills its preallocated output message's stamp and tick
and publishes it. What remains is what rclpy and Fast DDS cost per tick for this graph, the rate a
lockstep stack of this graph cannot exceed on this machine and executor.

Three graphs (`GRAPHS`), matching heli_bringup.stack_parameters' lockstep layouts (PEER_CLOCKS):
- 'sim_time': the three peers of the plant run with use_sim_time true, so rclpy's time source of each
  subscribes /clock too: /clock reaches four subscriptions per tick (the reference's trigger and three
  time sources).
- 'stamps': the peers take time from message stamps (use_sim_time false); /clock reaches only the
  reference generator's trigger.
- 'lean': as 'stamps', and the plant publishes /clock every LEAN_CLOCK_TICKS ticks only; on each /clock
  the reference generator publishes the references of the next LEAN_CLOCK_TICKS ticks at once (the
  reference depends on time alone). Per tick that leaves the four hand-offs of the loop (true_state,
  measured_state, reference, servo_command) and 1/LEAN_CLOCK_TICKS of a /clock.
`recorder=True` adds a node with the in-process recorder's subscriptions (raw, depth 1000, on the six
stack topics, /parameter_events and /diagnostics), which only counts what it receives.

Two transports (`TRANSPORTS`): 'serialized', the stack's, where the four streams of the loop and
rise_state travel as bytes (raw subscriptions, publication of bytes) read and written by
heli_runtime.wire, the stack's codec; and 'typed', where every node publishes and takes rclpy's message
objects, the way a plain rclpy node passes them. The floor of the stack is the serialized one; the typed
one shows what the stack saves by its transport.

No ROS work is done at import; `run_floor` builds, runs and tears down one graph.
"""

import os
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg

from heli_bags.recorder import RECORD_DEPTH
from heli_bringup.harness import SteadyRate
from heli_bringup.stack_parameters import LEAN_CLOCK_TICKS
from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_runtime import timeutil
from heli_runtime.node_main import make_executor, middleware_defaults
from heli_runtime.topics import (
    CLOCK,
    CLOCK_QOS,
    CONTROLLER_STATE,
    MEASURED_STATE,
    PUBLISH_QOS,
    REFERENCE,
    SERVO_COMMAND,
    STREAM_QOS,
    TRUE_STATE,
)
from heli_runtime.wire import (
    CONTROLLER_STATE_TYPE,
    CommandSample,
    StateSample,
    controller_state_bytes,
    decode_command,
    decode_reference,
    decode_state,
    encode_command,
    encode_state,
    reference_bytes,
    state_field_names,
)

GRAPHS = {'sim_time': True, 'stamps': False, 'lean': False}   # graph -> use_sim_time of the plant's peers
TRANSPORTS = ('serialized', 'typed')
_ZEROS9 = (0.0,) * 9
_STATE_ZEROS = (0.0,) * (3 * len(state_field_names(CONTROLLER_STATE_TYPE)))   # the internals' float64[3] fields
RETRANSMIT_PERIOD = 0.2                           # s, the plant's lockstep_retransmit_period default


class _Plant(Node):
    def __init__(self, rate, end_tick, clock_ticks=1, serialized=True, **kw):
        super().__init__('plant_simulator', **kw)
        self.serialized = serialized
        self.period_ns = timeutil.period_ns(rate)
        self.end_tick = end_tick
        self.clock_ticks = clock_ticks
        self.clocks = 0
        self.tick = 0
        self.done = Future()
        self.tick_listeners = []
        if serialized:
            self.state = StateSample.blank()
        else:
            self.state = AttitudeState()
        self.clock = ClockMsg()
        self.clock_pub = self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
        self.state_pub = self.create_publisher(AttitudeState, TRUE_STATE, PUBLISH_QOS)
        if serialized:
            self.create_subscription(ServoCommand, SERVO_COMMAND, lambda data: self._on_command(decode_command(data)),
                                     STREAM_QOS, raw=True)
        else:
            self.create_subscription(ServoCommand, SERVO_COMMAND, self._on_command, STREAM_QOS)
        self._checked = None
        self.create_timer(RETRANSMIT_PERIOD, self._retransmit, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish_tick(self, retransmit=False):
        ns = self.tick * self.period_ns
        stamp = self.state.header.stamp
        stamp.sec, stamp.nanosec = ns // timeutil.NS_PER_S, ns % timeutil.NS_PER_S
        self.state.tick = self.tick
        if retransmit or self.tick % self.clock_ticks == 0:
            self.clock.clock.sec, self.clock.clock.nanosec = stamp.sec, stamp.nanosec
            self.clock_pub.publish(self.clock)
            self.clocks += 1
        self.state_pub.publish(encode_state(self.state) if self.serialized else self.state)
        for listener in self.tick_listeners:
            listener(self.tick)

    def _on_command(self, msg):
        if msg.measurement_tick != self.tick or self.done.done():
            return
        self.tick += 1
        self.publish_tick()
        if self.tick >= self.end_tick:
            self.done.set_result(True)

    def _retransmit(self):
        if self._checked == self.tick and not self.done.done():
            self.publish_tick(retransmit=True)
        self._checked = self.tick


class _Noise(Node):
    def __init__(self, serialized=True, **kw):
        super().__init__('sensor_noise', **kw)
        self.serialized = serialized
        self.pub = self.create_publisher(AttitudeState, MEASURED_STATE, PUBLISH_QOS)
        if serialized:
            self.out = StateSample.blank()
            self.create_subscription(AttitudeState, TRUE_STATE, lambda data: self._on_state(decode_state(data)),
                                     STREAM_QOS, raw=True)
        else:
            self.out = AttitudeState()
            self.create_subscription(AttitudeState, TRUE_STATE, self._on_state, STREAM_QOS)

    def _on_state(self, msg):
        self.out.header = msg.header
        self.out.tick = msg.tick
        self.pub.publish(encode_state(self.out) if self.serialized else self.out)


class _Reference(Node):
    """On each /clock at time t: the references of the ticks in [t, t + ahead ticks) not published yet."""

    def __init__(self, rate, ahead=1, serialized=True, **kw):
        super().__init__('reference_generator', **kw)
        self.serialized = serialized
        self.period_ns = timeutil.period_ns(rate)
        self.ahead = ahead
        self.next_ns = 0
        self.published = 0
        self.out = AttitudeReference()
        self.pub = self.create_publisher(AttitudeReference, REFERENCE, PUBLISH_QOS)
        self.create_subscription(ClockMsg, CLOCK, self._on_clock, CLOCK_QOS)

    def _on_clock(self, msg):
        ns = timeutil.from_msg(msg.clock)
        if ns < self.next_ns:           # a retransmitted tick: its reference again
            self._publish(ns)
            self.published += 1
            return
        for k in range(self.ahead):
            self._publish(ns + k * self.period_ns)
        self.published += self.ahead
        self.next_ns = ns + self.ahead * self.period_ns

    def _publish(self, ns):
        if self.serialized:
            self.pub.publish(reference_bytes('', ns, _ZEROS9))
        else:
            timeutil.set_stamp(self.out.header.stamp, ns)
            self.pub.publish(self.out)


class _Controller(Node):
    def __init__(self, serialized=True, **kw):
        super().__init__('rise_controller', **kw)
        self.serialized = serialized
        self.state = RiseControllerState()
        self.measurement = None
        self.references = set()     # stamps (ns) of the references received and not yet answered
        self.command_pub = self.create_publisher(ServoCommand, SERVO_COMMAND, PUBLISH_QOS)
        self.state_pub = self.create_publisher(RiseControllerState, CONTROLLER_STATE, PUBLISH_QOS)
        if serialized:
            self.command = CommandSample.blank()
            self.create_subscription(AttitudeState, MEASURED_STATE,
                                     lambda data: self._on_measurement(decode_state(data)), STREAM_QOS, raw=True)
            self.create_subscription(AttitudeReference, REFERENCE,
                                     lambda data: self._on_reference(decode_reference(data)), STREAM_QOS, raw=True)
        else:
            self.command = ServoCommand()
            self.create_subscription(AttitudeState, MEASURED_STATE, self._on_measurement, STREAM_QOS)
            self.create_subscription(AttitudeReference, REFERENCE, self._on_reference, STREAM_QOS)

    def _on_measurement(self, msg):
        self.measurement = msg
        self._try()

    def _on_reference(self, msg):
        self.references.add(timeutil.from_msg(msg.header.stamp))
        self._try()

    def _try(self):
        meas = self.measurement
        if meas is None:
            return
        stamp = meas.header.stamp
        ns = timeutil.from_msg(stamp)
        if ns not in self.references:
            return
        self.references.discard(ns)
        self.measurement = None
        if self.serialized:
            self.command.header.stamp = self.command.measurement_stamp = stamp
            self.command.measurement_tick = meas.tick
            self.command_pub.publish(encode_command(self.command))
            if self.state_pub.get_subscription_count():
                self.state_pub.publish(controller_state_bytes('', ns, meas.tick, 0, _STATE_ZEROS))
            return
        self.command.header.stamp = stamp
        self.command.measurement_stamp = stamp
        self.command.measurement_tick = meas.tick
        self.command_pub.publish(self.command)
        if self.state_pub.get_subscription_count():
            self.state.header.stamp = stamp
            self.state.tick = meas.tick
            self.state_pub.publish(self.state)


class _Recorder(Node):
    """The in-process recorder's subscriptions (heli_bags.recorder), counting only."""

    def __init__(self, **kw):
        super().__init__('heli_recorder', **kw)
        self.count = 0
        self.by_topic = {}
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        for msg_type, topic in ((AttitudeState, TRUE_STATE), (AttitudeState, MEASURED_STATE),
                                (AttitudeReference, REFERENCE), (ServoCommand, SERVO_COMMAND),
                                (RiseControllerState, CONTROLLER_STATE), (ClockMsg, CLOCK),
                                (ParameterEvent, '/parameter_events'), (DiagnosticArray, '/diagnostics')):
            self.create_subscription(msg_type, topic, lambda data, t=topic: self._on_message(t), qos, raw=True)

    def _on_message(self, topic):
        self.count += 1
        self.by_topic[topic] = self.by_topic.get(topic, 0) + 1


def wait_for_matches(executor, publishers, timeout):
    """Spin until every (publisher, n) has at least n matched subscriptions; False on timeout."""
    deadline = time.monotonic() + timeout
    while any(pub.get_subscription_count() < n for pub, n in publishers):
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def run_floor(ticks, graph='sim_time', recorder=False, executor='events', rate=500.0, domain_id=None,
              warmup=200, wall_timeout=120.0, transport='serialized'):
    """Run the floor graph for `ticks` lockstep ticks; {'ticks', 'ticks_per_s', 'wall_s', 'completed'}.

    ticks_per_s is the steady rate (SteadyRate, from tick `warmup`); wall_s the whole loop from tick 0.
    """
    if graph not in GRAPHS:
        raise ValueError(f"graph: expected one of {', '.join(GRAPHS)}, got {graph!r}")
    if transport not in TRANSPORTS:
        raise ValueError(f"transport: expected one of {', '.join(TRANSPORTS)}, got {transport!r}")
    serialized = transport == 'serialized'
    middleware_defaults()
    context = Context()
    if domain_id is None:
        domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    rclpy.init(context=context, domain_id=domain_id)
    peers = {'context': context, 'parameter_overrides': [Parameter('use_sim_time', value=GRAPHS[graph])],
             'serialized': serialized}
    nodes = []
    clock_ticks = LEAN_CLOCK_TICKS if graph == 'lean' else 1
    try:
        plant = _Plant(rate, ticks, clock_ticks, serialized, context=context)
        noise, reference, controller = _Noise(**peers), _Reference(rate, clock_ticks, **peers), _Controller(**peers)
        nodes = [plant, noise, reference, controller]
        if recorder:
            nodes.append(_Recorder(context=context))
        ex = make_executor(executor, context)
        for node in nodes:
            ex.add_node(node)
        extra = 1 if recorder else 0
        clock_subscribers = 1 + (3 if GRAPHS[graph] else 0) + extra
        matched = wait_for_matches(ex, [(plant.clock_pub, clock_subscribers), (plant.state_pub, 1 + extra),
                                        (noise.pub, 1 + extra), (reference.pub, 1 + extra),
                                        (controller.command_pub, 1 + extra), (controller.state_pub, extra)], 10.0)
        steady = SteadyRate(min(warmup, ticks // 2))
        plant.tick_listeners.append(steady)
        started = time.perf_counter()
        plant.publish_tick()
        ex.spin_until_future_complete(plant.done, timeout_sec=wall_timeout)
        wall = time.perf_counter() - started
        result = {'ticks': plant.tick, 'ticks_per_s': steady.ticks_per_s(),
                  'ticks_per_cpu_s': steady.ticks_per_cpu_s(), 'wall_s': wall,
                  'completed': plant.done.done(), 'matched': matched,
                  'clock_subscriptions': plant.clock_pub.get_subscription_count()}
        if recorder:
            # The answer to the last tick is still on its way: let it arrive before counting.
            # state, measurement, command and controller state per tick, besides /clock and references
            # (counted as they are published: the generator may not have answered the last /clock yet)
            deadline = time.monotonic() + 2.0
            while (nodes[-1].count < 4 * (plant.tick + 1) + plant.clocks + reference.published
                   and time.monotonic() < deadline):
                ex.spin_once(timeout_sec=0.01)
            result['recorded'] = nodes[-1].count
            result['recorded_by_topic'] = dict(nodes[-1].by_topic)
        ex.shutdown()
        return result
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
