"""heli_runtime.wire: the loop's messages read and written as CDR bytes, checked against rclpy's own
serialization (the bytes Fast DDS carries), both byte orders, XCDR2's alignment, and refusals; the layouts
it reads from the .msg files, checked against rclpy's generated classes."""

import re
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand, SuperTwistingState

from heli_runtime import msg_layout, wire
from heli_runtime.wire import WireFormatError

# Frame ids of every length modulo 8 (the padding before the first 8-byte field differs), and UTF-8.
FRAMES = ['', 'b', 'ab', 'abc', 'body', 'world', 'base_l', 'base_li', 'base_link', 'rotor_ünï']


def _state(rng, frame):
    m = AttitudeState()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9))
    m.eta[:], m.eta_dot[:] = rng.normal(size=3), rng.normal(size=3)
    m.tick, m.status = int(rng.integers(0, 2**63)) * 2 + 1, int(rng.integers(0, 256))
    return m


def _reference(rng, frame):
    m = AttitudeReference()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    m.eta_r[:], m.eta_r_dot[:], m.eta_r_ddot[:] = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    return m


def _controller_state(rng, frame):
    m = RiseControllerState()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    m.tick = int(rng.integers(0, 2**63))
    m.t0.sec, m.t0.nanosec = int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9))
    for name in CONTROLLER_ARRAYS:
        getattr(m, name)[:] = rng.normal(size=3)
    return m


CONTROLLER_ARRAYS = ('e1', 'e2', 'e2_initial', 'integral_e2', 'pi', 'd', 'k', 'beta', 'alpha', 'windup_limit',
                     'delta')


def _command(rng, frame):
    m = ServoCommand()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    m.delta_lon, m.delta_lat, m.delta_ped = (float(v) for v in rng.normal(size=3))
    m.measurement_stamp.sec, m.measurement_stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    m.measurement_tick = int(rng.integers(0, 2**63))
    m.reference_stamp.sec, m.reference_stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    m.mode, m.link_id = int(rng.integers(0, 2)), int(rng.integers(0, 256))
    m.signature_timestamp, m.signature = int(rng.integers(0, 2**48)), 2**64 - 1 - int(rng.integers(0, 2**32))
    return m


CASES = [
    (AttitudeState, _state, wire.decode_state, wire.encode_state, ('eta', 'eta_dot'), ('tick', 'status')),
    (AttitudeReference, _reference, wire.decode_reference, wire.encode_reference,
     ('eta_r', 'eta_r_dot', 'eta_r_ddot'), ()),
    (RiseControllerState, _controller_state, wire.decode_controller_state, wire.encode_controller_state,
     CONTROLLER_ARRAYS, ('tick',)),
    (ServoCommand, _command, wire.decode_command, wire.encode_command, (),
     ('delta_lon', 'delta_lat', 'delta_ped', 'measurement_tick', 'mode', 'link_id', 'signature_timestamp',
      'signature')),
]


