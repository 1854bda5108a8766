"""What the live Foxglove server serves: its channels and, for each stack message, the channel payload. No
ROS import (the node, heli_viz.foxglove_node, only takes the serialized bytes and hands them in here). The
payload dicts below define what is sent; heli_viz.json_text writes the same JSON without building them.

The channels carry the names of a bag's topics, so that one Foxglove layout works live and on a bag:

- `/true_state`, `/reference`, `/servo_command` and each law's internals (`/rise_state`, ...): JSON, with a
  JSON schema named as the ROS type and the message's own field names (`/true_state.eta[0]` is a plot path
  in both), decoded with heli_runtime.wire. The servo command's signature fields are left out (a 64-bit
  value does not survive a JavaScript number).
- `/pose`, `/reference_pose`: `foxglove.PoseInFrame` in JSON (the 3D panel draws it; `.pose.orientation`
  is the same path as on the bag's geometry_msgs/PoseStamped).
- `/tracking_error`: JSON, `e1 = eta_r - eta` per axis from the true state and the reference of the same
  stamp; live only (a bag has the controller's own e1 in `/rise_state`, from the measured state).
- `/diagnostics`, `/parameter_events`: the CDR bytes as they come, with their ROS 2 definitions
  (`ros2msg`): the Diagnostics panels and the raw-message panel read them as from a bag.

The 500 Hz streams are thinned to `rate`: a sample is sent when its stamp is the first in a new period of
1/rate (by integer ns), so a lockstep run sends the same samples every time, those of ticks 0, n, 2n, ...;
the poses come thinned already (their publishers' pose_rate) and are thinned further by a lower rate. A
channel no client subscribes to costs a stamp read, nothing else. The log time of a stream's message is its
stamp; that of a diagnostics or parameter message the newest stream stamp seen (in lockstep the simulated
clock, as the bag's log times).
"""

import json
import struct
from typing import NamedTuple

from heli_runtime.attitude_pose import quaternion_to_euler
from heli_runtime.msg_layout import LAYOUTS
from heli_runtime.wire import Codec, WireFormatError  # Codec: the reader wire's decoders are made from

NS_PER_S = 1_000_000_000
STATE_TYPE = 'heli_msgs/msg/AttitudeState'
REFERENCE_TYPE = 'heli_msgs/msg/AttitudeReference'
COMMAND_TYPE = 'heli_msgs/msg/ServoCommand'
POSE_SCHEMA = 'foxglove.PoseInFrame'
TRACKING_ERROR_SCHEMA = 'heli.TrackingError'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
PARAMETER_EVENT_TYPE = 'rcl_interfaces/msg/ParameterEvent'
# The signed streams' signature fields: not plottable (64-bit), of no use in a viewer; link_id is kept.
SIGNATURE_OMITTED = ('signature', 'signature_timestamp')

# Relative names, as heli_runtime.topics and heli_runtime.pose_publisher spell them (a test compares).
TRUE_STATE, REFERENCE, SERVO_COMMAND = 'true_state', 'reference', 'servo_command'
POSE, REFERENCE_POSE, TRACKING_ERROR = 'pose', 'reference_pose', 'tracking_error'
DIAGNOSTICS, PARAMETER_EVENTS = '/diagnostics', '/parameter_events'


class ChannelSpec(NamedTuple):
    """One channel: its topic (relative, as subscribed; the node resolves it), message encoding ('json' or
    'cdr'), schema name, schema encoding ('jsonschema' or 'ros2msg') and, for JSON, the schema itself."""

    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema: dict = None


# ----- JSON schemas --------------------------------------------------------------------------------------

_NUMBER = {'type': 'number'}
_INTEGER = {'type': 'integer'}
_TIME = {'type': 'object', 'properties': {'sec': _INTEGER, 'nanosec': _INTEGER}}
_HEADER = {'type': 'object', 'properties': {'stamp': _TIME, 'frame_id': {'type': 'string'}}}


def _array(size):
    return {'type': 'array', 'items': _NUMBER, 'minItems': size, 'maxItems': size}


def _field_schema(field):
    if field.kind == 'array':
        return _array(field.size)
    if field.kind == 'time':
        return _TIME
    return _NUMBER if field.codes[0][0] in 'df' else ({'type': 'boolean'} if field.codes[0][0] == '?' else _INTEGER)


def message_schema(type_name, omit=()):
    """The JSON schema of a heli_msgs message as this server sends it: its fields, under their names."""
    layout = LAYOUTS[type_name]
    props = {'header': _HEADER}
    props.update((f.name, _field_schema(f)) for f in layout.body if f.name not in omit)
    return {'title': type_name, 'type': 'object', 'properties': props}


def pose_schema():
    """foxglove.PoseInFrame's JSON schema (timestamp as sec and nsec, as Foxglove's JSON messages write it)."""
    xyz = {k: _NUMBER for k in 'xyz'}
    return {'title': POSE_SCHEMA, 'type': 'object', 'properties': {
        'timestamp': {'type': 'object', 'properties': {'sec': _INTEGER, 'nsec': _INTEGER}},
        'frame_id': {'type': 'string'},
        'pose': {'type': 'object', 'properties': {
            'position': {'type': 'object', 'properties': xyz},
            'orientation': {'type': 'object', 'properties': {**xyz, 'w': _NUMBER}}}}}}


def tracking_error_schema():
    return {'title': TRACKING_ERROR_SCHEMA, 'type': 'object', 'description': 'e1 = eta_r - eta, rad',
            'properties': {'header': _HEADER, 'e1': _array(3)}}


