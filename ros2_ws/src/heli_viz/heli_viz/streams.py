"""The live server's per-message work, without ROS and without the server: serialized stack messages in,
channel payloads out to a sink (heli_viz.channels says what each channel carries).

`LiveStreams(sink, rate, law_states, max_wall_rate)` takes each stream's serialized messages (`on_state`,
`on_reference`, `on_command`, `on_law_state`, `on_pose`, `on_passthrough`) and calls `sink.log(topic, payload bytes,
log_time_ns)` for what is due: the stack's own bytes, and e1 as JSON (heli_viz.json_text); `sink.wants(topic)`
says whether anyone listens on a channel (the work of one that nobody does is skipped; the decimation's
choice of samples is the same either way). A sample without a readable stamp, or a state or reference
that does not decode when e1 needs it, is counted in `refused` (by topic) and dropped: a viewer never stops
the stack.
"""

from collections import Counter, OrderedDict

from heli_runtime.wire import WireFormatError, serialized_stamp_ns

from heli_viz.channels import (
    COMMAND_TYPE,
    POSE,
    POSE_TYPE,
    REFERENCE,
    REFERENCE_POSE,
    REFERENCE_TYPE,
    SERVO_COMMAND,
    STATE_TYPE,
    TRACKING_ERROR,
    TRUE_STATE,
    Decimator,
    WallGate,
    period_ns,
)
from heli_viz.json_text import MessageText, tracking_error_text

# References kept (by stamp) to pair with a state of the same stamp for e1: 0.1 s at 500 Hz, far more than
# the order of deliveries in one executor ever separates them.
REFERENCES_KEPT = 50


class LiveStreams:
    def __init__(self, sink, rate, law_states, max_wall_rate=0.0, clock=None):
        self.sink = sink
        self.law_states = dict(law_states)
        period = period_ns(rate)
        # One gate for every stream: a period goes out on all of them or on none (heli_viz.channels).
        gate = WallGate(max_wall_rate, clock)
        self._decimators = {topic: Decimator(period, gate) for topic in (TRUE_STATE, REFERENCE, SERVO_COMMAND, POSE,
                                                                   REFERENCE_POSE, *self.law_states)}
        self._texts = {TRUE_STATE: MessageText(STATE_TYPE), REFERENCE: MessageText(REFERENCE_TYPE)}  # for e1
        self.clock_ns = None                 # the newest stamp of a stream sample seen
        # stamp ns -> serialized reference, of the stamps a state could be sent at (the newest REFERENCES_KEPT)
        self._references = OrderedDict()
        self._last_reference = (None, None)  # (stamp ns, serialized) of the newest reference
        self._waiting = None                 # (stamp ns, header text, eta) of a sent state without its reference
        self.sent = Counter()
        self.refused = Counter()

    # ----- the sink ---------------------------------------------------------------------------------------

    def _log(self, topic, payload, log_time_ns):
        self.sink.log(topic, payload, log_time_ns)
        self.sent[topic] += 1

    def _pass(self, topic, data, stamp):
        """`data` (a stream message of `topic` stamped `stamp`) as it is."""
        self._log(topic, bytes(data), stamp)

    def _stamp(self, topic, data, type_name):
        """The sample's stamp, the clock moved to it; None (counted) when `data` has none."""
        try:
            stamp = serialized_stamp_ns(data, type_name)
        except WireFormatError:
            self.refused[topic] += 1
            return None
        if self.clock_ns is None or stamp > self.clock_ns:
            self.clock_ns = stamp
        return stamp

    def _decoded(self, topic, decode, *args):
        try:
            return decode(*args)
        except WireFormatError:
            self.refused[topic] += 1
            return None

    # ----- the streams ------------------------------------------------------------------------------------

    def on_state(self, data):
        stamp = self._stamp(TRUE_STATE, data, STATE_TYPE)
        if stamp is None or not self._decimators[TRUE_STATE].due(stamp):
            return
        if self.sink.wants(TRUE_STATE):
            self._pass(TRUE_STATE, data, stamp)
        if not self.sink.wants(TRACKING_ERROR):
            return
        text = self._texts[TRUE_STATE]
        read = self._decoded(TRUE_STATE, text.read, data)
        if read is None:
            return
        header_text, values = text.header_text(*read), read[1]
        eta = values[text.index['eta']:text.index['eta'] + 3]
        reference = self._references.get(stamp)
        if reference is None:
            self._waiting = (stamp, header_text, eta)
        else:
            self._send_error(stamp, header_text, eta, reference)

    def on_reference(self, data):
        stamp = self._stamp(REFERENCE, data, REFERENCE_TYPE)
        if stamp is None:
            return
        # Kept only to pair with a state for e1, and only where a state of its stamp would be sent: a state
        # that came before it waits for it instead.
        if self.sink.wants(TRACKING_ERROR) and self._decimators[TRUE_STATE].would_take(stamp):
            self._references[stamp] = data
            self._references.move_to_end(stamp)
            while len(self._references) > REFERENCES_KEPT:
                self._references.popitem(last=False)
        if self._waiting is not None and stamp >= self._waiting[0]:
            # Its own reference, or (a later one: none of its stamp will come, as when the two run on
            # timers of their own in real time) the newest reference before it, the one before this.
            waiting, self._waiting = self._waiting, None
            before_stamp, before = self._last_reference
            paired = data if stamp == waiting[0] else (
                before if before_stamp is not None and before_stamp <= waiting[0] else None)
            if paired is not None:
                self._send_error(*waiting, paired)
        self._last_reference = (stamp, data)
        if self._decimators[REFERENCE].due(stamp) and self.sink.wants(REFERENCE):
            self._pass(REFERENCE, data, stamp)

    def _send_error(self, stamp, header_text, eta, reference):
        text = self._texts[REFERENCE]
        read = self._decoded(REFERENCE, text.read, reference)
        if read is not None:
            eta_r = read[1][text.index['eta_r']:text.index['eta_r'] + 3]
            self._log(TRACKING_ERROR, tracking_error_text(header_text, eta, eta_r), stamp)

    def _pass_if_due(self, topic, data, type_name):
        """`data` as it is, when its stamp opens a period due on `topic` and someone listens there."""
        stamp = self._stamp(topic, data, type_name)
        if stamp is not None and self._decimators[topic].due(stamp) and self.sink.wants(topic):
            self._pass(topic, data, stamp)

    def on_command(self, data):
        self._pass_if_due(SERVO_COMMAND, data, COMMAND_TYPE)

    def on_law_state(self, topic, data):
        self._pass_if_due(topic, data, self.law_states[topic])

    def on_pose(self, topic, data):
        """A geometry_msgs/PoseStamped of `topic` (pose or reference_pose), as it is (thinned to the rate as
        well, when it is below the publishers' pose_rate)."""
        self._pass_if_due(topic, data, POSE_TYPE)

    def on_passthrough(self, topic, data):
        """A message sent as its CDR bytes (diagnostics, parameter events), at the newest stream stamp (its
        own stamp before any stream sample)."""
        if not self.sink.wants(topic):
            return
        log_time = self.clock_ns
        if log_time is None:
            try:
                log_time = serialized_stamp_ns(data, topic)
            except WireFormatError:
                log_time = 0
        self._log(topic, bytes(data), log_time)
