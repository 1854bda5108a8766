"""heli_runtime.wire: the loop's messages read and written as CDR bytes, checked against rclpy's own
serialization (the bytes Fast DDS carries), both byte orders, XCDR2's alignment, and refusals; the layouts
it reads from the .msg files, checked against rclpy's generated classes."""

import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand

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


CONTROLLER_ARRAYS = ('e1', 'e2', 'e2_initial', 'integral_e2', 'pi', 'd', 'k', 'beta', 'alpha', 'delta')


def _command(rng, frame):
    m = ServoCommand()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    m.delta_lon, m.delta_lat, m.delta_ped = (float(v) for v in rng.normal(size=3))
    m.measurement_stamp.sec, m.measurement_stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    m.measurement_tick = int(rng.integers(0, 2**63))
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
    for name in ('measurement_stamp', 't0'):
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


def _state_bytes(encapsulation, order, frame, pad, eta, eta_dot, tick, status, sec=7, nanosec=9):
    """An AttitudeState laid out by hand: header, `pad` bytes, then the body."""
    frame = frame.encode() + b'\0'
    return (encapsulation + struct.pack(order + 'iII', sec, nanosec, len(frame)) + frame + bytes(pad)
            + struct.pack(order + '6dQB', *eta, *eta_dot, tick, status))


@pytest.mark.parametrize('encapsulation, order, pad', [
    (b'\x00\x00\x00\x00', '>', 1),    # XCDR1 big-endian: 'ab\0' ends at 15, the doubles start at 16
    (b'\x00\x01\x00\x00', '<', 1),    # XCDR1 little-endian
    (b'\x00\x06\x00\x00', '>', 1),    # XCDR2 big-endian: aligned to 4 at most, 16 too
    (b'\x00\x07\x00\x00', '<', 1),
], ids=['xcdr1_be', 'xcdr1_le', 'xcdr2_be', 'xcdr2_le'])
def test_both_byte_orders_and_xcdr2_alignment(encapsulation, order, pad):
    eta, eta_dot = (0.5, -1.25, 3.0), (1e-3, -2e-3, 4e-3)
    sample = wire.decode_state(_state_bytes(encapsulation, order, 'ab', pad, eta, eta_dot, 2**40 + 3, 1))
    assert sample.header.frame_id == 'ab' and (sample.header.stamp.sec, sample.header.stamp.nanosec) == (7, 9)
    assert sample.eta.tolist() == list(eta) and sample.eta_dot.tolist() == list(eta_dot)
    assert (sample.tick, sample.status) == (2**40 + 3, 1)


def test_xcdr2_aligns_eight_byte_fields_to_four():
    # 'abcde\0' ends at offset 18: XCDR1 pads to 24, XCDR2 only to 20.
    eta = (1.0, 2.0, 3.0)
    xcdr2 = wire.decode_state(_state_bytes(b'\x00\x07\x00\x00', '<', 'abcde', 2, eta, eta, 5, 0))
    xcdr1 = wire.decode_state(_state_bytes(b'\x00\x01\x00\x00', '<', 'abcde', 6, eta, eta, 5, 0))
    assert xcdr2.eta.tolist() == xcdr1.eta.tolist() == list(eta) and xcdr2.tick == xcdr1.tick == 5


@pytest.mark.parametrize('data, text', [
    (b'', 'heli_msgs/msg/AttitudeState: 0 bytes, shorter than the encapsulation header'),
    (b'\x01\x00\x00\x00' + bytes(100), 'heli_msgs/msg/AttitudeState: unknown encapsulation 0x0100 (expected one of '
     '0x0000, 0x0001, 0x0006, 0x0007)'),
    (b'\x00\x01\x00\x00' + bytes(8), 'heli_msgs/msg/AttitudeState: 12 bytes, too short for a header'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 0) + bytes(64),
     'heli_msgs/msg/AttitudeState: frame_id length 0 in 80 bytes'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 1000) + bytes(64),
     'heli_msgs/msg/AttitudeState: frame_id length 1000 in 80 bytes'),
    (serialize_message(AttitudeState())[:-1],
     'heli_msgs/msg/AttitudeState: 76 bytes, expected at least 77 for a frame_id of 0 bytes'),
    (b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 3) + b'\xff\xfe\0' + bytes(70),
     "heli_msgs/msg/AttitudeState: frame_id is not UTF-8: b'\\xff\\xfe'"),
])
def test_a_sample_that_is_not_a_message_is_refused_with_the_reason(data, text):
    with pytest.raises(WireFormatError) as exc:
        wire.decode_state(data)
    assert str(exc.value) == text


def test_refusals_name_the_type():
    with pytest.raises(WireFormatError, match=r'^heli_msgs/msg/ServoCommand: 4 bytes, too short'):
        wire.decode_command(b'\x00\x01\x00\x00')
    with pytest.raises(WireFormatError, match=r'^heli_msgs/msg/AttitudeReference: 20 bytes, expected at least 92'):
        wire.decode_reference(serialize_message(AttitudeReference())[:20])


def test_controller_state_bytes_is_the_message_rclpy_serializes():
    rng = np.random.default_rng(8)
    msg = RiseControllerState()
    msg.header.frame_id = 'body'
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.tick, msg.t0.sec, msg.t0.nanosec = 2**40 + 1, 3, 999_999_999
    values = rng.normal(size=30).tolist()
    for i, name in enumerate(CONTROLLER_ARRAYS):
        getattr(msg, name)[:] = values[3 * i:3 * i + 3]
    data = wire.controller_state_bytes('body', 12 * 10**9 + 345, 2**40 + 1, 3 * 10**9 + 999_999_999, values)
    assert len(data) == len(serialize_message(msg))
    assert deserialize_message(data, RiseControllerState) == msg
    assert data == wire.encode_controller_state(msg)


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

MESSAGES = [AttitudeState, AttitudeReference, RiseControllerState, ServoCommand]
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
