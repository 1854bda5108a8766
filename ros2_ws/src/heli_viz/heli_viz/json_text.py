"""The JSON text of the live server's payloads, written directly: the text `json.dumps(payload,
separators=(',', ':'))` gives for heli_viz.channels' payload dicts (a test compares them), without the dict
and the encoder's walk over it. No ROS import.

Writing the floats is most of the cost (Python's float repr, which is what json writes for a finite
float), so an array whose values equal the previous message's of the same field reuses its text: the
gains of the controller's internals, the pose's position, and anything else that holds still.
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


class _Arrays:
    """The text of each float array field, kept with its values for the next message."""

    __slots__ = ('last',)

    def __init__(self):
        self.last = {}

    def text(self, key, values):
        kept = self.last.get(key)
        # Equal values write the same text, but for zeros (0.0 == -0.0) and NaN (never equal).
        if kept is not None and kept[0] == values and 0.0 not in values:
            return kept[1]
        text = floats_text(values)
        self.last[key] = (values, text)
        return text


class MessageText:
    """A heli_msgs message type's reader (`read`: the Header and flat values of its serialized bytes, as
    heli_runtime.wire's codec gives them) and writer (`text`: the JSON bytes of
    heli_viz.channels.message_payload of the same message, the fields in `omit` left out)."""

    def __init__(self, type_name, omit=()):
        layout = LAYOUTS[type_name]
        self.read = Codec(layout).fields
        self.index = {}                                  # field name -> its first index into the values
        self._plan = []
        index = 2                                        # values[0:2]: the header's stamp
        for field in layout.body:
            self.index[field.name] = index
            code = field.codes[0][0]
            kind = field.kind if field.kind == 'time' or (field.kind == 'array' and code in 'df') else \
                'float' if code in 'df' else 'bool' if code == '?' else 'other'
            if field.name not in omit:
                self._plan.append((f',"{field.name}":', kind, index, field.size))
            index += field.size
        self._arrays = _Arrays()
        self._frames = {}                                # frame_id -> its JSON string

    def header_text(self, header, values):
        """The header's JSON object, as message_payload's 'header'."""
        frame = self._frames.get(header.frame_id)
        if frame is None:
            frame = self._frames[header.frame_id] = json.dumps(header.frame_id)
        return f'{{"stamp":{{"sec":{values[0]},"nanosec":{values[1]}}},"frame_id":{frame}}}'

    def text(self, header_text, values):
        parts = ['{"header":', header_text]
        for prefix, kind, index, size in self._plan:
            parts.append(prefix)
            if kind == 'array':
                parts.append(self._arrays.text(index, values[index:index + size]))
            elif kind == 'float':
                parts.append(float_text(values[index]))
            elif kind == 'time':
                parts.append(f'{{"sec":{values[index]},"nanosec":{values[index + 1]}}}')
            elif kind == 'bool':
                parts.append('true' if values[index] else 'false')
            else:                                        # integers, and arrays of them
                value = values[index:index + size] if size > 1 else values[index]
                parts.append(json.dumps(list(value) if size > 1 else value))
        parts.append('}')
        return ''.join(parts).encode('utf-8')


class PoseText:
    """The JSON bytes of heli_viz.channels.pose_payload (foxglove.PoseInFrame)."""

    def __init__(self):
        self._arrays = _Arrays()
        self._frames = {}

    def text(self, stamp_ns, frame_id, position, orientation):
        frame = self._frames.get(frame_id)
        if frame is None:
            frame = self._frames[frame_id] = json.dumps(frame_id)
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        x, y, z = self._arrays.text(0, tuple(map(float, position)))[1:-1].split(',')
        qx, qy, qz, qw = floats_text(tuple(map(float, orientation)))[1:-1].split(',')
        return (f'{{"timestamp":{{"sec":{sec},"nsec":{nsec}}},"frame_id":{frame},"pose":{{"position":'
                f'{{"x":{x},"y":{y},"z":{z}}},"orientation":{{"x":{qx},"y":{qy},"z":{qz},"w":{qw}}}}}}}'
                ).encode('utf-8')


def tracking_error_text(header_text, eta, eta_r):
    """The JSON bytes of heli_viz.channels.tracking_error_payload."""
    return f'{{"header":{header_text},"e1":{floats_text([float(r) - float(a) for r, a in zip(eta_r, eta)])}}}' \
        .encode('utf-8')