def channel_specs(law_states):
    """Every channel, in order; `law_states`: {relative topic: message type} of the laws' internals."""
    specs = [ChannelSpec(TRUE_STATE, 'json', STATE_TYPE, 'jsonschema', message_schema(STATE_TYPE, SIGNATURE_OMITTED)),
             ChannelSpec(REFERENCE, 'json', REFERENCE_TYPE, 'jsonschema',
                         message_schema(REFERENCE_TYPE, SIGNATURE_OMITTED)),
             ChannelSpec(SERVO_COMMAND, 'json', COMMAND_TYPE, 'jsonschema',
                         message_schema(COMMAND_TYPE, SIGNATURE_OMITTED))]
    specs += [ChannelSpec(topic, 'json', type_name, 'jsonschema', message_schema(type_name))
              for topic, type_name in law_states.items()]
    specs += [ChannelSpec(POSE, 'json', POSE_SCHEMA, 'jsonschema', pose_schema()),
              ChannelSpec(REFERENCE_POSE, 'json', POSE_SCHEMA, 'jsonschema', pose_schema()),
              ChannelSpec(TRACKING_ERROR, 'json', TRACKING_ERROR_SCHEMA, 'jsonschema', tracking_error_schema()),
              ChannelSpec(DIAGNOSTICS, 'cdr', DIAGNOSTICS_TYPE, 'ros2msg'),
              ChannelSpec(PARAMETER_EVENTS, 'cdr', PARAMETER_EVENT_TYPE, 'ros2msg')]
    return specs


# ----- payloads ------------------------------------------------------------------------------------------

def _dumps(payload):
    return json.dumps(payload, separators=(',', ':')).encode('utf-8')


def _plan(type_name, omit):
    """(name, kind, first index, size) of each field sent, indices into the codec's flat values."""
    plan, index = [], 2                                  # values[0:2]: the header's stamp
    for field in LAYOUTS[type_name].body:
        if field.name not in omit:
            plan.append((field.name, field.kind, index, field.size))
        index += field.size
    return tuple(plan)


_READERS = {}   # (type name, omitted fields) -> (codec, plan)


def message_payload(type_name, data, omit=()):
    """The JSON-ready dict of the serialized heli_msgs message `data` of `type_name`: its header, then each
    field but `omit` under its name (float64 arrays as lists of floats, which JSON carries exactly; a
    builtin_interfaces/Time as sec and nanosec). WireFormatError when `data` is not such a message."""
    reader = _READERS.get((type_name, omit))
    if reader is None:
        reader = _READERS[type_name, omit] = (Codec(LAYOUTS[type_name]), _plan(type_name, omit))
    header, values = reader[0].fields(data)
    payload = {'header': {'stamp': {'sec': values[0], 'nanosec': values[1]}, 'frame_id': header.frame_id}}
    for name, kind, index, size in reader[1]:
        if kind == 'array':
            payload[name] = list(values[index:index + size])
        elif kind == 'time':
            payload[name] = {'sec': values[index], 'nanosec': values[index + 1]}
        else:
            payload[name] = values[index]
    return payload


def decode_pose(data):
    """(stamp ns, frame_id, position (3), orientation x, y, z, w) of a serialized geometry_msgs/PoseStamped;
    either byte order, XCDR1 or 2 (WireFormatError when it is none)."""
    kinds = {b'\x00\x00': ('>', 8), b'\x00\x01': ('<', 8), b'\x00\x06': ('>', 4), b'\x00\x07': ('<', 4)}
    try:
        order, largest = kinds[bytes(data[0:2])]
        sec, nanosec, length = struct.unpack_from(order + 'iII', data, 4)
        end = 12 + length                                    # counted from after the 4-byte header
        frame_id = bytes(data[16:16 + max(length - 1, 0)]).decode('utf-8')
        values = struct.unpack_from(order + '7d', data, 4 + end + (-end % largest))
    except (KeyError, struct.error, UnicodeDecodeError) as exc:
        raise WireFormatError(f'geometry_msgs/msg/PoseStamped: {len(data)} bytes, not a pose ({exc})') from None
    return sec * NS_PER_S + nanosec, frame_id, values[:3], values[3:]


def pose_payload(stamp_ns, frame_id, position, orientation):
    """foxglove.PoseInFrame's JSON message of a pose."""
    sec, nsec = divmod(stamp_ns, NS_PER_S)
    return {'timestamp': {'sec': sec, 'nsec': nsec}, 'frame_id': frame_id,
            'pose': {'position': dict(zip('xyz', map(float, position))),
                     'orientation': dict(zip('xyzw', map(float, orientation)))}}


def pose_attitude(payload):
    """eta (phi, theta, psi) of a pose_payload's orientation."""
    q = payload['pose']['orientation']
    return tuple(float(v) for v in quaternion_to_euler((q['x'], q['y'], q['z'], q['w'])))


def tracking_error_payload(header, eta, eta_r):
    """e1 = eta_r - eta per axis, rad, under the header (a dict, message_payload's form) of the state."""
    return {'header': header, 'e1': [float(r) - float(a) for r, a in zip(eta_r, eta)]}


class Decimator:
    """Whether a sample stamped `stamp_ns` opens a new period of `period_ns` (0: every sample): the first
    sample of each period [k p, (k + 1) p) by its stamp, a later or repeated one of the same period not."""

    __slots__ = ('period', '_next')

    def __init__(self, period_ns):
        self.period = int(period_ns)
        self._next = None

    def due(self, stamp_ns):
        if self.period <= 0:
            return True
        if self._next is not None and stamp_ns < self._next:
            return False
        self._next = (stamp_ns // self.period + 1) * self.period
        return True


def period_ns(rate):
    """The decimation period of `rate` Hz, integer ns; 0 (every sample) for rate 0."""
    return 0 if rate <= 0 else round(NS_PER_S / rate)
