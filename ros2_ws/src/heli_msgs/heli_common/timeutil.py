"""Time as integer nanoseconds: lockstep peers match ticks by exact stamp equality, which floats cannot
guarantee (k / 500 Hz is not exact in binary, k * 2_000_000 ns is)."""

from builtin_interfaces.msg import Time

NS_PER_S = 1_000_000_000


def period_ns(rate_hz):
    return int(round(NS_PER_S / rate_hz))


def to_msg(ns):
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def from_msg(stamp):
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def to_seconds(ns):
    return ns / NS_PER_S
