"""The loop's messages in their serialized (CDR) form, read and written without rclpy's message classes.

A subscription created with `raw=True` hands its callback the serialized bytes, and `Publisher.publish`
takes bytes as well. Between nodes of the stack this skips rclpy's conversion of every message into a
Python object of the generated class (a Header, two Time objects, numpy arrays, each field through a
checking setter) and back, which costs more than the message's transport: in one process a hand-off of
an AttitudeState costs about 75-90 us typed and 20-35 us serialized on this project's 2-core machine
(docs/benchmarks.md).

The bytes are those of the DDS wire: a 4-byte encapsulation header, then the fields in declaration order,
each aligned to its size (8 at most) from the end of that header. Both byte orders are read; XCDR2's
plain encoding (8-byte fields aligned to 4) is read too, so a sample from any conforming writer decodes.
What this module writes is little-endian XCDR1, what rmw_fastrtps writes, byte for byte except for the
padding, which is zero here (rmw leaves it unset).

Decoding gives small objects with the attribute names of the message classes (`sample.header.stamp.sec`,
`sample.eta`, ...), so code written against a message reads a sample the same way. Their float64[3]
fields are writable C-contiguous numpy float64 arrays (views of one array per sample), new for each
sample. A sample that cannot be a message of
the type (too short, an unknown encapsulation) raises WireFormatError, with the topic's type and the
reason. No ROS import.
"""

import struct

import numpy as np

_ENCAPSULATIONS = {   # encapsulation identifier (big-endian uint16) -> (struct byte order, largest alignment)
    0x0000: ('>', 8),   # CDR big-endian (XCDR1)
    0x0001: ('<', 8),   # CDR little-endian (XCDR1)
    0x0006: ('>', 4),   # PLAIN_CDR2 big-endian (XCDR2)
    0x0007: ('<', 4),   # PLAIN_CDR2 little-endian (XCDR2)
}
_HEADER = 4                   # encapsulation identifier and options
_NS_PER_S = 1_000_000_000
_LE_XCDR1 = b'\x00\x01\x00\x00'


class WireFormatError(ValueError):
    """A serialized sample that is not a message of the expected type; the text names type and reason."""


class Stamp:
    """builtin_interfaces/Time's fields."""

    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec=0, nanosec=0):
        self.sec = sec
        self.nanosec = nanosec


class Header:
    """std_msgs/Header's fields."""

    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp, frame_id):
        self.stamp = stamp
        self.frame_id = frame_id


class StateSample:
    """heli_msgs/AttitudeState's fields."""

    __slots__ = ('header', 'eta', 'eta_dot', 'tick', 'status')

    @classmethod
    def blank(cls, frame_id=''):
        """A state in `frame_id` with every other field zero (eta and eta_dot tuples): one for a writer to
        refill."""
        sample = cls()
        sample.header = Header(Stamp(), frame_id)
        sample.eta = sample.eta_dot = (0.0, 0.0, 0.0)
        sample.tick = sample.status = 0
        return sample


class ReferenceSample:
    """heli_msgs/AttitudeReference's fields."""

    __slots__ = ('header', 'eta_r', 'eta_r_dot', 'eta_r_ddot')


class CommandSample:
    """heli_msgs/ServoCommand's fields."""

    __slots__ = ('header', 'delta_lon', 'delta_lat', 'delta_ped', 'measurement_stamp', 'measurement_tick', 'mode',
                 'link_id', 'signature_timestamp', 'signature')

    @classmethod
    def blank(cls, frame_id='', mode=0):
        """A command of `mode` in `frame_id` with every other field zero: one for a writer to refill
        (its fields are plain attributes, cheaper to set than a message's checking setters)."""
        sample = cls()
        sample.header = Header(Stamp(), frame_id)
        sample.delta_lon = sample.delta_lat = sample.delta_ped = 0.0
        sample.measurement_stamp = Stamp()
        sample.measurement_tick = sample.link_id = sample.signature_timestamp = sample.signature = 0
        sample.mode = mode
        return sample


def _align(offset, size, largest):
    step = min(size, largest)
    return (offset + step - 1) // step * step