def _same_fields(sample, msg, arrays, scalars):
    assert sample.header.frame_id == msg.header.frame_id
    assert (sample.header.stamp.sec, sample.header.stamp.nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
    for name in arrays:
        np.testing.assert_array_equal(getattr(sample, name), getattr(msg, name), err_msg=name)
    for name in scalars:
        assert getattr(sample, name) == getattr(msg, name), name
    for name in ('measurement_stamp', 'reference_stamp', 't0'):
        if hasattr(msg, name):
            assert (getattr(sample, name).sec, getattr(sample, name).nanosec) == \
                (getattr(msg, name).sec, getattr(msg, name).nanosec), name


@pytest.mark.parametrize('msg_type, make, decode, encode, arrays, scalars', CASES,
                         ids=[c[0].__name__ for c in CASES])
def test_reads_and_writes_what_rclpy_serializes(msg_type, make, decode, encode, arrays, scalars):
    rng = np.random.default_rng(11)
    for frame in FRAMES:
        msg = make(rng, frame)
        data = serialize_message(msg)
        sample = decode(data)
        _same_fields(sample, msg, arrays, scalars)
        written = encode(msg)
        assert len(written) == len(data), frame
        assert deserialize_message(written, msg_type) == msg, frame
        # A decoded sample encodes to the same bytes as the message it came from.
        assert encode(sample) == written
        # The two steps a verifying reader takes (heli_runtime.stream_auth): the values, then the sample.
        header, values = decode.fields(data)
        _same_fields(decode.build(header, values), msg, arrays, scalars)


def test_sample_arrays_are_writable_float64_and_new_for_each_sample():
    data = serialize_message(_state(np.random.default_rng(3), 'body'))
    a, b = wire.decode_state(data), wire.decode_state(data)
    for array in (a.eta, a.eta_dot):
        assert array.dtype == np.float64 and array.shape == (3,)
        assert array.flags.c_contiguous and array.flags.writeable
    a.eta[0] = 99.0
    assert b.eta[0] != 99.0 and a.eta_dot[0] == b.eta_dot[0]


def test_reference_bytes_is_encode_reference_of_those_values():
    msg = _reference(np.random.default_rng(5), '')
    values = [*msg.eta_r, *msg.eta_r_dot, *msg.eta_r_ddot]
    stamp = msg.header.stamp
    assert wire.reference_bytes('', stamp.sec * 10**9 + stamp.nanosec, values) == wire.encode_reference(msg)


def _state_bytes(encapsulation, order, frame, pad, eta, eta_dot, tick, status, sec=7, nanosec=9, auth=(0, 0, 0)):
    """An AttitudeState laid out by hand: header, `pad` bytes, then the body (its 8-byte signature fields
    aligned to 8 in XCDR1, to 4 in XCDR2)."""
    frame = frame.encode() + b'\0'
    largest = 4 if encapsulation[1] in (6, 7) else 8
    end = 12 + len(frame) + pad + 58           # after eta, eta_dot, tick, status and link_id
    return (encapsulation + struct.pack(order + 'iII', sec, nanosec, len(frame)) + frame + bytes(pad)
            + struct.pack(order + '6dQBB', *eta, *eta_dot, tick, status, auth[0]) + bytes(-end % largest)
            + struct.pack(order + '2Q', *auth[1:]))


@pytest.mark.parametrize('encapsulation, order, pad', [
    (b'\x00\x00\x00\x00', '>', 1),    # XCDR1 big-endian: 'ab\0' ends at 15, the doubles start at 16
    (b'\x00\x01\x00\x00', '<', 1),    # XCDR1 little-endian
    (b'\x00\x06\x00\x00', '>', 1),    # XCDR2 big-endian: aligned to 4 at most, 16 too
    (b'\x00\x07\x00\x00', '<', 1),
], ids=['xcdr1_be', 'xcdr1_le', 'xcdr2_be', 'xcdr2_le'])
def test_both_byte_orders_and_xcdr2_alignment(encapsulation, order, pad):
    eta, eta_dot = (0.5, -1.25, 3.0), (1e-3, -2e-3, 4e-3)
    auth = (3, 2**47 + 5, 2**64 - 1)
    sample = wire.decode_state(_state_bytes(encapsulation, order, 'ab', pad, eta, eta_dot, 2**40 + 3, 1, auth=auth))
    assert sample.header.frame_id == 'ab' and (sample.header.stamp.sec, sample.header.stamp.nanosec) == (7, 9)
    assert sample.eta.tolist() == list(eta) and sample.eta_dot.tolist() == list(eta_dot)
    assert (sample.tick, sample.status) == (2**40 + 3, 1)
    assert (sample.link_id, sample.signature_timestamp, sample.signature) == auth


def test_xcdr2_aligns_eight_byte_fields_to_four():
    # 'abcde\0' ends at offset 18: XCDR1 pads to 24, XCDR2 only to 20.
    eta = (1.0, 2.0, 3.0)
    xcdr2 = wire.decode_state(_state_bytes(b'\x00\x07\x00\x00', '<', 'abcde', 2, eta, eta, 5, 0))
    xcdr1 = wire.decode_state(_state_bytes(b'\x00\x01\x00\x00', '<', 'abcde', 6, eta, eta, 5, 0))
    assert xcdr2.eta.tolist() == xcdr1.eta.tolist() == list(eta) and xcdr2.tick == xcdr1.tick == 5


# Each case is named by its reason: the bytes rclpy serializes carry unset padding, so an id made from
# the data would differ between two collections (pytest-xdist compares its workers' collections).
REFUSED_SAMPLES = [
    (b'', 'heli_msgs/msg/AttitudeState: 0 bytes, shorter than the encapsulation header'),
    (b'\x01\x00\x00\x00' + bytes(100), 'heli_msgs/msg/AttitudeState: unknown encapsulation 0x0100 (expected one of '
     '0x0000, 0x0001, 0x0006, 0x0007)'),
    (b'\x00\x01\x00\x00' + bytes(8), 'heli_msgs/msg/AttitudeState: 12 bytes, too short for a header'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 0) + bytes(64),
     'heli_msgs/msg/AttitudeState: frame_id length 0 in 80 bytes'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 1000) + bytes(64),
     'heli_msgs/msg/AttitudeState: frame_id length 1000 in 80 bytes'),
    (serialize_message(AttitudeState())[:-1],
     'heli_msgs/msg/AttitudeState: 99 bytes, expected at least 100 for a frame_id of 0 bytes'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 3) + b'\xff\xfe\0' + bytes(90),
     "heli_msgs/msg/AttitudeState: frame_id is not UTF-8: b'\\xff\\xfe'"),
]


