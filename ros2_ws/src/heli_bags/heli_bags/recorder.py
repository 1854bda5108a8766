"""heli_record: records the heli stack into a rosbag2 bag (MCAP storage, Jazzy's format version 9).

Subscribes with raw=True (the CDR bytes go to the bag untouched) to the stack's topics (names from
heli_runtime.topics, relative: a namespace or remap applies), the poses (heli_runtime.pose_publisher), /clock,
/parameter_events and /diagnostics (whenever a publisher offers it). A topic's connection is added to the bag
at its first message, with the QoS profiles its publishers offer and its type description hash. Bag writing:
heli_bags.

Parameters: output (bag folder; default bags/heli_<date>_<time>), topics (names or 'default'),
stamp_source (system: receive time, rosbag2's default; clock: the newest recorded /clock, the
deterministic choice in lockstep), chunk_size / max_chunk_age (bound what a SIGKILL can lose), scenario
(name or YAML path: stored in custom_data with its seeds), custom_data (JSON object of extra entries).

    heli_record [-o BAG] [--topics T ...] [--scenario paper] [--stamp-source clock] [--ros-args ...]

Ctrl-C or SIGTERM closes the bag cleanly (pending messages drained, MCAP summary, metadata.yaml); the
process is heli_runtime.node_main.run_node's, as every node's.
A write that fails (a full disk) stops the recording, not the process it runs in: one ERROR line names
the bag, the error and what was kept, the bag is closed at its last complete chunk, and the stack (in
heli_run: the run, its metrics and figures) goes on without it (`failure` holds the error).
"""

import argparse
import sys
import time
from datetime import datetime

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from heli_runtime.params import NodeParameters, declared
from heli_runtime.pose_publisher import POSE, REFERENCE_POSE
from heli_runtime.topics import CLOCK, MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE

import heli_bags as bag_io
from heli_bags.metadata import recorder_custom_data
from heli_bags.start_hold import HOLD_LIMIT_S, TrueStateHold

# The data streams, subscribed with the stack's stream_reliability (every law's internals topic: only the
# flown law's carries messages, and a bag holds the topics that did).
STREAM_TOPICS = (TRUE_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, *bag_io.LAW_STATE_TOPIC_TYPES)
DEFAULT_TOPICS = [*STREAM_TOPICS, CLOCK, POSE, REFERENCE_POSE, bag_io.PARAMETER_EVENTS, bag_io.DIAGNOSTICS]
# Topics subscribed only once a publisher shows up (its QoS decides ours); the others at once.
OPTIONAL_TOPICS = (bag_io.DIAGNOSTICS,)
# Subscription depth: the recorder must never lose a sample while the loop runs ahead of it. A lockstep
# stack flies several times faster than real time, and a recorder of its own process may still be
# setting up when tick 0 goes out (its first subscription is what the plant's start gate counts) or fall
# behind on a loaded machine: 10000 samples is 20 s of a 500 Hz stream, a few seconds of a fast lockstep
# run (1000 lost the first ticks of a run, or some in its middle, with two lockstep vehicles and their
# recorders on two cores). The middleware holds them, a few hundred bytes each.
RECORD_DEPTH = 10000

# The recorder's parameters, all fixed at start-up: config/parameters/heli_recorder.yaml.
PARAMETERS = declared('heli_bags', 'heli_recorder')


def _subscription_qos(reliable=True, transient_local=False):
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE)


def _message_class(msgtype):
    import importlib
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


class _Topic:
    __slots__ = ('name', 'msgtype', 'subscription', 'connection', 'count')

    def __init__(self, name, msgtype):
        self.name, self.msgtype = name, msgtype
        self.subscription = None
        self.connection = None
        self.count = 0


