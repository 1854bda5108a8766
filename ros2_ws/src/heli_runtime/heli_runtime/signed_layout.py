"""What heli_runtime.signing signs of a sample: its serialized bytes. No ROS.

A signed type is a heli_msgs message whose .msg file ends with the three authentication fields
`uint8 link_id`, `uint64 signature_timestamp`, `uint64 signature` (ServoCommand, AttitudeState,
AttitudeReference). The signature is the keyed MAC of

    tag || the sample's serialized bytes before its signature field

that is every byte of the CDR sample but its last 8: the encapsulation header, header.stamp, the frame id
with its length, every field in declaration order, link_id and signature_timestamp, and the padding
between them. The signature is the sample's last 8 bytes and the timestamp the 8 before them (two 8-byte
fields that end the message, with no padding between them in any CDR encoding). A field added to a
message is therefore signed without an edit here.

The tag is `heli/<Type>/v<SIGNING_VERSION>` and a NUL, so that a signature over one type can never be taken
for another's, nor for an older layout's.

The signed bytes are those the writer sends and the reader receives, unchanged by DDS and by a bag.
A writer must produce them with heli_runtime.wire's encoders, whose padding bytes are zero: rmw's own
serialization of a typed message leaves its padding unset, so the same values may serialize to other
bytes there. `SignedLayout.encode` is that encoder for the type.
"""

from heli_runtime.msg_layout import LAYOUTS
from heli_runtime.wire import ENCODERS

# Version of the signing rule (each type's tag carries it): 4, the serialized sample up to its signature.
SIGNING_VERSION = 4
SIGNED_FIELDS = (('link_id', 'uint8'), ('signature_timestamp', 'uint64'), ('signature', 'uint64'))
COMMAND_TYPE = 'heli_msgs/msg/ServoCommand'
STATE_TYPE = 'heli_msgs/msg/AttitudeState'
REFERENCE_TYPE = 'heli_msgs/msg/AttitudeReference'
SIGNED_TYPES = (COMMAND_TYPE, STATE_TYPE, REFERENCE_TYPE)
SIGNATURE_BYTES = 8          # the signature field, the sample's last bytes
TIMESTAMP_END = 8            # signature_timestamp ends where the signature begins
TIMESTAMP_START = 16         # ... and begins 16 bytes before the sample's end


class SignedLayout:
    """The signed bytes of one message type (`type_name`, a key of heli_runtime.msg_layout.LAYOUTS)."""

    def __init__(self, type_name):
        layout = LAYOUTS.get(type_name)
        if layout is None:
            raise ValueError(f'type_name: no heli_msgs message {type_name!r} (known: {", ".join(sorted(LAYOUTS))})')
        tail = tuple((f.name, f.type) for f in layout.fields[-3:])
        if tail != SIGNED_FIELDS or type_name not in ENCODERS:
            wanted = ', '.join(f'{t} {n}' for n, t in SIGNED_FIELDS)
            raise ValueError(f'type_name: {type_name} does not end with the fields {wanted} ({layout.path}), '
                             f'so it cannot be signed')
        self.type_name = type_name
        self.name = type_name.rsplit('/', 1)[-1]
        self.tag = f'heli/{self.name}/v{SIGNING_VERSION}\0'.encode()
        self.encode = ENCODERS[type_name]

    def signed_bytes(self, msg):
        """The bytes whose MAC is the signature of `msg` (any object with the message's attributes, an
        rclpy message too) as heli_runtime.wire serializes it: the tag, then the serialized sample but its
        signature."""
        return self.tag + self.encode(msg)[:-SIGNATURE_BYTES]


_LAYOUTS = {}


def signed_layout(type_name):
    """The SignedLayout of `type_name`, made once."""
    layout = _LAYOUTS.get(type_name)
    if layout is None:
        layout = _LAYOUTS[type_name] = SignedLayout(type_name)
    return layout