def _body_format(largest, frame_bytes, body):
    """The struct format (no byte order) of the fields after a header whose frame id takes `frame_bytes`
    (its NUL included), with the padding before each; and the offset where they end. Offsets count from
    the end of the encapsulation header; the header is sec, nanosec, the string's length and its bytes."""
    offset = 12 + frame_bytes
    fmt = []
    for code, count in body:
        size = struct.calcsize(code)
        aligned = _align(offset, size, largest)
        if aligned > offset:
            fmt.append(f'{aligned - offset}x')
        fmt.append(f'{count}{code}')
        offset = aligned + size * count
    return ''.join(fmt), _HEADER + offset


class _Codec:
    """Reads and writes one message type: a std_msgs/Header, then `body`, a list of (struct code, count)
    in declaration order. The structs are made once per byte order, alignment rule and frame id length
    (a stream's frame id seldom changes)."""

    def __init__(self, type_name, body):
        self.type_name = type_name
        self.body = body
        self._readers = {}
        self._writers = {}

    def fields(self, data):
        """(Header, values) of the serialized `data`: values is a flat tuple of sec, nanosec and then the
        body's values."""
        # A stream's samples share their encapsulation and frame id length: those 6 bytes pick the struct.
        reader = self._readers.get(data[0:2] + data[12:16])
        if reader is None:
            reader = self._reader(data)
        try:
            values = reader[0].unpack_from(data)
        except struct.error:
            raise WireFormatError(f'{self.type_name}: {len(data)} bytes, expected at least {reader[0].size} for a '
                                  f'frame_id of {reader[1] - 16} bytes') from None
        try:
            frame_id = data[16:reader[1]].decode('utf-8')
        except UnicodeDecodeError:
            raise WireFormatError(f'{self.type_name}: frame_id is not UTF-8: {bytes(data[16:reader[1]])!r}') from None
        return Header(Stamp(values[0], values[1]), frame_id), values

    def _reader(self, data):
        """The (struct, end of the frame id) that reads samples laid out as `data`, made and kept; or a
        WireFormatError naming what `data` lacks."""
        try:
            kind = (data[0] << 8) | data[1]
            order, largest = _ENCAPSULATIONS[kind]
        except IndexError:
            raise WireFormatError(f'{self.type_name}: {len(data)} bytes, shorter than the encapsulation '
                                  f'header') from None
        except KeyError:
            raise WireFormatError(f'{self.type_name}: unknown encapsulation 0x{kind:04x} (expected one of '
                                  f"{', '.join(f'0x{k:04x}' for k in _ENCAPSULATIONS)})") from None
        try:
            (length,) = struct.unpack_from(order + 'I', data, _HEADER + 8)
        except struct.error:
            raise WireFormatError(f'{self.type_name}: {len(data)} bytes, too short for a header') from None
        if length == 0 or length > len(data):
            raise WireFormatError(f'{self.type_name}: frame_id length {length} in {len(data)} bytes')
        body, _ = _body_format(largest, length, self.body)
        reader = (struct.Struct(f'{order}{_HEADER}xiI{4 + length}x{body}'), _HEADER + 11 + length)
        self._readers[bytes(data[0:2] + data[12:16])] = reader
        return reader

    def pack(self, frame_id, sec, nanosec, *values):
        """The little-endian XCDR1 bytes of a message with this header and the body's `values`."""
        writer = self._writers.get(frame_id)
        if writer is None:
            frame = frame_id.encode('utf-8') + b'\0'
            body, _ = _body_format(8, len(frame), self.body)
            writer = self._writers[frame_id] = (struct.Struct(f'<4siI{len(frame) + 4}s{body}'),
                                                struct.pack('<I', len(frame)) + frame)
        return writer[0].pack(_LE_XCDR1, sec, nanosec, writer[1], *values)


_STATE = _Codec('heli_msgs/msg/AttitudeState', [('d', 6), ('Q', 1), ('B', 1)])
_REFERENCE = _Codec('heli_msgs/msg/AttitudeReference', [('d', 9)])
_CONTROLLER_STATE = _Codec('heli_msgs/msg/RiseControllerState', [('Q', 1), ('i', 1), ('I', 1), ('d', 30)])
_COMMAND = _Codec('heli_msgs/msg/ServoCommand', [('d', 3), ('i', 1), ('I', 1), ('Q', 1), ('B', 2), ('Q', 2)])