@pytest.mark.parametrize('data, text', REFUSED_SAMPLES, ids=[text.split(': ', 1)[1] for _, text in REFUSED_SAMPLES])
def test_a_sample_that_is_not_a_message_is_refused_with_the_reason(data, text):
    with pytest.raises(WireFormatError) as exc:
        wire.decode_state(data)
    assert str(exc.value) == text


def test_refusals_name_the_type():
    with pytest.raises(WireFormatError, match=r'^heli_msgs/msg/ServoCommand: 4 bytes, too short'):
        wire.decode_command(b'\x00\x01\x00\x00')
    with pytest.raises(WireFormatError, match=r'^heli_msgs/msg/AttitudeReference: 20 bytes, expected at least 116'):
        wire.decode_reference(serialize_message(AttitudeReference())[:20])


def test_controller_state_bytes_is_the_message_rclpy_serializes():
    rng = np.random.default_rng(8)
    msg = RiseControllerState()
    msg.header.frame_id = 'body'
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.tick, msg.t0.sec, msg.t0.nanosec = 2**40 + 1, 3, 999_999_999
    values = rng.normal(size=3 * len(CONTROLLER_ARRAYS)).tolist()
    for i, name in enumerate(CONTROLLER_ARRAYS):
        getattr(msg, name)[:] = values[3 * i:3 * i + 3]
    data = wire.controller_state_bytes('body', 12 * 10**9 + 345, 2**40 + 1, 3 * 10**9 + 999_999_999, values)
    assert len(data) == len(serialize_message(msg))
    assert deserialize_message(data, RiseControllerState) == msg
    assert data == wire.encode_controller_state(msg)


def test_a_laws_internals_message_is_written_by_its_field_names():
    """controller_state_bytes of another law's message (SuperTwistingState): rclpy's serialization of the
    message whose fields after t0 hold the values in order, state_field_names that order."""
    names = wire.state_field_names('heli_msgs/msg/SuperTwistingState')
    assert names == ('e1', 'e2', 'v', 'd', 'k1', 'k2', 'k3', 'k4', 'windup_limit', 'delta')
    values = np.random.default_rng(3).normal(size=3 * len(names)).tolist()
    msg = SuperTwistingState()
    msg.header.frame_id = 'body'
    msg.header.stamp.sec, msg.header.stamp.nanosec = 4, 5
    msg.tick, msg.t0.sec, msg.t0.nanosec = 7, 1, 2
    for i, name in enumerate(names):
        getattr(msg, name)[:] = values[3 * i:3 * i + 3]
    data = wire.controller_state_bytes('body', 4 * 10**9 + 5, 7, 10**9 + 2, values, 'heli_msgs/msg/SuperTwistingState')
    assert deserialize_message(data, SuperTwistingState) == msg
    assert len(data) == len(serialize_message(msg))     # padding bytes aside, rclpy's bytes


def test_reader_hands_samples_on_and_refusals_with_their_reason():
    samples, refusals = [], []
    on_data = wire.reader(wire.decode_state, samples.append, refusals.append)
    on_data(serialize_message(_state(np.random.default_rng(2), 'body')))
    on_data(b'\x00\x01')
    assert len(samples) == 1 and samples[0].header.frame_id == 'body'
    assert refusals == ['heli_msgs/msg/AttitudeState: 2 bytes, too short for a header']


