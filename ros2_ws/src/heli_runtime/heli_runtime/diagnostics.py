"""`/diagnostics` (diagnostic_msgs/DiagnosticArray) from every heli node, once a second.

Each node keeps a `CycleMonitor` for its periodic work (achieved rate, compute time per cycle, deadline
misses) and reports, besides, the age of its newest input and its counts of refused inputs. The
publication period runs on the node's clock, so under sim time it is once per simulated second.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)
TOPIC = '/diagnostics'


class CycleMonitor:
    """Statistics of one periodic activity between two diagnostics reports."""

    def __init__(self, nominal_rate):
        self.nominal_period = 1.0 / nominal_rate if nominal_rate else None
        self.total_cycles = 0
        self.total_deadline_misses = 0
        self._reset_window()

    def _reset_window(self):
        self.cycles = 0
        self.compute_sum = 0.0
        self.compute_max = 0.0
        self.window_start = time.monotonic()

    def begin(self):
        return time.perf_counter()

    def end(self, started, cycles=1):
        """Close one cycle that began at `started` (perf_counter), or `cycles` done together (each then
        takes its share of the time); a cycle longer than the nominal period is a deadline miss: the
        next one cannot start on time."""
        dt = time.perf_counter() - started
        self.cycles += cycles
        self.total_cycles += cycles
        self.compute_sum += dt
        if cycles != 1:
            dt /= cycles
        if dt > self.compute_max:
            self.compute_max = dt
        if self.nominal_period is not None and dt > self.nominal_period:
            self.total_deadline_misses += cycles

    def report(self, elapsed=None):
        """Key/values for this window (achieved rate over `elapsed` seconds, by default wall time)."""
        elapsed = time.monotonic() - self.window_start if elapsed is None else elapsed
        values = {
            'achieved rate (Hz)': self.cycles / elapsed if elapsed > 0 else 0.0,
            'nominal rate (Hz)': 1.0 / self.nominal_period if self.nominal_period else 0.0,
            'compute time mean (ms)': 1e3 * self.compute_sum / self.cycles if self.cycles else 0.0,
            'compute time max (ms)': 1e3 * self.compute_max,
            'deadline misses (total)': self.total_deadline_misses,
            'cycles (total)': self.total_cycles,
        }
        self._reset_window()
        return values


class ThrottledWarnings:
    """At most one warning per kind and period. rclpy's throttle_duration_sec looks up the caller's
    source line on every call (about 0.5 ms): under a flood of bad input that alone starves a 500 Hz
    node, so the nodes count every refusal and throttle the log line here instead."""

    def __init__(self, logger, period=1.0):
        self.logger = logger
        self.period = period
        self._last = {}

    def warn(self, kind, text):
        now = time.monotonic()
        if now - self._last.get(kind, -math.inf) >= self.period:
            self._last[kind] = now
            self.logger.warn(text)


class DiagnosticsPublisher:
    """Publishes one DiagnosticStatus per call of `status_fn(elapsed)` -> (level, message, {key: value}),
    `elapsed` being the node-clock seconds since the previous report (sim seconds under sim time).

    The array is stamped with the node's ROS clock, or with `stamp_ns()` when given and not None: in
    lockstep the plant owns /clock, so its time is the simulated time it publishes, and its peers, whose
    clocks stay on system time, take theirs from the stamps of the messages they answer."""

    def __init__(self, node, status_fn, period=1.0, hardware_id='heli', stamp_ns=None):
        self.node = node
        self.status_fn = status_fn
        self.stamp_ns = stamp_ns
        self.hardware_id = hardware_id
        # The node's full name without the leading '/': `plant_simulator` in the root namespace,
        # `veh1/plant_simulator` under veh1, so that the vehicles sharing /diagnostics tell apart.
        self.name = node.get_fully_qualified_name().lstrip('/')
        self.publisher = node.create_publisher(DiagnosticArray, TOPIC, 10)
        self.timer = node.create_timer(period, self.publish)
        self.last = None
        self._last_ns = node.get_clock().now().nanoseconds

    def publish(self):
        now_ns = self.node.get_clock().now().nanoseconds
        elapsed = (now_ns - self._last_ns) * 1e-9
        self._last_ns = now_ns
        level, message, values = self.status_fn(elapsed if elapsed > 0 else None)
        status = DiagnosticStatus(level=level, name=self.name, message=message,
                                  hardware_id=self.hardware_id,
                                  values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        ns = None if self.stamp_ns is None else self.stamp_ns()
        if ns is None:
            array.header.stamp = self.node.get_clock().now().to_msg()
        else:
            array.header.stamp.sec, array.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)
        self.publisher.publish(array)
        self.last = (level, message, values)
        return status


def _text(v):
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)
