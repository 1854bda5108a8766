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

The layouts are heli_msgs' .msg files, read at import (heli_runtime.msg_layout): each message's fields
after its std_msgs/Header, in order, with their struct codes. The decoders and encoders are made from
those layouts at import, as straight-line functions, so a field added to a .msg is read and written
without an edit here.

Decoding gives small objects with the attribute names of the message classes (`sample.header.stamp.sec`,
`sample.eta`, ...), so code written against a message reads a sample the same way. Their float64[N]
fields are writable C-contiguous numpy float64 arrays (views of one array per sample), new for each
sample. A sample that cannot be a message of the type (too short, an unknown encapsulation) raises
WireFormatError, with the topic's type and the reason. No ROS import.
"""

import linecache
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
_MSG_PACKAGE = 'heli_msgs'


class WireFormatError(ValueError):
    """A serialized sample that is not a message of the expected type; the text names type and reason."""


from heli_runtime.msg_layout import LAYOUTS, TIME_CODES  # noqa: E402

# ----- samples -------------------------------------------------------------------------------------------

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


class _Sample:
    """A message's fields as plain attributes (a subclass's __slots__: its layout's field names)."""

    __slots__ = ()
    _layout = None

    @classmethod
    def _zeroed(cls, frame_id):
        sample = cls()
        sample.header = Header(Stamp(), frame_id)
        for field in cls._layout.body:
            setattr(sample, field.name, field.zero(Stamp))
        return sample


def _names(type_name):
    return tuple(field.name for field in LAYOUTS[type_name].fields)


class StateSample(_Sample):
    """heli_msgs/AttitudeState's fields."""

    _layout = LAYOUTS['heli_msgs/msg/AttitudeState']
    __slots__ = _names(_layout.type_name)

    @classmethod
    def blank(cls, frame_id=''):
        """A state in `frame_id` with every other field zero (eta and eta_dot tuples): one for a writer to
        refill."""
        return cls._zeroed(frame_id)


class ReferenceSample(_Sample):
    """heli_msgs/AttitudeReference's fields."""

    _layout = LAYOUTS['heli_msgs/msg/AttitudeReference']
    __slots__ = _names(_layout.type_name)


class ControllerStateSample(_Sample):
    """heli_msgs/RiseControllerState's fields."""

    _layout = LAYOUTS['heli_msgs/msg/RiseControllerState']
    __slots__ = _names(_layout.type_name)


class CommandSample(_Sample):
    """heli_msgs/ServoCommand's fields."""

    _layout = LAYOUTS['heli_msgs/msg/ServoCommand']
    __slots__ = _names(_layout.type_name)

    @classmethod
    def blank(cls, frame_id='', mode=0):
        """A command of `mode` in `frame_id` with every other field zero: one for a writer to refill
        (its fields are plain attributes, cheaper to set than a message's checking setters)."""
        sample = cls._zeroed(frame_id)
        sample.mode = mode
        return sample


# ----- codec ---------------------------------------------------------------------------------------------

def _align(offset, size, largest):
    step = min(size, largest)
    return (offset + step - 1) // step * step


def _body_format(largest, frame_bytes, body):
    """The struct format (no byte order) of the fields after a header whose frame id takes `frame_bytes`
    (its NUL included), with the padding before each. Offsets count from the end of the encapsulation
    header; the header is sec, nanosec, the string's length and its bytes."""
    offset = 12 + frame_bytes
    fmt = []
    for code, count in body:
        size = struct.calcsize(code)
        aligned = _align(offset, size, largest)
        if aligned > offset:
            fmt.append(f'{aligned - offset}x')
        fmt.append(f'{count}{code}')
        offset = aligned + size * count
    return ''.join(fmt)


def _encapsulation(type_name, data):
    """(struct byte order, largest alignment) of the serialized `data`, or a WireFormatError naming what
    its encapsulation header lacks."""
    try:
        kind = (data[0] << 8) | data[1]
        return _ENCAPSULATIONS[kind]
    except IndexError:
        raise WireFormatError(f'{type_name}: {len(data)} bytes, shorter than the encapsulation '
                              f'header') from None
    except KeyError:
        raise WireFormatError(f'{type_name}: unknown encapsulation 0x{kind:04x} (expected one of '
                              f"{', '.join(f'0x{k:04x}' for k in _ENCAPSULATIONS)})") from None