def reader(decode, handler, refuse):
    """A raw subscription's callback: `handler(decode(data))`, or `refuse(text)` with the reason when
    `decode` refuses the sample (WireFormatError)."""
    def on_data(data):
        try:
            sample = decode(data)
        except WireFormatError as exc:
            refuse(str(exc))
            return
        handler(sample)
    return on_data


def decode_state(data):
    """A StateSample of the serialized AttitudeState `data`."""
    header, v = _STATE.fields(data)
    sample = StateSample()
    sample.header = header
    vectors = np.array(v[2:8])       # one array, two views: a new array costs more than a view
    sample.eta = vectors[0:3]
    sample.eta_dot = vectors[3:6]
    sample.tick = v[8]
    sample.status = v[9]
    return sample


def decode_reference(data):
    """A ReferenceSample of the serialized AttitudeReference `data`."""
    header, v = _REFERENCE.fields(data)
    sample = ReferenceSample()
    sample.header = header
    vectors = np.array(v[2:11])
    sample.eta_r = vectors[0:3]
    sample.eta_r_dot = vectors[3:6]
    sample.eta_r_ddot = vectors[6:9]
    return sample


def decode_command(data):
    """A CommandSample of the serialized ServoCommand `data`."""
    header, v = _COMMAND.fields(data)
    sample = CommandSample()
    sample.header = header
    sample.delta_lon, sample.delta_lat, sample.delta_ped = v[2], v[3], v[4]
    sample.measurement_stamp = Stamp(v[5], v[6])
    sample.measurement_tick = v[7]
    sample.mode = v[8]
    sample.link_id = v[9]
    sample.signature_timestamp = v[10]
    sample.signature = v[11]
    return sample


def encode_state(msg):
    """The serialized bytes of an AttitudeState (or StateSample) `msg`."""
    stamp, eta, eta_dot = msg.header.stamp, msg.eta, msg.eta_dot
    return _STATE.pack(msg.header.frame_id, stamp.sec, stamp.nanosec, eta[0], eta[1], eta[2],
                       eta_dot[0], eta_dot[1], eta_dot[2], msg.tick, msg.status)


def encode_reference(msg):
    """The serialized bytes of an AttitudeReference (or ReferenceSample) `msg`."""
    stamp, a, b, c = msg.header.stamp, msg.eta_r, msg.eta_r_dot, msg.eta_r_ddot
    return _REFERENCE.pack(msg.header.frame_id, stamp.sec, stamp.nanosec,
                           a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2])


def reference_bytes(frame_id, stamp_ns, values):
    """The serialized AttitudeReference stamped `stamp_ns` (integer ns) whose eta_r, eta_r_dot and
    eta_r_ddot are the 9 floats of `values`, in that order."""
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return _REFERENCE.pack(frame_id, sec, nanosec, *values)


def controller_state_bytes(frame_id, stamp_ns, tick, t0_ns, values):
    """The serialized RiseControllerState stamped `stamp_ns`, of `tick`, with t0 `t0_ns` (integer ns);
    `values`: its 30 floats in the message's order (e1, e2, e2_initial, integral_e2, pi, d, k, beta,
    alpha, delta; 3 each)."""
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return _CONTROLLER_STATE.pack(frame_id, sec, nanosec, tick, *divmod(t0_ns, _NS_PER_S), *values)


def encode_command(msg):
    """The serialized bytes of a ServoCommand (or CommandSample) `msg`."""
    stamp, measured = msg.header.stamp, msg.measurement_stamp
    return _COMMAND.pack(msg.header.frame_id, stamp.sec, stamp.nanosec, msg.delta_lon, msg.delta_lat, msg.delta_ped,
                         measured.sec, measured.nanosec, msg.measurement_tick, msg.mode, msg.link_id,
                         msg.signature_timestamp, msg.signature)
