"""The JSON text of the live server's one computed channel, e1 (`/tracking_error`), written directly: the
text `json.dumps(payload, separators=(',', ':'))` gives for heli_viz.channels.tracking_error_payload (a
test compares them), without the dict and the encoder's walk over it; and the reader of the state and the
reference it is computed from. No ROS import.
"""

import json

from heli_runtime.msg_layout import LAYOUTS
from heli_runtime.wire import Codec  # the reader heli_runtime.wire makes its decoders from

_NON_FINITE = {'nan': 'NaN', 'inf': 'Infinity', '-inf': '-Infinity'}   # json's words for them


def float_text(value):
    text = repr(value)
    return _NON_FINITE.get(text, text) if 'n' in text else text    # a finite float's repr has no 'n'


def floats_text(values):
    """A JSON array of floats."""
    text = ','.join(map(repr, values))
    if 'n' in text:
        text = ','.join(map(float_text, values))
    return f'[{text}]'


class MessageText:
    """A heli_msgs message type's reader (`read`: the Header and flat values of its serialized bytes, as
    heli_runtime.wire's codec gives them; `index`: each field's first index into the values) and the JSON
    text of its header (`header_text`)."""

    def __init__(self, type_name):
        layout = LAYOUTS[type_name]
        self.read = Codec(layout).fields
        self.index = {}                                  # field name -> its first index into the values
        index = 2                                        # values[0:2]: the header's stamp
        for field in layout.body:
            self.index[field.name] = index
            index += field.size
        self._frames = {}                                # frame_id -> its JSON string

    def header_text(self, header, values):
        """The header's JSON object: {"stamp": {"sec", "nanosec"}, "frame_id"}."""
        frame = self._frames.get(header.frame_id)
        if frame is None:
            frame = self._frames[header.frame_id] = json.dumps(header.frame_id)
        return f'{{"stamp":{{"sec":{values[0]},"nanosec":{values[1]}}},"frame_id":{frame}}}'


def tracking_error_text(header_text, eta, eta_r):
    """The JSON bytes of heli_viz.channels.tracking_error_payload."""
    return f'{{"header":{header_text},"e1":{floats_text([float(r) - float(a) for r, a in zip(eta_r, eta)])}}}' \
        .encode('utf-8')