class Codec:
    """Reads and writes one message type: a std_msgs/Header, then its layout's body, a list of (struct
    code, count) in declaration order. The structs are made once per byte order, alignment rule and frame
    id length (a stream's frame id seldom changes)."""

    def __init__(self, layout):
        self.type_name = layout.type_name
        self.body = layout.codes()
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
        order, largest = _encapsulation(self.type_name, data)
        try:
            (length,) = struct.unpack_from(order + 'I', data, _HEADER + 8)
        except struct.error:
            raise WireFormatError(f'{self.type_name}: {len(data)} bytes, too short for a header') from None
        if length == 0 or length > len(data):
            raise WireFormatError(f'{self.type_name}: frame_id length {length} in {len(data)} bytes')
        body = _body_format(largest, length, self.body)
        reader = (struct.Struct(f'{order}{_HEADER}xiI{4 + length}x{body}'), _HEADER + 11 + length)
        self._readers[bytes(data[0:2] + data[12:16])] = reader
        return reader

    def pack(self, frame_id, sec, nanosec, *values):
        """The little-endian XCDR1 bytes of a message with this header and the body's `values`."""
        writer = self._writers.get(frame_id)
        if writer is None:
            frame = frame_id.encode('utf-8') + b'\0'
            body = _body_format(8, len(frame), self.body)
            writer = self._writers[frame_id] = (struct.Struct(f'<4siI{len(frame) + 4}s{body}'),
                                                struct.pack('<I', len(frame)) + frame)
        return writer[0].pack(_LE_XCDR1, sec, nanosec, writer[1], *values)


_STATE = Codec(LAYOUTS['heli_msgs/msg/AttitudeState'])
_REFERENCE = Codec(LAYOUTS['heli_msgs/msg/AttitudeReference'])
CONTROLLER_STATE_TYPE = 'heli_msgs/msg/RiseControllerState'
_CONTROLLER_STATE = Codec(LAYOUTS[CONTROLLER_STATE_TYPE])
_STATE_CODECS = {CONTROLLER_STATE_TYPE: _CONTROLLER_STATE}   # a law's internals message -> its codec
_COMMAND = Codec(LAYOUTS['heli_msgs/msg/ServoCommand'])


# ----- decoders and encoders, made from the layouts ----------------------------------------------------
# Straight-line code, as one would write it by hand for the layout: a loop over the layout's fields per
# sample costs about 40 % more (encode + decode of an AttitudeState: 3.1 us against 2.2 us, this machine).

def compile_function(name, lines, namespace, doc):
    """The function `name` defined by the source `lines`, its globals `namespace`; its source is kept in
    linecache, so that a traceback through it shows the line."""
    source = '\n'.join(lines) + '\n'
    filename = f'<heli_runtime.wire {name}>'
    exec(compile(source, filename, 'exec'), namespace)   # the source: checked field names, indices
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    function = namespace[name]
    function.__doc__, function.__module__ = doc, __name__
    return function


def _decoder(name, codec, layout, sample_type, doc):
    """`name(data)`: the `sample_type` of the serialized `data`, `codec.fields` read into `layout`'s
    attributes (float64 arrays: views of one numpy array per sample)."""
    lines = [f'def {name}(data):', '    header, v = fields(data)', '    sample = new()', '    sample.header = header']
    runs, assignments, index, offset = [], [], 2, 0     # v[0:2]: the header's stamp
    for field in layout.body:
        size = field.size
        if field.kind == 'array':
            if runs and runs[-1][1] == index:
                runs[-1][1] += size
            else:
                runs.append([index, index + size])
            assignments.append(f'    sample.{field.name} = arrays[{offset}:{offset + size}]')
            offset += size
        elif field.kind == 'time':
            assignments.append(f'    sample.{field.name} = Stamp(v[{index}], v[{index + 1}])')
        else:
            assignments.append(f'    sample.{field.name} = v[{index}]')
        index += size
    if runs:   # one array, views of it: a new array per field costs more than a view
        lines.append(f"    arrays = array({' + '.join(f'v[{a}:{b}]' for a, b in runs)})")
    lines += assignments + ['    return sample']
    namespace = {'fields': codec.fields, 'new': sample_type, 'array': np.array, 'Stamp': Stamp}
    decode = compile_function(name, lines, namespace, doc)
    # The same sample from `fields`' (header, values), for a reader that checks the values first.
    decode.fields = codec.fields
    decode.build = compile_function(f'{name}_build', [f'def {name}_build(header, v):'] + lines[2:], namespace,
                                    f'{name} of the (header, values) that codec.fields read.')
    return decode


def _encoder(name, codec, layout, doc):
    """`name(msg)`: `codec.pack` of the attributes of `msg` that `layout` names."""
    lines = [f'def {name}(msg):', '    header = msg.header', '    stamp = header.stamp']
    values = ['header.frame_id', 'stamp.sec', 'stamp.nanosec']
    for i, field in enumerate(layout.body):
        if field.kind == 'scalar':
            values.append(f'msg.{field.name}')
            continue
        lines.append(f'    f{i} = msg.{field.name}')
        if field.kind == 'time':
            values += [f'f{i}.sec', f'f{i}.nanosec']
        else:
            values += [f'f{i}[{j}]' for j in range(field.size)]
    lines.append(f"    return pack({', '.join(values)})")
    return compile_function(name, lines, {'pack': codec.pack}, doc)


