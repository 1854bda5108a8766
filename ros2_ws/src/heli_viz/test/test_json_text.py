"""The live server's JSON text (heli_viz.json_text) is byte for byte the json.dumps of heli_viz.channels'
payload dicts: states, references, commands, each law's internals, poses and e1, with the values that
json writes in words (NaN, Infinity), signed zeros, a frame id that needs escaping, and arrays that hold
still from one message to the next (their text reused) or change."""

import math

import pytest

from heli_runtime import wire
from heli_runtime.attitude_pose import PoseEncoder

from heli_viz import channels as ch
from heli_viz.json_text import MessageText, PoseText, tracking_error_text

MS = 1_000_000
ODD = (0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, -2.5e17, 1 / 3)


def _text(message_text, data):
    header, values = message_text.read(data)
    return message_text.text(message_text.header_text(header, values), values)


def _state(stamp_ns, eta, eta_dot, frame_id='world'):
    sample = wire.StateSample.blank(frame_id)
    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    sample.eta, sample.eta_dot, sample.tick, sample.status = tuple(eta), tuple(eta_dot), 7, 1
    return wire.encode_state(sample)


@pytest.mark.parametrize('frame_id', ['world', 'bödy "frame"\\'])
def test_a_state_s_text_is_its_payload_s_json(frame_id):
    text = MessageText(ch.STATE_TYPE)
    # The same eta twice (its text reused), then a signed zero where a zero was, then other values.
    etas = [(0.1, 0.2, 0.3), (0.1, 0.2, 0.3), (0.0, 0.2, 0.3), (-0.0, 0.2, 0.3), ODD[2:5], ODD[5:8]]
    for k, eta in enumerate(etas):
        data = _state(k * 2 * MS + 3_000_000_000, eta, ODD[k % 6:k % 6 + 3], frame_id)
        assert _text(text, data) == ch._dumps(ch.message_payload(ch.STATE_TYPE, data)), eta


def test_a_reference_and_a_command_s_text_are_their_payloads_json():
    text = MessageText(ch.REFERENCE_TYPE)
    for k in range(3):
        data = wire.reference_bytes('world', k * MS, [*ODD, float(k)])
        assert _text(text, data) == ch._dumps(ch.message_payload(ch.REFERENCE_TYPE, data))
    sample = wire.CommandSample.blank('base_link')
    sample.delta_lon, sample.delta_lat, sample.delta_ped = 0.5, -0.0, math.nan
    sample.measurement_stamp, sample.measurement_tick = wire.Stamp(1, 2), 7
    sample.signature, sample.signature_timestamp, sample.mode = 2**64 - 1, 2**63, 1
    data = wire.encode_command(sample)
    text = MessageText(ch.COMMAND_TYPE, ch.SIGNATURE_OMITTED)
    assert _text(text, data) == ch._dumps(ch.message_payload(ch.COMMAND_TYPE, data, ch.SIGNATURE_OMITTED))
    assert b'signature' not in _text(text, data)


@pytest.mark.parametrize('type_name', ['heli_msgs/msg/RiseControllerState', 'heli_msgs/msg/SuperTwistingState'])
def test_each_law_state_s_text_is_its_payload_s_json(type_name):
    text = MessageText(type_name)
    size = 3 * len(wire.state_field_names(type_name))
    for k in range(4):                            # gains that hold still, internals that change
        values = [float(i) if i >= size // 2 else 0.1 * i * k for i in range(size)]
        data = wire.controller_state_bytes('', k * 2 * MS, k, 5 * MS, values, type_name)
        assert _text(text, data) == ch._dumps(ch.message_payload(type_name, data))


def test_a_pose_s_and_e1_s_text_are_their_payloads_json():
    text = PoseText()
    for k, eta in enumerate([(0.3, -0.4, 2.5), (0.3, -0.4, 2.5), (0.0, -0.0, 1.0)]):
        pose = ch.decode_pose(PoseEncoder('world').encode(k * 20 * MS + 12_000_000_000, eta))
        assert text.text(*pose) == ch._dumps(ch.pose_payload(*pose))
    header = {'stamp': {'sec': 1, 'nanosec': 2}, 'frame_id': 'world'}
    header_text = ch._dumps(header).decode()
    for eta, eta_r in (((0.1, 0.2, 0.3), (0.15, 0.1, 0.3)), (ODD[2:5], ODD[5:8])):
        assert tracking_error_text(header_text, eta, eta_r) == ch._dumps(ch.tracking_error_payload(header, eta, eta_r))
