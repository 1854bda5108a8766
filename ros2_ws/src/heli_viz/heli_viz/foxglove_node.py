"""heli_foxglove: a Foxglove WebSocket server (foxglove-sdk) serving the stack's streams live, by default at
ws://127.0.0.1:8765 (parameters host and port; this machine only unless told otherwise).

A thin node: raw subscriptions to the stack's streams, the poses, /diagnostics and /parameter_events, whose
bytes go to heli_viz.streams (what each channel carries: heli_viz.channels); in the one-process run the
streams and poses come from the stack's publishers in process instead (heli_viz.in_process). The server
runs in the SDK's own threads (heli_viz.server). A port in use is refused at start-up with one line
naming host and port. Parameters: config/parameters/heli_foxglove.yaml.

    heli_foxglove [--ros-args -p port:=8766 -p rate:=100.0 -p wait_for_client:=30.0]
"""

import sys
import time

import foxglove
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

import heli_msgs.msg
from heli_control.laws.registry import LAWS
from heli_runtime.node_main import run_node
from heli_runtime.params import NodeParameters, declared

from heli_viz import channels as ch
from heli_viz.in_process import AfterTheCommand, attach
from heli_viz.server import Sink, Subscribed, make_channels, start_server
from heli_viz.streams import LiveStreams

PARAMETERS = declared('heli_viz', 'heli_foxglove')
DEPTH = 100        # per stream: the loop never waits for this node (keep-last), and it never falls that far behind
FLUSH_PERIOD_S = 0.05   # wall time between bursts to the server: what a viewer sees late
SETTLE_S = 0.5     # after a client's first subscription, time for its others (wait_for_client)
STOP_GRACE_S = 0.2  # for the SDK's sender to send a last burst before the server stops (it drops what is queued)


class FoxgloveServerNode(Node):
    """`in_process`: the one-process run's server (heli_viz.live), whose streams and poses come from the
    stack's publications in the same process (attach_stack; heli_viz.in_process) instead of subscriptions."""

    def __init__(self, in_process=False, **kwargs):
        super().__init__('heli_foxglove', **kwargs)
        self.params = NodeParameters(self, PARAMETERS)
        p = self.params.values()
        law_states = {law.state_topic: law.state_type for law in LAWS.values()}
        self.foxglove_context = foxglove.Context()
        self._listener = Subscribed()
        # Every channel exists before the server does: a client that connects at once (as a viewer started
        # with the stack does) is advertised all of them in its first message, none racing its handshake
        # (seen once: a client that never got /true_state while every other stream came).
        self.channels = make_channels(ch.channel_specs(law_states), self.foxglove_context, self.resolve_topic_name)
        self.server = start_server(p['host'], p['port'], self.foxglove_context, self._listener)
        self.url = f"ws://{p['host']}:{self.server.port}"
        self._sink = Sink(self.channels)
        self.streams = s = LiveStreams(self._sink, p['rate'], law_states, p['max_wall_rate'])
        # In process, the server's work on the samples published before the controller's step waits for
        # its command (heli_viz.in_process.AfterTheCommand); the flush and the passthrough topics first
        # run what waits, so that every message is handled in the order it came.
        self.after_command = AfterTheCommand() if in_process else None
        then = self.after_command.first_drained if in_process else (lambda handler: handler)
        # Out of process, a timer flushes every FLUSH_PERIOD_S. In process the flush follows the controller's
        # command once FLUSH_PERIOD_S has passed (off the state-to-command path); the timer then flushes only
        # when no command came for two periods (a stopped loop, the run's end).
        self._flushed_at = time.monotonic()
        flush = then(self._flush_if_stale) if in_process else self._sink.flush
        self.create_timer(FLUSH_PERIOD_S, flush, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # The stack's streams and poses: (topic, message class, handler of the serialized message, QoS).
        reliability = ReliabilityPolicy.RELIABLE if p['stream_reliability'] == 'reliable' \
            else ReliabilityPolicy.BEST_EFFORT
        stream_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=reliability,
                                durability=DurabilityPolicy.VOLATILE)
        # Best effort matches any writer; in one process nothing is lost anyway.
        other_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                               reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        self.stack_streams = [(ch.TRUE_STATE, heli_msgs.msg.AttitudeState, s.on_state, stream_qos),
                              (ch.REFERENCE, heli_msgs.msg.AttitudeReference, s.on_reference, stream_qos),
                              (ch.SERVO_COMMAND, heli_msgs.msg.ServoCommand, s.on_command, stream_qos)]
        self.stack_streams += [(topic, getattr(heli_msgs.msg, type_name.rsplit('/', 1)[1]),
                                lambda data, t=topic: s.on_law_state(t, data), stream_qos)
                               for topic, type_name in law_states.items()]
        self.stack_streams += [(topic, PoseStamped, lambda data, t=topic: s.on_pose(t, data), other_qos)
                               for topic in (ch.POSE, ch.REFERENCE_POSE)]
        subscribe = [] if in_process else list(self.stack_streams)
        subscribe += [(topic, kind, then(lambda data, t=topic: s.on_passthrough(t, data)), other_qos)
                      for topic, kind in ((ch.DIAGNOSTICS, DiagnosticArray), (ch.PARAMETER_EVENTS, ParameterEvent))]
        for topic, kind, callback, qos in subscribe:
            self.create_subscription(kind, topic, callback, qos, raw=True)
        self.get_logger().info(f'serving {len(self.channels)} channels to Foxglove on {self.url} '
                               f"(streams at {p['rate']:g} Hz, at most {p['max_wall_rate']:g} a wall second"
                               f"{', in process' if in_process else ''})")
        if p['wait_for_client'] > 0:
            self.wait_for_client(p['wait_for_client'])

    def attach_stack(self, stack):
        """The one-process harness's call once its four nodes exist: take their streams in process."""
        resolve = self.resolve_topic_name
        handlers = self.after_command.arrange(
            {resolve(topic): handler for topic, _, handler, _ in self.stack_streams},
            resolve(ch.SERVO_COMMAND), {resolve(topic) for topic in self.streams.law_states},
            after_command=self._flush_if_due)
        return attach(stack, handlers)

    def _flush_if_due(self, period=FLUSH_PERIOD_S):
        now = time.monotonic()
        if now - self._flushed_at >= period:
            self._flushed_at = now
            self._sink.flush()

    def _flush_if_stale(self):
        self._flush_if_due(2.0 * FLUSH_PERIOD_S)

    def wait_for_client(self, timeout):
        """Block until a client has subscribed (and SETTLE_S more) or `timeout` s; whether one did."""
        self.get_logger().info(f'waiting up to {timeout:g} s for a Foxglove client on {self.url}')
        if not self._listener.first.wait(timeout):
            self.get_logger().warn(f'no Foxglove client within {timeout:g} s; going on without one')
            return False
        time.sleep(SETTLE_S)
        return True

    def finish(self):
        """The server's own clean-up (heli_runtime.node_main runs it before the node's destruction): what is
        queued sent, the server stopped. Idempotent."""
        server, self.server = getattr(self, 'server', None), None
        if server is not None:
            if self.after_command is not None:
                self.after_command.drain()
            if self._sink.flush():
                time.sleep(STOP_GRACE_S)
            server.stop()

    def destroy_node(self):
        self.finish()
        return super().destroy_node()


def main(args=None):
    return run_node(FoxgloveServerNode, 'heli_foxglove', args)


if __name__ == '__main__':
    sys.exit(main())
