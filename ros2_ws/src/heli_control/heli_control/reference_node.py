"""reference_generator: publishes eta_r, eta_r_dot, eta_r_ddot at a fixed rate (thin shell over
heli_control.reference).

realtime: a timer at `rate` publishes every tick of a fixed grid that came due (a late timer call
catches up, heli_runtime.schedule), stamped with the tick's grid time; t counts from the first tick (so
the sine starts at zero whatever the clock's epoch). lockstep: acts on every /clock tick that is a
multiple of its period, with t = the clock time, stamped exactly with that tick: the controller matches
reference and measurement by stamp. With `lockstep_lookahead_ticks` n > 1 a /clock at time t also
publishes the ticks of its grid up to t + n periods not yet published, so that a plant publishing /clock
every n ticks (`lockstep_clock_ticks`) finds each tick's reference in place; a reference is a function
of time alone, so publishing it ahead changes no value. The reference of every n-th tick of the grid also
goes out as reference_pose at `pose_rate` (heli_runtime.attitude_pose.TickDecimator decides which). Every
reference is signed with the key of `command_key_file` as link `link_id` (heli_runtime.signing).
"""

import math
import sys

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from heli_msgs.msg import AttitudeReference
from heli_runtime import timeutil
from heli_runtime.attitude_pose import TickDecimator, decimation
from heli_runtime.diagnostics import OK, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.params import NodeParameters, declared
from heli_runtime.pose_publisher import REFERENCE_POSE, PosePublisher
from heli_runtime.schedule import TickSchedule
from heli_runtime.stream_auth import REFERENCE_TYPE, describe_signer, writer_signer
from heli_runtime.timeutil import NodeClock
from heli_runtime.topics import CLOCK, CLOCK_QOS, REFERENCE, stream_qos
from heli_runtime.topics import STREAM_QOS_OVERRIDES as QOS_OVERRIDES
from heli_runtime.wire import reference_bytes

from heli_control.reference import reference_from_parameters

PARAMETERS = declared('heli_control', 'reference_generator')   # config/parameters/reference_generator.yaml