def test_serialized_stamp_ns_reads_the_first_stamp_in_either_byte_order():
    msg = _command(np.random.default_rng(4), 'body')
    stamp = msg.header.stamp
    assert wire.serialized_stamp_ns(serialize_message(msg)) == stamp.sec * 10**9 + stamp.nanosec
    for encapsulation, order in ((b'\x00\x00\x00\x00', '>'), (b'\x00\x07\x00\x00', '<'), (b'\x00\x06\x00\x00', '>')):
        data = _state_bytes(encapsulation, order, 'ab', 1, (0.0,) * 3, (0.0,) * 3, 0, 0, sec=-3, nanosec=999_999_999)
        assert wire.serialized_stamp_ns(data) == -3 * 10**9 + 999_999_999
    with pytest.raises(WireFormatError, match=r'^rosgraph_msgs/msg/Clock: unknown encapsulation 0x0100'):
        wire.serialized_stamp_ns(b'\x01\x00\x00\x00' + bytes(8), 'rosgraph_msgs/msg/Clock')
    with pytest.raises(WireFormatError, match=r'^serialized message: 1 bytes, shorter than the encapsulation'):
        wire.serialized_stamp_ns(b'\x00')
    with pytest.raises(WireFormatError, match=r'^serialized message: 10 bytes, too short for a stamp$'):
        wire.serialized_stamp_ns(b'\x00\x01\x00\x00' + bytes(6))


def test_blank_samples_are_the_default_messages():
    header = Header(frame_id='body')
    assert deserialize_message(wire.encode_state(wire.StateSample.blank('body')), AttitudeState) == \
        AttitudeState(header=header)
    assert deserialize_message(wire.encode_command(wire.CommandSample.blank('body', ServoCommand.MODE_NEUTRAL)),
                               ServoCommand) == ServoCommand(header=header, mode=ServoCommand.MODE_NEUTRAL)


# ----- layouts, from the .msg files -----

MESSAGES = [AttitudeState, AttitudeReference, RiseControllerState, ServoCommand, SuperTwistingState]
SAMPLES = {AttitudeState: wire.StateSample, AttitudeReference: wire.ReferenceSample,
           RiseControllerState: wire.ControllerStateSample, ServoCommand: wire.CommandSample}
# rosidl's names of the .msg types the four files use, and their CDR codes (struct), written out here
# independently of wire's table.
IDL_NAMES = {'float64': 'double', 'float32': 'float', 'bool': 'boolean'}
IDL_CODES = {'double': 'd', 'uint64': 'Q', 'uint32': 'I', 'int32': 'i', 'uint8': 'B',
             'builtin_interfaces/Time': (('i', 1), ('I', 1)), 'std_msgs/Header': ()}


def _idl(msg_type):
    base, bracket, rest = msg_type.partition('[')
    return IDL_NAMES.get(base, base) + bracket + rest


def _codes(idl_type):
    base, _, count = idl_type.partition('[')
    codes = IDL_CODES[base]
    return codes if isinstance(codes, tuple) else ((codes, int(count.rstrip(']')) if count else 1),)


@pytest.mark.parametrize('msg_type', MESSAGES, ids=[m.__name__ for m in MESSAGES])
def test_layouts_are_the_fields_of_rclpy_generated_classes(msg_type):
    layout = msg_layout.LAYOUTS[f'heli_msgs/msg/{msg_type.__name__}']
    assert layout.path.name == f'{msg_type.__name__}.msg'
    generated = msg_type.get_fields_and_field_types()      # in declaration order
    assert [(f.name, _idl(f.type), f.codes) for f in layout.fields] == \
        [(name, idl_type, _codes(idl_type)) for name, idl_type in generated.items()]
    if msg_type in SAMPLES:
        assert SAMPLES[msg_type].__slots__ == tuple(generated)


def test_the_layouts_come_from_heli_msgs_msg_files():
    assert {layout.path.parent for layout in msg_layout.LAYOUTS.values()} == {msg_layout.msg_dir()}
    assert sorted(msg_layout.LAYOUTS) == sorted(f'heli_msgs/msg/{m.__name__}' for m in MESSAGES)


def test_read_layout_skips_comments_and_constants(tmp_path):
    path = tmp_path / 'Probe.msg'
    path.write_text('# a comment\nuint8 LIMIT = 3  # a constant\n\nstd_msgs/Header header\n'
                    'float64[2] v # trailing comment\nbuiltin_interfaces/Time t\nint32 n 7\n', encoding='utf-8')
    layout = msg_layout.read_layout(path)
    assert layout.type_name == 'heli_msgs/msg/Probe'
    assert [(f.name, f.type, f.codes) for f in layout.body] == [
        ('v', 'float64[2]', (('d', 2),)), ('t', 'builtin_interfaces/Time', (('i', 1), ('I', 1))),
        ('n', 'int32', (('i', 1),))]
    assert layout.codes() == [('d', 2), ('i', 1), ('I', 1), ('i', 1)]