decode_state = _decoder('decode_state', _STATE, StateSample._layout, StateSample,
                        'A StateSample of the serialized AttitudeState `data`.')
decode_reference = _decoder('decode_reference', _REFERENCE, ReferenceSample._layout, ReferenceSample,
                            'A ReferenceSample of the serialized AttitudeReference `data`.')
decode_controller_state = _decoder(
    'decode_controller_state', _CONTROLLER_STATE, ControllerStateSample._layout, ControllerStateSample,
    'A ControllerStateSample of the serialized RiseControllerState `data`.')
decode_command = _decoder('decode_command', _COMMAND, CommandSample._layout, CommandSample,
                          'A CommandSample of the serialized ServoCommand `data`.')
encode_state = _encoder('encode_state', _STATE, StateSample._layout,
                        'The serialized bytes of an AttitudeState (or StateSample) `msg`.')
encode_reference = _encoder('encode_reference', _REFERENCE, ReferenceSample._layout,
                            'The serialized bytes of an AttitudeReference (or ReferenceSample) `msg`.')
encode_controller_state = _encoder(
    'encode_controller_state', _CONTROLLER_STATE, ControllerStateSample._layout,
    'The serialized bytes of a RiseControllerState (or ControllerStateSample) `msg`.')
encode_command = _encoder('encode_command', _COMMAND, CommandSample._layout,
                          'The serialized bytes of a ServoCommand (or CommandSample) `msg`.')
# The encoder of each stream type by name (heli_runtime.signed_layout signs what these write).
ENCODERS = {_STATE.type_name: encode_state, _REFERENCE.type_name: encode_reference,
            _COMMAND.type_name: encode_command}


def reader(decode, handler, refuse, with_data=False):
    """A raw subscription's callback: `handler(decode(data))` (`handler(decode(data), data)` `with_data`,
    for a reader that verifies the bytes' signature), or `refuse(text)` with the reason when `decode`
    refuses the sample (WireFormatError)."""
    def on_data(data):
        try:
            sample = decode(data)
        except WireFormatError as exc:
            refuse(str(exc))
            return
        if with_data:
            handler(sample, data)
        else:
            handler(sample)
    return on_data


_TIME_FORMAT = ''.join(f'{count}{code}' for code, count in TIME_CODES)
_TIME_READERS = {kind.to_bytes(2, 'big'): struct.Struct(order + _TIME_FORMAT)
                 for kind, (order, _) in _ENCAPSULATIONS.items()}


def serialized_stamp_ns(data, type_name='serialized message'):
    """The builtin_interfaces/Time that the serialized `data` begins with, in integer ns: header.stamp of a
    message whose first field is a std_msgs/Header (the four above), the clock of a rosgraph_msgs/Clock.
    Either byte order, XCDR1 or 2; WireFormatError (its text begins with `type_name`) when `data` has none."""
    try:
        sec, nanosec = _TIME_READERS[data[0:2]].unpack_from(data, _HEADER)
    except KeyError:
        _encapsulation(type_name, data)
        raise   # not reached: a known encapsulation has a reader
    except struct.error:
        raise WireFormatError(f'{type_name}: {len(data)} bytes, too short for a stamp') from None
    return sec * _NS_PER_S + nanosec


def reference_bytes(frame_id, stamp_ns, values, signer=None):
    """The serialized AttitudeReference stamped `stamp_ns` (integer ns) whose eta_r, eta_r_dot and
    eta_r_ddot are the 9 floats of `values`, in that order; signed by `signer` (a heli_runtime.signing
    Signer of AttitudeReference: its link id, then `signer.sign_encoded`), else unsigned."""
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    if signer is None:
        return _REFERENCE.pack(frame_id, sec, nanosec, *values, 0, 0, 0)
    return signer.sign_encoded(_REFERENCE.pack(frame_id, sec, nanosec, *values, signer.link_id, 0, 0))


def controller_state_bytes(frame_id, stamp_ns, tick, t0_ns, values, type_name=CONTROLLER_STATE_TYPE):
    """The serialized controller internals message `type_name` (a law's: RiseControllerState by default)
    stamped `stamp_ns`, of `tick`, with t0 `t0_ns` (integer ns); `values`: the floats of its fields after
    t0, in the message's order (RiseControllerState: e1, e2, e2_initial, integral_e2, pi, d, k, beta, alpha,
    delta; 3 each)."""
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    codec = _STATE_CODECS.get(type_name)
    if codec is None:
        codec = _STATE_CODECS[type_name] = Codec(LAYOUTS[type_name])
    return codec.pack(frame_id, sec, nanosec, tick, *divmod(t0_ns, _NS_PER_S), *values)


def state_field_names(type_name):
    """The fields of a controller internals message after its header, tick and t0, in order."""
    return tuple(f.name for f in LAYOUTS[type_name].fields[3:])
