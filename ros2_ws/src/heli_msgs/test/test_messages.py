"""Every heli_msgs message imports and survives a round trip through rclpy's CDR serialization with
all its fields intact (headers, stamps, fixed arrays, constants)."""

import math

import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message

from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand


def _stamp(sec, nanosec):
    return Time(sec=sec, nanosec=nanosec)


def _filled(msg_class):
    msg = msg_class()
    msg.header.stamp = _stamp(12, 345_678_901)
    msg.header.frame_id = 'world'
    value = 0.125
    for name, kind in msg_class.get_fields_and_field_types().items():
        if name == 'header':
            continue
        if kind.startswith('double['):
            setattr(msg, name, [value, -2.5 * value, math.pi * value])
            value += 0.5
        elif kind == 'double':
            setattr(msg, name, -value)
            value += 0.25
        elif kind == 'uint64':
            setattr(msg, name, 2 ** 40 + 7)
        elif kind == 'uint8':
            setattr(msg, name, 1)
        elif kind == 'builtin_interfaces/Time':
            setattr(msg, name, _stamp(3, 999_999_999))
        else:
            raise AssertionError(f'{msg_class.__name__}.{name}: type {kind} not covered by this test')
    return msg


@pytest.mark.parametrize('msg_class', [AttitudeState, ServoCommand, AttitudeReference, RiseControllerState])
def test_round_trip_keeps_every_field(msg_class):
    original = _filled(msg_class)
    data = serialize_message(original)
    assert isinstance(data, bytes) and len(data) > 16
    back = deserialize_message(data, msg_class)
    assert back == original
    for name in msg_class.get_fields_and_field_types():
        a, b = getattr(original, name), getattr(back, name)
        assert (list(a) == list(b)) if hasattr(a, '__len__') and not isinstance(a, str) else a == b, name


def test_constants_and_header_fields():
    assert (AttitudeState.STATUS_OK, AttitudeState.STATUS_CRASHED) == (0, 1)
    assert (ServoCommand.MODE_ACTIVE, ServoCommand.MODE_NEUTRAL) == (0, 1)
    for msg_class in (AttitudeState, ServoCommand, AttitudeReference, RiseControllerState):
        assert msg_class.get_fields_and_field_types()['header'] == 'std_msgs/Header'
    assert AttitudeState.get_fields_and_field_types()['eta'] == 'double[3]'
    assert RiseControllerState.get_fields_and_field_types()['t0'] == 'builtin_interfaces/Time'