@pytest.mark.parametrize('line, type_', [
    ('geometry_msgs/Quaternion q', 'geometry_msgs/Quaternion'),
    ('string name', 'string'),
    ('float64[] values', 'float64[]'),
    ('uint8[4] bytes', 'uint8[4]'),
])
def test_a_msg_file_with_a_type_wire_cannot_lay_out_is_refused(tmp_path, line, type_):
    path = tmp_path / 'Odd.msg'
    path.write_text(f'# Odd\nuint8 MODE = 1\nstd_msgs/Header header\nfloat64 x\n{line}\n', encoding='utf-8')
    with pytest.raises(msg_layout.MsgFileError) as exc:
        msg_layout.read_layout(path)
    assert str(exc.value).startswith(f"{path}:5: field type '{type_}' is not one heli_runtime.wire reads (it reads ")


def test_a_msg_file_without_its_header_first_is_refused(tmp_path):
    path = tmp_path / 'Late.msg'
    path.write_text('float64 x\nstd_msgs/Header header\n', encoding='utf-8')
    with pytest.raises(msg_layout.MsgFileError, match=r':1: float64 x: heli_runtime.wire reads messages whose first '
                                                r'field, and only that, is std_msgs/Header header$'):
        msg_layout.read_layout(path)


# ----- refusal texts at the edges, the reader cache, tracebacks, blank commands -----

def test_a_frame_id_length_equal_to_the_sample_size_is_refused_as_too_short():
    """A frame id length that fits in the sample but leaves no room for the body is refused by the size
    the body needs."""
    data = b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 80) + bytes(64)
    with pytest.raises(WireFormatError) as exc:
        wire.decode_state(data)
    assert str(exc.value) == 'heli_msgs/msg/AttitudeState: 80 bytes, expected at least 180 for a frame_id of 79 bytes'


def test_a_truncated_sample_refusal_counts_the_frame_ids_bytes():
    msg = AttitudeState()
    msg.header.frame_id = 'x' * 17
    with pytest.raises(WireFormatError) as exc:
        wire.decode_state(serialize_message(msg)[:-1])
    assert str(exc.value) == 'heli_msgs/msg/AttitudeState: 115 bytes, expected at least 116 for a frame_id of 17 bytes'


def test_a_reader_is_made_once_per_encapsulation_and_frame_id_length():
    """Samples of one stream (same encapsulation, same frame id length) share one reader; another
    frame id length or encapsulation makes another, kept as well."""
    codec = wire.Codec(msg_layout.LAYOUTS['heli_msgs/msg/AttitudeState'])
    made = []
    make = codec._reader
    codec._reader = lambda data: made.append(bytes(data[:2])) or make(data)
    eta = (0.5, -1.25, 3.0)
    first = _state_bytes(b'\x00\x01\x00\x00', '<', 'ab', 1, eta, eta, 5, 1)
    for frame in ('ab', 'cd', 'ab'):
        header, values = codec.fields(_state_bytes(b'\x00\x01\x00\x00', '<', frame, 1, eta, eta, 5, 1))
        assert header.frame_id == frame and values == (7, 9, *eta, *eta, 5, 1, 0, 0, 0)
    assert len(made) == 1
    codec.fields(_state_bytes(b'\x00\x01\x00\x00', '<', 'abcd', 7, eta, eta, 5, 1))
    codec.fields(_state_bytes(b'\x00\x00\x00\x00', '>', 'ab', 1, eta, eta, 5, 1))
    codec.fields(first)
    assert made == [b'\x00\x01', b'\x00\x01', b'\x00\x00']
    assert sorted(codec._readers) == [b'\x00\x00\x00\x00\x00\x03', b'\x00\x01\x03\x00\x00\x00',
                                      b'\x00\x01\x05\x00\x00\x00']


def test_a_traceback_through_a_made_decoder_shows_its_source_lines():
    """The decoders' and encoders' source is in linecache, line by line as a file's would be."""
    with pytest.raises(WireFormatError) as exc:
        wire.decode_state(b'')
    frame = [f for f in exc.traceback if str(f.path) == '<heli_runtime.wire decode_state>'][0]
    assert frame.statement.lines == ['    header, v = fields(data)']
    import linecache
    assert linecache.getline('<heli_runtime.wire decode_state>', 2) == '    header, v = fields(data)\n'
    assert linecache.getline('<heli_runtime.wire encode_state>', 1) == 'def encode_state(msg):\n'


