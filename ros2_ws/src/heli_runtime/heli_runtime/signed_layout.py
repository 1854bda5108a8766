"""The canonical byte layout that heli_runtime.signing signs, one rule for every signed message type. No ROS.

A signed type is a heli_msgs message whose .msg file ends with the three authentication fields
`uint8 link_id`, `uint64 signature_timestamp`, `uint64 signature` (ServoCommand, AttitudeState,
AttitudeReference). Its layout is derived from the .msg file (heli_runtime.msg_layout), so a field added
to the message is signed without an edit here:

    tag || pack('<iI' + codes of every field but `signature`, stamp, fields..., link_id, timestamp)
        || uint16 length of header.frame_id (little-endian) || frame_id as UTF-8

The tag is `heli/<Type>/v<SIGNING_VERSION>` and a NUL, so that a signature over one type can never be taken
for another's, nor for an older layout's. Little-endian, fixed widths, no padding, the one variable-length
field last with its length: two different samples never share a layout.

`content` (the layout's values before link_id: the stamp's sec and nanosec, then the body's values in
declaration order) is read from a message, or taken straight from a decoded wire tuple (heli_runtime.wire
`fields`: the same values in the same order, then link_id, signature_timestamp, signature).
"""

import struct

from heli_runtime.msg_layout import LAYOUTS
from heli_runtime.wire import compile_function

# Version of the layout rule (each type's tag carries it): 3, the layout derived from the .msg file for
# every signed type (2 was ServoCommand's own layout, with its reference_stamp).
SIGNING_VERSION = 3
SIGNED_FIELDS = (('link_id', 'uint8'), ('signature_timestamp', 'uint64'), ('signature', 'uint64'))
COMMAND_TYPE = 'heli_msgs/msg/ServoCommand'
STATE_TYPE = 'heli_msgs/msg/AttitudeState'
REFERENCE_TYPE = 'heli_msgs/msg/AttitudeReference'
SIGNED_TYPES = (COMMAND_TYPE, STATE_TYPE, REFERENCE_TYPE)


class SignedLayout:
    """The signed layout of one message type (`type_name`, a key of heli_runtime.msg_layout.LAYOUTS)."""

    def __init__(self, type_name):
        layout = LAYOUTS.get(type_name)
        if layout is None:
            raise ValueError(f'type_name: no heli_msgs message {type_name!r} (known: {", ".join(sorted(LAYOUTS))})')
        tail = tuple((f.name, f.type) for f in layout.fields[-3:])
        if tail != SIGNED_FIELDS:
            wanted = ', '.join(f'{t} {n}' for n, t in SIGNED_FIELDS)
            raise ValueError(f'type_name: {type_name} does not end with the fields {wanted} ({layout.path}), '
                             f'so it cannot be signed')
        self.type_name = type_name
        self.name = type_name.rsplit('/', 1)[-1]
        self.tag = f'heli/{self.name}/v{SIGNING_VERSION}\0'.encode()
        signed = layout.body[:-1]                      # every field but the signature itself
        self.format = '<iI' + ''.join(f'{count}{code}' for field in signed for code, count in field.codes)
        self.pack = struct.Struct(self.format).pack
        self.content = _content_reader(self.name, layout.body[:-3])

    def layout(self, msg, link_id=None, timestamp=None):
        """The canonical bytes of `msg` (any object with the message's attributes) signed as `link_id` at
        `timestamp` (default: the message's own link_id and signature_timestamp)."""
        link_id = msg.link_id if link_id is None else link_id
        timestamp = msg.signature_timestamp if timestamp is None else timestamp
        return self.tag + self.pack(*self.content(msg), link_id, timestamp) + frame_bytes(msg.header.frame_id)


def frame_bytes(frame_id):
    """The layout's end: the frame id as UTF-8 with its 2-byte length prefix."""
    frame = frame_id.encode('utf-8')
    return struct.pack('<H', len(frame)) + frame


def _content_reader(name, fields):
    """`content(msg)`: the tuple of the stamp's sec and nanosec, then the values of `fields` of `msg` in
    order (a Time as sec, nanosec; a float64[N] as its N values). Straight-line code made from the layout,
    as heli_runtime.wire's encoders: a loop over the fields per sample costs more."""
    lines = [f'def content_{name}(msg):', '    stamp = msg.header.stamp']
    values = ['stamp.sec', 'stamp.nanosec']
    for i, field in enumerate(fields):
        if field.kind == 'scalar':
            values.append(f'msg.{field.name}')
            continue
        lines.append(f'    f{i} = msg.{field.name}')
        values += [f'f{i}.sec', f'f{i}.nanosec'] if field.kind == 'time' else [f'f{i}[{j}]' for j in range(field.size)]
    lines.append(f"    return ({', '.join(values)},)")
    return compile_function(f'content_{name}', lines, {}, f'The signed values of a {name} before its link id.')


_LAYOUTS = {}


def signed_layout(type_name):
    """The SignedLayout of `type_name`, made once."""
    layout = _LAYOUTS.get(type_name)
    if layout is None:
        layout = _LAYOUTS[type_name] = SignedLayout(type_name)
    return layout