class ReferenceGeneratorNode(Node):
    def __init__(self, **kwargs):
        super().__init__('reference_generator', **kwargs)
        self.params = NodeParameters(self, PARAMETERS)
        p = self.params.values()
        self.reference = reference_from_parameters(p)
        self.period_ns = timeutil.period_ns(p['rate'])
        self._node_clock = NodeClock(self)
        # Published serialized (heli_runtime.wire: a fraction of the cost of rclpy's message objects).
        self.frame_id = ''
        self.signer = writer_signer(p, REFERENCE_TYPE)
        self.pub = self.create_publisher(AttitudeReference, REFERENCE, stream_qos(p['stream_reliability'])[0],
                                         qos_overriding_options=QOS_OVERRIDES)
        self.published = 0
        self.poses = PosePublisher(self, REFERENCE_POSE, p['pose_frame_id']) if p['pose_rate'] > 0 else None
        self.pose_ticks = TickDecimator(decimation(p['rate'], p['pose_rate']))
        self.monitor = CycleMonitor(p['rate'])
        # lockstep: stamped with the newest /clock it answered (its own clock may stay on system time).
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics,
                                                stamp_ns=lambda: self._last_ns if self.lockstep else None)
        # realtime: catch up at most 50 ms (at 500 Hz) of late ticks; a longer stall is skipped
        self.schedule = TickSchedule(self.period_ns, max(1, math.ceil(0.05 * p['rate'])))
        self._last_ns = None
        self._ahead_ns = None               # lockstep: the first grid time not published yet
        self.lookahead_ns = p['lockstep_lookahead_ticks'] * self.period_ns
        self._clock_received_ns = None
        self.refused_clock = 0
        self._warnings = ThrottledWarnings(self.get_logger())
        self.lockstep = p['timing_mode'] == 'lockstep'
        if p['timing_mode'] == 'lockstep':
            self.create_subscription(ClockMsg, CLOCK, self._on_clock, CLOCK_QOS)
        else:
            self._timer = self.create_timer(1.0 / p['rate'], self._on_timer)
        self.get_logger().info(f"{p['timing_mode']}: {self.reference.describe()} at {p['rate']:g} Hz")

    def _publish(self, stamp_ns, t, tick):
        started = self.monitor.begin()
        eta_r, eta_r_dot, eta_r_ddot, _ = self.reference.evaluate(t)
        row = np.concatenate((eta_r, eta_r_dot, eta_r_ddot)).tolist()
        self.pub.publish(reference_bytes(self.frame_id, int(stamp_ns), row, self.signer))
        if self.pose_ticks.due(tick):
            self.poses.publish(int(stamp_ns), row)    # row[:3]: eta_r
        self.published += 1
        self.monitor.end(started)

    def _publish_many(self, stamps_ns):
        """The samples of several grid times (lockstep lookahead), evaluated in one call (evaluate_many
        gives each time's evaluate values, bit for bit) and published in order."""
        started = self.monitor.begin()
        eta_r, eta_r_dot, eta_r_ddot, _ = self.reference.evaluate_many(np.array(stamps_ns) / timeutil.NS_PER_S)
        rows = np.hstack((eta_r, eta_r_dot, eta_r_ddot)).tolist()
        publish, frame_id, period, due = self.pub.publish, self.frame_id, self.period_ns, self.pose_ticks.due
        for row, stamp_ns in zip(rows, stamps_ns):
            publish(reference_bytes(frame_id, stamp_ns, row, self.signer))
            if due(stamp_ns // period):
                self.poses.publish(stamp_ns, row)
        self.published += len(stamps_ns)
        self.monitor.end(started, len(stamps_ns))

    def _diagnostics(self, elapsed):
        values = self.monitor.report(elapsed)
        values['published (total)'] = self.published
        if self.lockstep:
            received = self._clock_received_ns
            values['age of newest input /clock (s)'] = ('never' if received is None else
                                                        (self.get_clock().now().nanoseconds - received) * 1e-9)
        else:
            values['age of newest input (s)'] = 'no input: timer-driven'
            values['overruns (backlog skipped)'] = self.schedule.overruns
        values['refused inputs: /clock backwards'] = self.refused_clock
        describe_signer(self.signer, values, 'reference')
        return OK, 'publishing' if self.published else 'waiting for the first tick', values

    def _on_clock(self, msg):
        ns = timeutil.from_msg(msg.clock)
        if self._last_ns is not None and ns < self._last_ns:
            self.refused_clock += 1   # time going backwards: not a tick of this run
            self._warnings.warn('clock_backwards', f'refused a /clock of {ns} ns, before the newest '
                                f'{self._last_ns} ns ({self.refused_clock} so far)')
            return
        repeated = ns == self._last_ns
        self._last_ns = ns
        self._clock_received_ns = self._node_clock.now_ns()
        # The grid times of the window [ns, ns + (n - 1) periods] (n = 1: the tick of ns, if on the grid)
        # not published yet. A repeated /clock (the plant's retransmit: its tick went unanswered) gets the
        # whole window again, since the controller may have missed it (n > 1: the controller refuses those
        # it has passed already as out of order, and counts them).
        period = self.period_ns
        first = -(-ns // period) * period
        end = ns + self.lookahead_ns - period + 1
        if not repeated and self._ahead_ns is not None:
            first = max(first, self._ahead_ns)
        stamps = range(first, end, period)
        if len(stamps) > 1:
            self._publish_many(stamps)
        elif stamps:
            self._publish(first, timeutil.to_seconds(first), first // period)
        self._ahead_ns = max(self._ahead_ns or 0, first, -(-end // period) * period)

    def _on_timer(self):
        now = self._node_clock.now_ns()
        if not self.schedule.started:
            # The grid on the timer's own phase (TickSchedule.start_on_timer): each later call publishes
            # the tick of its scheduled time. Started from this call's clock reading, the grid would carry
            # its lateness, and every more punctual call would find no tick due and the next one two.
            until = self._timer.time_until_next_call()
            self.schedule.start_on_timer(now + (until or 0), 0)
        for tick in self.schedule.due(now):
            self._publish(self.schedule.stamp_ns(tick), timeutil.to_seconds(tick * self.period_ns), tick)


def main(args=None):
    return run_node(ReferenceGeneratorNode, 'reference_generator', args)


if __name__ == '__main__':
    sys.exit(main())