def test_a_blank_command_is_mode_zero_unless_given():
    blank = wire.CommandSample.blank()
    assert (blank.mode, blank.header.frame_id, blank.delta_lon, blank.signature) == (0, '', 0.0, 0)
    assert wire.CommandSample.blank('body', 1).mode == 1
    state = wire.StateSample.blank()
    assert state.header.frame_id == '' and state.eta == (0.0, 0.0, 0.0) and state.tick == 0


# ----- a layout the loop's messages do not have -----

PROBE_MSG = ('std_msgs/Header header\nuint8 a\nuint32 b\nfloat64[2] v\nuint8 s\nfloat64[3] w\nfloat64[1] x\n'
             'float64[2] y\nbuiltin_interfaces/Time t\nfloat64[2] z\nint16 h\nbool flag\nfloat64 f\n')
PROBE_VALUES = {'a': 7, 'b': 4_000_000_000, 'v': (1.5, -2.5), 's': 255, 'w': (0.25, 0.5, 0.75), 'x': (9.0,),
                'y': (-1.0, -2.0), 't': (-3, 999_999_999), 'z': (1e-3, 2e-3), 'h': -32768, 'flag': True,
                'f': 6.25}
PROBE_CODES = [('B', 'a'), ('I', 'b'), ('d', 'v'), ('B', 's'), ('d', 'w'), ('d', 'x'), ('d', 'y'), ('i', 't'),
               ('I', 't'), ('d', 'z'), ('h', 'h'), ('?', 'flag'), ('d', 'f')]


def _probe_cdr(encapsulation, order, largest, frame, sec, nanosec):
    """The probe message laid out field by field as CDR does: each value aligned to min(its size,
    `largest`) from the end of the 4-byte encapsulation header."""
    out = bytearray(encapsulation)

    def put(code, value):
        step = min(struct.calcsize(code), largest)
        out.extend(bytes(-(len(out) - 4) % step))
        out.extend(struct.pack(order + code, value))

    put('i', sec), put('I', nanosec), put('I', len(frame.encode()) + 1)
    out.extend(frame.encode() + b'\0')
    seen = {}
    for code, name in PROBE_CODES:
        value = PROBE_VALUES[name]
        if isinstance(value, tuple):
            if name == 't':
                value = (value[seen.setdefault(name, 0)],)
                seen[name] += 1
            for v in value:
                put(code, v)
        else:
            put(code, value)
    return bytes(out)


def _probe_codec(tmp_path):
    path = tmp_path / 'Probe.msg'
    path.write_text(PROBE_MSG, encoding='utf-8')
    layout = msg_layout.read_layout(path)

    class ProbeSample(wire._Sample):
        _layout = layout
        __slots__ = tuple(f.name for f in layout.fields)

    codec = wire.Codec(layout)
    return (wire._decoder('decode_probe', codec, layout, ProbeSample, 'probe'),
            wire._encoder('encode_probe', codec, layout, 'probe'), ProbeSample)


@pytest.mark.parametrize('frame', ['', 'a', 'ab', 'abc', 'base_link'])
def test_a_layout_with_small_fields_and_split_arrays_is_read_and_written_as_cdr(tmp_path, frame):
    """A .msg layout with 1- and 2-byte fields before wider ones and float64 arrays separated by scalars
    and a Time is written as CDR lays it out (XCDR1 little-endian) and read back from XCDR1 and XCDR2,
    each array its own values."""
    decode, encode, sample_type = _probe_codec(tmp_path)
    sample = sample_type._zeroed(frame)
    sample.header.stamp.sec, sample.header.stamp.nanosec = 12, 34
    for name, value in PROBE_VALUES.items():
        setattr(sample, name, wire.Stamp(*value) if name == 't' else value)
    expected = _probe_cdr(b'\x00\x01\x00\x00', '<', 8, frame, 12, 34)
    assert encode(sample) == expected
    for data in (expected, _probe_cdr(b'\x00\x07\x00\x00', '<', 4, frame, 12, 34),
                 _probe_cdr(b'\x00\x00\x00\x00', '>', 8, frame, 12, 34)):
        got = decode(data)
        assert got.header.frame_id == frame and (got.header.stamp.sec, got.header.stamp.nanosec) == (12, 34)
        for name, value in PROBE_VALUES.items():
            if name == 't':
                assert (got.t.sec, got.t.nanosec) == value
            elif isinstance(value, tuple):
                assert getattr(got, name).tolist() == list(value), name
            else:
                assert getattr(got, name) == value, name


# ----- msg_layout: codes, field rules, read errors, where the .msg files are found -----

