"""The fault-injection tests' probe: a node in a Context of its own on the test's DDS domain that subscribes
the stack's outputs (servo_command, rise_state, true_state, measured_state, the reference, /diagnostics)
and stores compact tuples, with the CDR helpers it reads the busiest streams with (heli_runtime.wire).

Moved here from heli_bringup/test/test_fault_injection.py; imported only by tests. The probe is a test's
observer: its own waiting for a CPU is never evidence for a failure of the stack (heli_testing.
host_starvation).
"""

import collections
import math
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
from heli_runtime import timeutil, wire
from heli_runtime.topics import CONTROLLER_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE

NS = timeutil.NS_PER_S


def now_ns():
    return time.time_ns()


# recv: receive time, system clock ns (the clock the realtime nodes stamp with); stamp: header stamp.
Command = collections.namedtuple('Command', 'recv stamp mode delta measurement_tick')
RiseState = collections.namedtuple('RiseState', 'recv stamp tick t0 e1 integral pi')
State = collections.namedtuple('State', 'recv stamp tick status eta finite eta_dot')
Report = collections.namedtuple('Report', 'recv stamp name level message values')


def parse_state(data):
    """(stamp ns, eta, eta_dot, tick, status) of a serialized heli_msgs/AttitudeState (eta, eta_dot: tuples)."""
    s = wire.decode_state(data)
    return timeutil.from_msg(s.header.stamp), tuple(s.eta.tolist()), tuple(s.eta_dot.tolist()), s.tick, s.status


def parse_command(data):
    """(stamp ns, (delta_lon, delta_lat, delta_ped), measurement_tick, mode) of a serialized heli_msgs/ServoCommand."""
    c = wire.decode_command(data)
    return timeutil.from_msg(c.header.stamp), (c.delta_lon, c.delta_lat, c.delta_ped), c.measurement_tick, c.mode


