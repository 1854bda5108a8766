"""The live server's per-message work, without ROS and without the server: serialized stack messages in,
channel payloads out to a sink (heli_viz.channels says what each channel carries).

`LiveStreams(sink, rate, law_states)` takes each stream's serialized messages (`on_state`, `on_reference`,
`on_command`, `on_law_state`, `on_pose`, `on_passthrough`) and calls `sink.log(topic, payload bytes,
log_time_ns)` for what is due (JSON written by heli_viz.json_text); `sink.wants(topic)` says whether
anyone listens on a channel (the work of one that nobody does is skipped; the decimation's choice of
samples is the same either way). A sample that does not decode is counted in `refused` (by topic) and
dropped: a viewer never stops the stack.
"""

from collections import Counter, OrderedDict

from heli_runtime.wire import WireFormatError, serialized_stamp_ns

from heli_viz.channels import (
    COMMAND_TYPE,
    POSE,
    REFERENCE,
    REFERENCE_POSE,
    REFERENCE_TYPE,
    SERVO_COMMAND,
    SIGNATURE_OMITTED,
    STATE_TYPE,
    TRACKING_ERROR,
    TRUE_STATE,
    Decimator,
    decode_pose,
    period_ns,
)
from heli_viz.json_text import MessageText, PoseText, tracking_error_text

# References kept (by stamp) to pair with a state of the same stamp for e1: 0.1 s at 500 Hz, far more than
# the order of deliveries in one executor ever separates them.
REFERENCES_KEPT = 50


class LiveStreams:
    def __init__(self, sink, rate, law_states):
        self.sink = sink
        self.law_states = dict(law_states)
        period = period_ns(rate)
        self._due = {topic: Decimator(period).due for topic in (TRUE_STATE, REFERENCE, SERVO_COMMAND, POSE,
                                                                REFERENCE_POSE, *self.law_states)}
        self._texts = {TRUE_STATE: MessageText(STATE_TYPE, SIGNATURE_OMITTED),
                       REFERENCE: MessageText(REFERENCE_TYPE, SIGNATURE_OMITTED),
                       SERVO_COMMAND: MessageText(COMMAND_TYPE, SIGNATURE_OMITTED),
                       **{topic: MessageText(type_name) for topic, type_name in self.law_states.items()}}
        self._poses = {POSE: PoseText(), REFERENCE_POSE: PoseText()}
        self.clock_ns = None                 # the newest stamp of a stream sample seen
        self._references = OrderedDict()     # stamp ns -> serialized reference, the newest REFERENCES_KEPT
        self._waiting = None                 # (stamp ns, header text, eta) of a sent state without its reference
        self.sent = Counter()
        self.refused = Counter()

    # ----- the sink ---------------------------------------------------------------------------------------

    def _log(self, topic, payload, log_time_ns):
        self.sink.log(topic, payload, log_time_ns)
        self.sent[topic] += 1

    def _send_message(self, topic, data):
        """`data` (a stream message of `topic`) as its channel's JSON; its (header text, values), or None
        (counted) when it does not decode."""
        text = self._texts[topic]
        read = self._decoded(topic, text.read, data)
        if read is None:
            return None
        header_text = text.header_text(*read)
        self._log(topic, text.text(header_text, read[1]), read[1][0] * 1_000_000_000 + read[1][1])
        return header_text, read[1]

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
        if stamp is None or not self._due[TRUE_STATE](stamp):
            return
        send_state, send_error = self.sink.wants(TRUE_STATE), self.sink.wants(TRACKING_ERROR)
        if not (send_state or send_error):
            return
        text = self._texts[TRUE_STATE]
        if send_state:
            sent = self._send_message(TRUE_STATE, data)
        else:
            read = self._decoded(TRUE_STATE, text.read, data)
            sent = None if read is None else (text.header_text(*read), read[1])
        if sent is None or not send_error:
            return
        eta = sent[1][text.index['eta']:text.index['eta'] + 3]
        reference = self._references.get(stamp)
        if reference is None:
            self._waiting = (stamp, sent[0], eta)
        else:
            self._send_error(stamp, sent[0], eta, reference)

    def on_reference(self, data):
        stamp = self._stamp(REFERENCE, data, REFERENCE_TYPE)
        if stamp is None:
            return
        if self.sink.wants(TRACKING_ERROR):           # kept only to pair with a state for e1
            self._references[stamp] = data
            self._references.move_to_end(stamp)
            while len(self._references) > REFERENCES_KEPT:
                self._references.popitem(last=False)
        if self._waiting is not None and stamp >= self._waiting[0]:
            # Its own reference, or (a later one: none of its stamp will come, as when the two run on
            # timers of their own in real time) the newest reference before it.
            waiting, self._waiting = self._waiting, None
            paired = data if stamp == waiting[0] else max(
                ((t, d) for t, d in self._references.items() if t <= waiting[0]),
                default=(None, None), key=lambda item: item[0])[1]
            if paired is not None:
                self._send_error(*waiting, paired)
        if self._due[REFERENCE](stamp) and self.sink.wants(REFERENCE):
            self._send_message(REFERENCE, data)

    def _send_error(self, stamp, header_text, eta, reference):
        text = self._texts[REFERENCE]
        read = self._decoded(REFERENCE, text.read, reference)
        if read is not None:
            eta_r = read[1][text.index['eta_r']:text.index['eta_r'] + 3]
            self._log(TRACKING_ERROR, tracking_error_text(header_text, eta, eta_r), stamp)

    def on_command(self, data):
        stamp = self._stamp(SERVO_COMMAND, data, COMMAND_TYPE)
        if stamp is not None and self._due[SERVO_COMMAND](stamp) and self.sink.wants(SERVO_COMMAND):
            self._send_message(SERVO_COMMAND, data)

    def on_law_state(self, topic, data):
        stamp = self._stamp(topic, data, self.law_states[topic])
        if stamp is not None and self._due[topic](stamp) and self.sink.wants(topic):
            self._send_message(topic, data)

    def on_pose(self, topic, data):
        """A geometry_msgs/PoseStamped of `topic` (pose or reference_pose), sent as foxglove.PoseInFrame
        (thinned to the rate as well, when it is below the publishers' pose_rate)."""
        stamp = self._stamp(topic, data, 'geometry_msgs/msg/PoseStamped')
        if stamp is None or not self._due[topic](stamp) or not self.sink.wants(topic):
            return
        pose = self._decoded(topic, decode_pose, data)
        if pose is not None:
            self._log(topic, self._poses[topic].text(*pose), pose[0])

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