def test_layout_codes_merge_runs_of_one_code_only():
    """codes() merges neighbouring fields of one struct code into one run, and only neighbours."""
    codes = {name.split('/')[-1]: layout.codes() for name, layout in msg_layout.LAYOUTS.items()}
    assert codes == {
        'AttitudeState': [('d', 6), ('Q', 1), ('B', 2), ('Q', 2)],
        'AttitudeReference': [('d', 9), ('B', 1), ('Q', 2)],
        'RiseControllerState': [('Q', 1), ('i', 1), ('I', 1), ('d', 33)],
        'ServoCommand': [('d', 3), ('i', 1), ('I', 1), ('Q', 1), ('i', 1), ('I', 1), ('B', 2), ('Q', 2)],
        'SuperTwistingState': [('Q', 1), ('i', 1), ('I', 1), ('d', 30)],
    }


def test_layout_codes_do_not_merge_a_code_with_an_earlier_run(tmp_path):
    path = tmp_path / 'Runs.msg'
    path.write_text('std_msgs/Header header\nfloat64 a\nuint64 b\nfloat64[2] c\nfloat64 d\nuint8 e\nuint8 f\n',
                    encoding='utf-8')
    assert msg_layout.read_layout(path).codes() == [('d', 1), ('Q', 1), ('d', 3), ('B', 2)]


def test_zeroed_fields_are_zero_of_their_type(tmp_path):
    """A zeroed sample's scalars are 0.0 (float32, float64), False (bool), 0 (integers); arrays are tuples of
    0.0 and a Time is a new stamp."""
    path = tmp_path / 'Zero.msg'
    path.write_text('std_msgs/Header header\nfloat64 a\nfloat32 b\nbool c\nint8 d\nuint64 e\nfloat64[2] f\n'
                    'builtin_interfaces/Time t\n', encoding='utf-8')
    zeros = {f.name: f.zero(wire.Stamp) for f in msg_layout.read_layout(path).body}
    assert zeros['a'] == 0.0 and zeros['b'] == 0.0 and zeros['c'] is False and zeros['d'] == 0 and zeros['e'] == 0
    assert [type(zeros[n]) for n in 'abcde'] == [float, float, bool, int, int]
    assert zeros['f'] == (0.0, 0.0)
    assert isinstance(zeros['t'], wire.Stamp) and (zeros['t'].sec, zeros['t'].nanosec) == (0, 0)


@pytest.mark.parametrize('name', ['Bad', '9lives', 'class', 'a__b', 'trailing_', 'x-y'])
def test_a_field_name_that_is_not_a_python_identifier_of_the_msg_rules_is_refused(tmp_path, name):
    path = tmp_path / 'Names.msg'
    path.write_text(f'std_msgs/Header header\nfloat64 {name}\n', encoding='utf-8')
    with pytest.raises(msg_layout.MsgFileError) as exc:
        msg_layout.read_layout(path)
    assert str(exc.value) == f'{path}:2: {name!r} is not a field name'


@pytest.mark.parametrize('text, line, message', [
    ('std_msgs/Header header\nstd_msgs/Header header\n', 2,
     'std_msgs/Header header: heli_runtime.wire reads messages whose first field, and only that, is '
     'std_msgs/Header header'),
    ('std_msgs/Header stamp\n', 1,
     'std_msgs/Header stamp: heli_runtime.wire reads messages whose first field, and only that, is '
     'std_msgs/Header header'),
    ('std_msgs/Header hdr\n', 1,
     'std_msgs/Header hdr: heli_runtime.wire reads messages whose first field, and only that, is '
     'std_msgs/Header header'),
    ('std_msgs/Header header\nfloat64 speed\nint32 speed\n', 3, "field 'speed' declared twice"),
    ('std_msgs/Header header\nfloat64\n', 2, "expected a field `TYPE name`, got 'float64'"),
    ('std_msgs/Header header\nbool[2] flags\n', 2,
     "field type 'bool[2]' is not one heli_runtime.wire reads (it reads bool, int8, uint8, int16, uint16, "
     "int32, uint32, int64, uint64, float32, float64, float64[N], builtin_interfaces/Time; std_msgs/Header "
     "as the first field, named header)"),
])
def test_a_msg_file_breaking_a_field_rule_is_refused_naming_its_line(tmp_path, text, line, message):
    path = tmp_path / 'Rules.msg'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(msg_layout.MsgFileError) as exc:
        msg_layout.read_layout(path)
    assert str(exc.value) == f'{path}:{line}: {message}'