class Probe:
    """Subscribes the stack's outputs in a Context of its own (EventsExecutor) and stores compact tuples.
    The busiest streams are taken as CDR bytes and read with heli_runtime.wire's decoders (2-4 us a message
    against 24 us for rclpy's deserialisation): the probe shares two cores with the stack it measures.
    Windows are taken on header stamps, not on receive times: a starved probe lags, stamps do not."""

    def __init__(self, domain_id):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('fault_probe', context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.commands, self.rise_states, self.true_states, self.measured = [], [], [], []
        self.references = []            # (stamp ns, eta_r) of the reference generator's stream, in stamp order
        self.reports = []
        self.neutral_count = 0          # O(1) state for the predicates of spin_until
        self.crash = None
        self.node.create_subscription(ServoCommand, SERVO_COMMAND, self._on_command, qos, raw=True)
        self.node.create_subscription(RiseControllerState, CONTROLLER_STATE, self._on_rise_state, qos)
        self.node.create_subscription(AttitudeState, TRUE_STATE, self._on_state(self.true_states), qos, raw=True)
        self.node.create_subscription(AttitudeState, MEASURED_STATE, self._on_state(self.measured), qos, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, qos)
        self.node.create_subscription(AttitudeReference, REFERENCE, self._on_reference, qos, raw=True)
        from rclpy.experimental import EventsExecutor
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.closed = False
        self.started_ns = now_ns()
        self.sampler = None             # called at every spin (FaultStack: the StarvationWatch's sample_due)

    def _on_reference(self, data):
        # Only a stamp newer than the newest kept: a foreign publisher's old-stamped references (the
        # flood test) are not the reference the controller tracks.
        stamp = wire.serialized_stamp_ns(data)
        if not self.references or stamp > self.references[-1][0]:
            self.references.append((stamp, tuple(wire.decode_reference(data).eta_r.tolist())))

    def true_e1(self, start_ns, end_ns):
        """(n, 3) array of e1 = eta_r - eta, rad, for the true states stamped in [start, end): the truth
        against the reference interpolated at the true state's stamp (linearly, from samples a tick apart)."""
        ref_t = np.array([t for t, _ in self.references], dtype=np.int64)
        ref_v = np.array([v for _, v in self.references])
        states = [s for s in self.true_states if start_ns <= s.stamp < end_ns and len(ref_t)
                  and ref_t[0] <= s.stamp <= ref_t[-1]]
        assert states, (f'no true state with a reference around it in the {(end_ns - start_ns) / NS:.2f} s window '
                        f'({len(self.true_states)} true states, {len(ref_t)} references in all)')
        t = np.array([s.stamp for s in states], dtype=np.int64) - ref_t[0]
        eta_r = np.column_stack([np.interp(t, ref_t - ref_t[0], ref_v[:, i]) for i in range(3)])
        return eta_r - np.array([s.eta for s in states])

    def _on_command(self, data):
        stamp, delta, tick, mode = parse_command(data)
        if mode == ServoCommand.MODE_NEUTRAL:
            self.neutral_count += 1
        self.commands.append(Command(now_ns(), stamp, mode, delta, tick))

    def _on_rise_state(self, m):
        self.rise_states.append(RiseState(now_ns(), timeutil.from_msg(m.header.stamp), m.tick,
                                          timeutil.from_msg(m.t0), tuple(m.e1), tuple(m.integral_e2),
                                          tuple(m.pi)))

    def _on_state(self, store):
        def on_message(data):
            stamp, eta, eta_dot, tick, status = parse_state(data)
            state = State(now_ns(), stamp, tick, status, eta, all(map(math.isfinite, eta + eta_dot)), eta_dot)
            store.append(state)
            if status == AttitudeState.STATUS_CRASHED and self.crash is None and store is self.true_states:
                self.crash = state
        return on_message

    def _on_diagnostics(self, m):
        for s in m.status:
            self.reports.append(Report(now_ns(), timeutil.from_msg(m.header.stamp), s.name,
                                       s.level, s.message, {kv.key: kv.value for kv in s.values}))

    def _spin_once(self):
        self.executor.spin_once(timeout_sec=0.005)
        if self.sampler is not None:
            self.sampler()

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._spin_once()

    def spin_until(self, predicate, timeout, check_every=0.01):
        """Spin until `predicate()` holds (checked every `check_every` s, not per message: the probe must
        keep up with the stack) or `timeout` s have passed; returns the predicate's last value."""
        deadline = time.monotonic() + timeout
        next_check = 0.0
        while True:
            now = time.monotonic()
            if now >= next_check:
                if predicate():
                    return True
                next_check = now + check_every
            if now >= deadline:
                return predicate()
            self._spin_once()

    def spin_past(self, stamp_ns, timeout=10.0):
        """Spin until the probe holds every true state stamped before `stamp_ns` (or the plant crashed)."""
        return self.spin_until(lambda: self.crash is not None or (
            self.true_states and self.true_states[-1].stamp >= stamp_ns), timeout)

    def diagnostics(self, name, since=None):
        return [r for r in self.reports if r.name == name and (since is None or r.stamp >= since)]

    def crashed(self):
        return self.crash is not None

    def writers(self, topic):
        """The publishers the probe's graph holds on `topic` (relative to the stack's namespace): one
        'node (gid)' text each, for a failure message that names who wrote."""
        name = self.node.resolve_topic_name(topic)
        return [f'{info.node_namespace.rstrip("/")}/{info.node_name} ({bytes(info.endpoint_gid).hex()[:32]})'
                for info in self.node.get_publishers_info_by_topic(name)]

    def stream_gaps(self, start_ns, end_ns):
        """What the probe saw of the controller's inputs and the plant's output stamped in [start, end): per
        stream, its first and last stamp (ms from `start_ns`), its largest gap between consecutive stamps
        and between their arrivals here, and the messages it holds then. A gap in stamps is a publisher
        that stopped; a gap in arrivals only, a delivery that stopped (the probe's, or the controller's too)."""
        streams = (('true_state', [(s.stamp, s.recv) for s in self.true_states]),
                   ('measured_state', [(s.stamp, s.recv) for s in self.measured]),
                   ('reference', [(stamp, None) for stamp, _ in self.references]))
        parts = []
        for name, samples in streams:
            window = sorted(p for p in samples if start_ns <= p[0] < end_ns)
            if len(window) < 2:
                parts.append(f'{name} {len(window)} messages')
                continue
            stamp_gap = max(b[0] - a[0] for a, b in zip(window, window[1:])) / NS
            first_ms, last_ms = ((window[i][0] - start_ns) / NS * 1e3 for i in (0, -1))
            text = (f'{name} {len(window)} messages stamped {first_ms:.0f} to {last_ms:.0f} ms in, largest gap '
                    f'{stamp_gap * 1e3:.0f} ms in stamps')
            if window[0][1] is not None:
                received = sorted(p[1] for p in window)
                text += f', {max(b - a for a, b in zip(received, received[1:])) / NS * 1e3:.0f} ms in arrivals'
            parts.append(text)
        return '; '.join(parts)

    def lag(self):
        """Largest delay, s, from a true state's stamp to its reception by the probe."""
        return max((s.recv - s.stamp) / NS for s in self.true_states) if self.true_states else 0.0

    def close(self):
        if not self.closed:
            self.closed = True
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)
