"""A foreign publisher of bad inputs for the fault-injection flood test (moved here from
heli_bringup/test/test_fault_injection.py; imported only by tests)."""

import math
import time

from rclpy.node import Node

from heli_msgs.msg import AttitudeReference, AttitudeState
from heli_runtime import timeutil, wire
from heli_runtime.topics import MEASURED_STATE, REFERENCE, STREAM_QOS

NS = timeutil.NS_PER_S


class Flooder:
    """A foreign publisher in the probe's context: `rate` a second of measured_state with a NaN (tick `tick`)
    and as many references stamped 10 s in the past, as CDR bytes (heli_runtime.wire) of one sample each,
    restamped for each. A timer at `rate` publishes what is due by the clock, so that a late timer call
    does not lower the rate."""

    def __init__(self, probe, rate, tick):
        self.rate = rate
        self.node = Node('foreign_flooder', context=probe.context)
        self.meas_pub = self.node.create_publisher(AttitudeState, MEASURED_STATE, STREAM_QOS)
        self.ref_pub = self.node.create_publisher(AttitudeReference, REFERENCE, STREAM_QOS)
        self.nan = wire.StateSample.blank()
        self.nan.eta, self.nan.tick = (0.0, math.nan, 0.0), tick
        self.old_values = (0.5, 0.5, 0.5) + (0.0,) * 6       # eta_r, eta_r_dot, eta_r_ddot
        self.sent_nan = self.sent_old = 0
        self.timer = None
        self.started = None
        probe.executor.add_node(self.node)

    def start(self):
        self.started = time.monotonic()
        self.timer = self.node.create_timer(1.0 / self.rate, self._publish)

    def stop(self):
        # What is due by the clock up to now goes out first: a timer call the probe's process was held off
        # from (0.4 s in one CI run) would otherwise leave the flood short of its rate at its end.
        self._publish()
        self.node.destroy_timer(self.timer)

    def _publish(self):
        due = int((time.monotonic() - self.started) * self.rate) + 1 - self.sent_nan
        for _ in range(due):
            now = time.time_ns()
            timeutil.set_stamp(self.nan.header.stamp, now)
            self.meas_pub.publish(wire.encode_state(self.nan))
            self.sent_nan += 1
            self.ref_pub.publish(wire.reference_bytes('', now - 10 * NS, self.old_values))
            self.sent_old += 1
