"""Time as integer nanoseconds: lockstep peers match ticks by exact stamp equality, which floats cannot
guarantee (k / 500 Hz is not exact in binary, k * 2_000_000 ns is).

The per-tick helpers avoid Python objects the loop does not need: `set_stamp` fills an existing
builtin_interfaces/Time in place (a new Time message costs several microseconds), and `NodeClock` reads
a node's clock as integer nanoseconds without building an rclpy Time for each reading.
"""

import time

from builtin_interfaces.msg import Time

NS_PER_S = 1_000_000_000


def period_ns(rate_hz):
    return int(round(NS_PER_S / rate_hz))


def to_msg(ns):
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def set_stamp(stamp, ns):
    """Write `ns` into the builtin_interfaces/Time `stamp` in place; returns it."""
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)
    return stamp


def from_msg(stamp):
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def to_seconds(ns):
    return ns / NS_PER_S


class NodeClock:
    """`now_ns()`: the node's clock (`node.get_clock()`, ROS time) in integer nanoseconds, use_sim_time
    honoured.

    With use_sim_time true the reading goes through rclpy (the time of the newest /clock); otherwise ROS
    time is system time, and the reading is Python's time.time_ns() (the CLOCK_REALTIME that rclpy reads
    too): the same value without an rclpy Time object and a lock per call, which matters at several
    readings per tick in lockstep. The use_sim_time flag is followed through a post-set parameter
    callback, as rclpy's time source follows it."""

    def __init__(self, node):
        self.clock = node.get_clock()
        self.sim_time = bool(node.get_parameter('use_sim_time').value)
        node.add_post_set_parameters_callback(self._on_set)

    def _on_set(self, params):
        for param in params:
            if param.name == 'use_sim_time' and isinstance(param.value, bool):
                self.sim_time = param.value

    def now_ns(self):
        return self.clock.now().nanoseconds if self.sim_time else time.time_ns()
