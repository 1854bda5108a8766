"""heli_replay: publishes a rosbag2 bag's topics with their recorded timing.

Messages go out as their recorded CDR bytes (no re-serialisation), on publishers with the recorded
topics' offered reliability and durability, at log time / rate after the start. Options: a rate factor,
a start offset into the bag, a topic selection, looping, and /clock for sim-time listeners (the
recorded /clock messages, or, for a bag without /clock, a clock at each message's log time).
/clock and /parameter_events are not published unless asked for (--clock, or named in --topics).

    heli_replay out/run/bag --rate 2.0 --start 10 --topics /true_state /reference --clock --loop

Ctrl-C stops. Remaps and a namespace apply through --ros-args.
"""

import argparse
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from heli_bags.errors import BagError
from heli_bags.msgtypes import PARAMETER_EVENTS
from heli_bags.reader import open_bag

NOT_BY_DEFAULT = ('/clock', PARAMETER_EVENTS)
PUBLISH_DEPTH = 100


def _message_class(msgtype):
    import importlib
    package, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise BagError(f'message type {msgtype}: no Python message class installed') from None


def _publisher_qos(info):
    from rosbags.interfaces import QosDurability, QosReliability
    offered = info.offered_qos
    reliable = not offered or all(q.reliability != QosReliability.BEST_EFFORT for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PUBLISH_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def normalise_topic(name):
    return name if name.startswith('/') else '/' + name


class ReplayNode(Node):
    """Publishers for the selected topics of an opened bag; `play()` publishes them on schedule."""

    def __init__(self, bag, topics=None, rate=1.0, start=0.0, loop=False, clock=False, **kwargs):
        super().__init__('heli_replay', **kwargs)
        if not rate > 0:
            raise ValueError(f'--rate: must be > 0, got {rate!r}')
        if start < 0:
            raise ValueError(f'--start: must be >= 0 s, got {start!r}')
        self.bag, self.rate, self.loop, self.clock = bag, float(rate), loop, clock
        if topics:
            wanted = [normalise_topic(t) for t in topics]
            unknown = [t for t in wanted if t not in bag.topics]
            if unknown:
                raise BagError(f'{bag.path}: no topic {", ".join(unknown)} in the bag (it has '
                                      f'{", ".join(sorted(bag.topics))})')
        else:
            wanted = [t for t in sorted(bag.topics) if t not in NOT_BY_DEFAULT]
        self.selected = [t for t in wanted if bag.topics[t].count]
        self.recorded_clock = clock and '/clock' in bag.topics and bag.topics['/clock'].count > 0
        self.publishers_ = {}
        for topic in self.selected + (['/clock'] if self.recorded_clock and '/clock' not in wanted else []):
            info = bag.topics[topic]
            self.publishers_[topic] = self.create_publisher(_message_class(info.msgtype), topic,
                                                            _publisher_qos(info))
        self.clock_pub = None
        if clock and not self.recorded_clock:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        if not self.publishers_:
            raise BagError(f'{bag.path}: no message on the selected topics')
        self.bag_start, self.bag_end = bag.start_ns, bag.end_ns
        self.start_ns = self.bag_start + int(round(start * 1e9))
        if self.start_ns > self.bag_end:
            raise ValueError(f'--start {start:g} s: beyond the end of the bag '
                             f'({(self.bag_end - self.bag_start) / 1e9:.3f} s long)')
        self.published = {t: 0 for t in self.publishers_}
        self.max_lateness = 0.0
        self.loops = 0

    def wait_for_subscribers(self, timeout):
        """Wait until every publisher has a matched subscription, or timeout s; True if all matched."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.publishers_.values()):
                return True
            time.sleep(0.01)
        return False

    def play(self, should_stop=lambda: False):
        """Publish until the end (or forever with loop); returns the count published per topic."""
        while True:
            self._play_once(should_stop)
            self.loops += 1
            if not self.loop or should_stop() or not self.context.ok():
                return dict(self.published)

    def _play_once(self, should_stop):
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        wall0 = time.perf_counter()
        last_clock = None
        for topic, t_ns, data in self.bag.messages(topics=list(self.publishers_), start=self.start_ns):
            due = wall0 + (t_ns - self.start_ns) / 1e9 / self.rate
            while True:
                now = time.perf_counter()
                if now >= due:
                    break
                if should_stop() or not self.context.ok():
                    return
                time.sleep(min(due - now, 0.05))
            self.max_lateness = max(self.max_lateness, now - due)
            if self.clock_pub is not None and t_ns != last_clock:
                self.clock_pub.publish(Clock(clock=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)))
                last_clock = t_ns
            self.publishers_[topic].publish(data)
            self.published[topic] += 1
            if should_stop() or not self.context.ok():
                return


def build_parser():
    parser = argparse.ArgumentParser(prog='heli_replay', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='bag folder (with metadata.yaml) or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, help='speed factor (2.0: twice as fast)')
    parser.add_argument('--start', type=float, default=0.0, help='start this many seconds into the bag')
    parser.add_argument('--topics', nargs='+', help='topics to publish (default: all but /clock and '
                        '/parameter_events)')
    parser.add_argument('--loop', action='store_true', help='start again at the end, until Ctrl-C')
    parser.add_argument('--clock', action='store_true', help='publish /clock (the recorded one, or the log '
                        'time of each message for a bag without /clock)')
    parser.add_argument('--delay', type=float, default=0.5, help='wall seconds to wait for subscribers '
                        'to match before the first message (default 0.5)')
    parser.add_argument('--recover', action='store_true', help='read a bag whose recording was killed')
    return parser


def main(args=None):
    from heli_offline.run_outputs import fail
    from heli_runtime.node_main import middleware_defaults
    argv = sys.argv if args is None else args
    parser = build_parser()
    parser.error = lambda message: (parser.print_usage(sys.stderr), fail(message))
    opts = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    try:
        bag = open_bag(opts.bag, recover=opts.recover)
    except BagError as exc:
        fail(str(exc))
    if bag.note:
        print(f'warning: {bag.note}', file=sys.stderr)
    middleware_defaults()
    rclpy.init(args=argv)
    try:
        node = ReplayNode(bag, opts.topics, opts.rate, opts.start, opts.loop, opts.clock)
    except ValueError as exc:
        rclpy.try_shutdown()
        bag.close()
        fail(str(exc))
    node.wait_for_subscribers(max(0.0, opts.delay))
    counts = {}
    try:
        counts = node.play()
    except KeyboardInterrupt:
        counts = dict(node.published)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        bag.close()
    print(f'heli_replay: {sum(counts.values())} messages published ('
          + ', '.join(f'{t} {n}' for t, n in sorted(counts.items()))
          + f'); {node.loops} pass(es), at most {node.max_lateness * 1e3:.1f} ms behind schedule', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