class RecorderNode(Node):
    """custom_data: dict of extra custom_data entries (in-process use, e.g. run.py)."""

    def __init__(self, custom_data=None, **kwargs):
        super().__init__('heli_recorder', **kwargs)
        self.params = NodeParameters(self, PARAMETERS)
        p = self.params.values()
        self.clock_stamps = p['stamp_source'] == 'clock'
        self.max_chunk_age = p['max_chunk_age']
        custom = recorder_custom_data(p, custom_data)
        output = p['output'] or f"bags/heli_{datetime.now().strftime('%Y%m%d_%H%M%S')}"
        self.writer = bag_io.BagWriter(output, custom_data=custom, chunk_size=p['chunk_size'])
        self.path = self.writer.path
        self.closed = False
        self.failure = None          # bag_io.BagWriteFailed once writing failed
        self._clock_ns = 0
        self._clock_topic = self.resolve_topic_name(CLOCK)
        self.topics = {}
        self._pending = []           # topics waiting for a publisher (optional or of unknown type)
        self._timer_ticks = 0
        self._type_warned = set()
        self._held = None            # (true_state entry, reliable, TrueStateHold): parameter true_state_last
        names = DEFAULT_TOPICS if list(p['topics']) == ['default'] else list(p['topics'])
        for name in names:
            resolved = self.resolve_topic_name(name)
            if resolved in self.topics:
                continue
            msgtype = bag_io.KNOWN_TOPIC_TYPES.get(name) or bag_io.KNOWN_TOPIC_TYPES.get(resolved)
            entry = _Topic(resolved, msgtype)
            self.topics[resolved] = entry
            if msgtype is None or name in OPTIONAL_TOPICS:
                self._pending.append(entry)
            else:
                stream = name in STREAM_TOPICS
                reliable = not stream or p['stream_reliability'] == 'reliable'
                if name == TRUE_STATE and p['true_state_last']:
                    streams = {self.resolve_topic_name(t) for t in names if t in STREAM_TOPICS and t != TRUE_STATE}
                    laws = {self.resolve_topic_name(t) for t in bag_io.LAW_STATE_TOPIC_TYPES}
                    self._held = (entry, reliable, TrueStateHold(streams, laws, time.monotonic()))
                else:
                    self._subscribe(entry, reliable=reliable)
            if name == bag_io.PARAMETER_EVENTS:
                # In the bag from the start, with its publishers' QoS: a run that changes no parameter
                # after the recorder joined has no event, and the bag still says the topic was recorded.
                self._open_connection(entry)
        self._discover()
        self.create_timer(0.1, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # A closure, not the bound method: rclpy holds methods weakly, and a recorder nobody else keeps
        # must still close its bag when its context shuts down.
        self.context.on_shutdown(lambda: self.close())
        self.get_logger().info(f'recording {len(self.topics)} topics into {self.path} '
                               f'(stamps: {p["stamp_source"]}, chunks of {p["chunk_size"]} bytes)')

    # ----- set-up -----

    def _subscribe(self, entry, reliable, transient_local=False):
        entry.subscription = self.create_subscription(
            _message_class(entry.msgtype), entry.name, lambda data, e=entry: self._on_message(e, data),
            _subscription_qos(reliable, transient_local), raw=True)

    def _discover(self):
        """Subscribe the pending topics that have publishers now, with QoS compatible with all of them."""
        if not self._pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for entry in list(self._pending):
            types = graph.get(entry.name)
            if not types:
                continue
            if entry.msgtype is None:
                if len(types) != 1:
                    self.get_logger().warn(f'{entry.name}: several types {types}; not recorded',
                                           once=True)
                    continue
                entry.msgtype = types[0]
            elif entry.msgtype not in types:
                self.get_logger().warn(f'{entry.name}: published as {types}, expected {entry.msgtype}; '
                                       'not recorded', once=True)
                continue
            infos = self.get_publishers_info_by_topic(entry.name)
            if not infos:
                continue
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            try:
                bag_io.ensure_type(entry.msgtype)
                self._subscribe(entry, reliable, latched)
            except Exception as exc:
                self.get_logger().error(f'{entry.name}: cannot record {entry.msgtype}: {exc}')
            self._pending.remove(entry)

    def _release_true_state(self):
        """Subscribe the held true_state once the hold ends (heli_bags.start_hold)."""
        if self._held is None:
            return
        matched = {n: e.subscription is not None and e.subscription.get_publisher_count() > 0
                   for n, e in self.topics.items()}
        missing = self._held[2].release(matched, time.monotonic())
        if missing is None:
            return
        if missing:
            self.get_logger().warn(f'true_state subscribed after {HOLD_LIMIT_S:g} s without a publisher of '
                                   f'{", ".join(missing)}')
        entry, reliable, _ = self._held
        self._held = None
        self._subscribe(entry, reliable=reliable)

    def _writing_failed(self, exc):
        """A bag write failed: the writer has closed the bag at its last complete chunk. Stop recording
        (the subscriptions stay, their callbacks return at once) and say so once."""
        self.failure = exc
        self.closed = True
        self.get_logger().error(str(exc))

    def _on_timer(self):
        if self.closed:
            return
        try:
            self.writer.close_chunk_if_older(self.max_chunk_age)
        except bag_io.BagWriteFailed as exc:
            self._writing_failed(exc)
            return
        self._discover()                    # every 0.1 s while a topic waits for its publisher
        self._release_true_state()
        self._timer_ticks += 1
        if self._timer_ticks % 10 == 0:
            self._check_types()

    def _check_types(self):
        """Warn (once per topic) when a subscribed topic is published with another type: DDS does not
        match such a publisher, so none of its messages can be recorded."""
        graph = dict(self.get_topic_names_and_types())
        for entry in self.topics.values():
            if entry.subscription is None or entry.name in self._type_warned:
                continue
            others = [t for t in graph.get(entry.name, ()) if t != entry.msgtype]
            if others:
                self._type_warned.add(entry.name)
                self.get_logger().warn(f'{entry.name} is published as {", ".join(others)}, not {entry.msgtype}: '
                                       'those publishers are not recorded')

    # ----- recording -----

    def _open_connection(self, entry):
        offered = [bag_io.qos_from_rclpy(i.qos_profile) for i in self.get_publishers_info_by_topic(entry.name)]
        for info in self.get_publishers_info_by_topic(entry.name):
            published = str(info.topic_type_hash)
            if published.startswith('RIHS01_') and published != bag_io.type_hash(entry.msgtype):
                self.get_logger().warn(f'{entry.name}: publisher {info.node_name} offers type hash {published}, '
                                       f'this build has {bag_io.type_hash(entry.msgtype)}', once=True)
        entry.connection = self.writer.add_connection(entry.name, entry.msgtype, offered)
        return entry.connection

    def _on_message(self, entry, data):
        if self.closed:
            return
        if entry.name == self._clock_topic:
            self._clock_ns = bag_io.clock_stamp_ns(data)
        stamp = self._clock_ns if self.clock_stamps else time.time_ns()
        try:
            self.writer.write(entry.connection or self._open_connection(entry), stamp, data)
        except bag_io.BagWriteFailed as exc:
            self._writing_failed(exc)
            return
        entry.count += 1

    def counts(self):
        """Messages recorded per topic."""
        return {name: e.count for name, e in self.topics.items() if e.count}

    def _drain(self):
        """Write what the subscriptions received but no callback has handled yet: the node's ready callbacks
        run on an executor of its own until none is ready (the node leaves the executor it was on: it is
        closing, and the other nodes of that executor are not spun here). Nothing is drained once the
        context is shut down (no wait set can be made then)."""
        try:
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(self)
        except Exception:
            return
        try:
            for _ in range(100 * RECORD_DEPTH):
                try:
                    handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
                except TimeoutException:
                    break
                handler()
                handler.result()
        except Exception as exc:
            self.get_logger().warn(f'draining the subscriptions at close: {type(exc).__name__}: {exc}')
        finally:
            executor.shutdown(timeout_sec=0.0)

    def close(self):
        """Drain, then close the bag (MCAP summary and footer, final metadata.yaml). Idempotent."""
        if self.closed:
            return
        try:
            self._drain()
        finally:
            if not self.closed:
                self.closed = True
                try:
                    self.writer.close()
                except bag_io.BagWriteFailed as exc:
                    self._writing_failed(exc)

    def finish(self):
        """The recorder's own clean-up (heli_runtime.node_main runs it before the node's destruction): the bag
        closed."""
        self.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


class BagRecording:
    """The recorder as an extra node of the one-process harness (heli_run): records `path` (replacing an
    earlier bag there) with the scenario, its seeds, the git revision and the timing as custom_data."""

    def __init__(self, path, scenario, timing, chunk_size=PARAMETERS['chunk_size'].default,
                 stream_reliability=PARAMETERS['stream_reliability'].default):
        import shutil
        from pathlib import Path
        self.path = Path(path)
        if self.path.exists():
            own = self.path.is_dir() and all(f.name in ('metadata.yaml', bag_io.RESERVE_NAME) or
                                              f.suffix == '.mcap' or f.name.endswith('.yaml.tmp')
                                              for f in self.path.iterdir())
            if not own:
                raise ValueError(f'{self.path}: exists and is not a bag of an earlier run; not replacing it')
            shutil.rmtree(self.path)
        self.custom_data = bag_io.scenario_custom_data(scenario, timing)
        self.timing = timing
        self.chunk_size = chunk_size
        self.stream_reliability = stream_reliability
        self.node = None

    def extra_nodes(self):
        return [self._make]

    def _make(self, context):
        overrides = [Parameter('output', value=str(self.path)), Parameter('chunk_size', value=self.chunk_size),
                     Parameter('stamp_source', value='clock' if self.timing == 'lockstep' else 'system'),
                     Parameter('stream_reliability', value=self.stream_reliability)]
        self.node = RecorderNode(custom_data=self.custom_data, context=context, parameter_overrides=overrides)
        return self.node

    def close(self):
        if self.node is not None:
            self.node.close()

    def counts(self):
        return self.node.counts() if self.node is not None else {}

    @property
    def failure(self):
        return self.node.failure if self.node is not None else None

    def summary(self):
        if self.failure is not None:
            return f'error: {self.failure}'
        counts = self.counts()
        return f'bag: {self.path}/ ({sum(counts.values())} messages on {len(counts)} topics)'


def _parse_cli(argv):
    parser = argparse.ArgumentParser(prog='heli_record', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('-o', '--output', help='bag folder to create (parameter output)')
    parser.add_argument('--topics', nargs='+', help='topics to record (parameter topics)')
    parser.add_argument('--scenario', help='scenario stored in custom_data (parameter scenario)')
    parser.add_argument('--timing', choices=('lockstep', 'realtime'), help='parameter timing')
    parser.add_argument('--stamp-source', choices=('system', 'clock'), help='parameter stamp_source')
    parser.add_argument('--chunk-size', type=int, help='parameter chunk_size, bytes')
    return parser, parser.parse_args(argv)


def main(args=None):
    """heli_record: the recorder spun by heli_runtime.node_main.run_node (its executor, stop signals,
    stall watchdog) until SIGINT or SIGTERM; destroying the node closes the bag. Exit status 1 if a
    write failed, 2 for a bad parameter or output."""
    from heli_runtime.node_main import run_node

    argv = sys.argv if args is None else args
    _, opts = _parse_cli(rclpy.utilities.remove_ros_args(argv)[1:])
    overrides = []
    for name, value in (('output', opts.output), ('topics', opts.topics), ('scenario', opts.scenario),
                        ('timing', opts.timing), ('stamp_source', opts.stamp_source),
                        ('chunk_size', opts.chunk_size)):
        if value is not None:
            overrides.append(Parameter(name, value=value))
    made = []

    def make():
        made.append(RecorderNode(parameter_overrides=overrides))
        return made[-1]
    status = run_node(make, 'heli_record', argv)
    if status != 0 or not made:
        return status
    node = made[-1]
    if node.failure is not None:
        print(f'error: {node.failure}', file=sys.stderr)
        return 1
    counts = node.counts()
    print(f'heli_record: {node.path}: {sum(counts.values())} messages ('
          + ', '.join(f'{t} {n}' for t, n in sorted(counts.items())) + ')', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
