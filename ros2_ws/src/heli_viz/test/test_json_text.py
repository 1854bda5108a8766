"""The live server's e1 text (heli_viz.json_text) is byte for byte the json.dumps of heli_viz.channels'
tracking_error_payload, with the values that json writes in words (NaN, Infinity), signed zeros and a frame
id that needs escaping; its header is the state's, as MessageText reads it."""

import json
import math

import pytest

from heli_runtime import wire

from heli_viz import channels as ch
from heli_viz.json_text import MessageText, tracking_error_text

MS = 1_000_000
ODD = (0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, -2.5e17, 1 / 3)


def _state(stamp_ns, eta, frame_id='world'):
    sample = wire.StateSample.blank(frame_id)
    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    sample.eta, sample.eta_dot, sample.tick, sample.status = tuple(eta), (0.0, 0.0, 0.0), 7, 0
    return wire.encode_state(sample)


@pytest.mark.parametrize('frame_id', ['world', 'bödy "frame"\\'])
def test_e1_s_text_is_its_payload_s_json_under_the_state_s_header(frame_id):
    text = MessageText(ch.STATE_TYPE)
    for k, (eta, eta_r) in enumerate((((0.1, 0.2, 0.3), (0.15, 0.1, 0.3)), (ODD[2:5], ODD[5:8]),
                                      ((0.0, -0.0, 1.0), (-0.0, 0.0, 1.0)))):
        header, values = text.read(_state(k * 2 * MS + 3_000_000_000, eta, frame_id))
        header_text = text.header_text(header, values)
        assert json.loads(header_text) == {'stamp': {'sec': 3, 'nanosec': k * 2 * MS}, 'frame_id': frame_id}
        assert values[text.index['eta']:text.index['eta'] + 3] == eta or math.isnan(eta[0])
        payload = ch.tracking_error_payload(json.loads(header_text), eta, eta_r)
        assert tracking_error_text(header_text, eta, eta_r) == ch._dumps(payload)