def test_a_msg_file_with_only_comments_and_constants_is_refused(tmp_path):
    path = tmp_path / 'Empty.msg'
    path.write_text('# nothing\nuint8 A = 1\n\n', encoding='utf-8')
    with pytest.raises(msg_layout.MsgFileError) as exc:
        msg_layout.read_layout(path)
    assert str(exc.value) == (f'{path}: no fields (heli_runtime.wire reads messages whose first field is '
                              f'std_msgs/Header header)')


def test_a_msg_file_that_cannot_be_read_is_refused(tmp_path):
    missing = tmp_path / 'Missing.msg'
    with pytest.raises(msg_layout.MsgFileError,
                       match=rf"^{re.escape(str(missing))}: cannot read the message definition: \[Errno 2\]"):
        msg_layout.read_layout(missing)
    latin = tmp_path / 'Latin.msg'
    latin.write_bytes(b'std_msgs/Header header\nfloat64 \xe9\n')
    with pytest.raises(msg_layout.MsgFileError,
                       match=rf"^{re.escape(str(latin))}: cannot read the message definition: 'utf-8' codec"):
        msg_layout.read_layout(latin)


def test_read_layout_takes_the_type_name_given():
    layout = msg_layout.read_layout(msg_layout.msg_dir() / 'ServoCommand.msg', 'other_pkg/msg/Command')
    assert layout.type_name == 'other_pkg/msg/Command'


SOURCE_MSG_DIR = Path(__file__).resolve().parents[2] / 'heli_msgs' / 'msg'


def test_msg_dir_is_the_share_folder_of_the_ament_index():
    from ament_index_python.packages import get_package_share_directory
    assert msg_layout.msg_dir() == Path(get_package_share_directory('heli_msgs')) / 'msg'


@pytest.mark.parametrize('ament', ['unimportable', 'not_found', 'unset'])
def test_msg_dir_falls_back_to_the_source_tree(monkeypatch, ament):
    """Without heli_msgs in the ament index (ament_index_python missing, the package not found, or
    AMENT_PREFIX_PATH unset) the .msg files are taken from this source tree."""
    if ament == 'unimportable':
        monkeypatch.setitem(sys.modules, 'ament_index_python.packages', None)
    elif ament == 'not_found':
        monkeypatch.setenv('AMENT_PREFIX_PATH', '/nonexistent')
    else:
        monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert msg_layout.msg_dir() == SOURCE_MSG_DIR
    assert (SOURCE_MSG_DIR / 'AttitudeState.msg').is_file()


def test_msg_dir_without_either_folder_says_where_it_looked(monkeypatch, tmp_path):
    """Neither the ament index nor the source tree holding heli_msgs' .msg files: MsgFileError naming
    both places looked in."""
    monkeypatch.setattr(msg_layout, '__file__', str(tmp_path / 'a' / 'b' / 'msg_layout.py'))
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    with pytest.raises(msg_layout.MsgFileError) as exc:
        msg_layout.msg_dir()
    assert str(exc.value) == (f"heli_msgs: no msg directory found; looked in the ament index (PackageNotFoundError: "
                              f"\"package 'heli_msgs' not found, searching: ['{tmp_path}']\"), "
                              f"{tmp_path / 'heli_msgs' / 'msg'}")
    monkeypatch.setitem(sys.modules, 'ament_index_python.packages', None)
    with pytest.raises(msg_layout.MsgFileError) as exc:
        msg_layout.msg_dir()
    assert str(exc.value) == (f'heli_msgs: no msg directory found; looked in the ament index '
                              f'(ament_index_python not importable), {tmp_path / "heli_msgs" / "msg"}')


def test_msg_dir_skips_a_share_folder_without_msg_files(monkeypatch, tmp_path):
    """heli_msgs in the ament index without a msg folder: the source tree's is taken, and when it is
    missing too the error names both folders."""
    (tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'heli_msgs').write_text('')
    (tmp_path / 'share' / 'heli_msgs').mkdir()
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert msg_layout.msg_dir() == SOURCE_MSG_DIR
    monkeypatch.setattr(msg_layout, '__file__', str(tmp_path / 'a' / 'b' / 'msg_layout.py'))
    with pytest.raises(msg_layout.MsgFileError) as exc:
        msg_layout.msg_dir()
    assert str(exc.value) == ("heli_msgs: no msg directory found; looked in "
                              f"{tmp_path / 'share' / 'heli_msgs' / 'msg'}, {tmp_path / 'heli_msgs' / 'msg'}")
