"""What the live Foxglove server serves: its channels and, for each stack message, the channel payload. No
ROS import (the node, heli_viz.foxglove_node, only takes the serialized bytes and hands them in here).

The channels carry the names of a bag's topics, and the same messages, so that one Foxglove layout works
live and on a bag:

- `/true_state`, `/reference`, `/servo_command`, each law's internals (`/rise_state`, ...), `/pose`,
  `/reference_pose`, `/diagnostics`, `/parameter_events`: the CDR bytes as the stack published them, with
  their ROS 2 definitions (`ros2msg`), as a bag holds them (`/true_state.eta[0]` is a plot path in both;
  the 3D panel draws the geometry_msgs/PoseStamped poses). Nothing is decoded or written for them but the
  stamp.
- `/tracking_error`: JSON, `e1 = eta_r - eta` per axis from the true state and the reference of the same
  stamp; live only (a bag has the controller's own e1 in `/rise_state`, from the measured state).

The 500 Hz streams are thinned to `rate`: a sample is sent when its stamp is the first in a new period of
1/rate (by integer ns), so a lockstep run sends the same samples every time, those of ticks 0, n, 2n, ...;
the poses come thinned already (their publishers' pose_rate) and are thinned further by a lower rate. A
channel no client subscribes to costs a stamp read, nothing else. The log time of a stream's message is its
stamp; that of a diagnostics or parameter message the newest stream stamp seen (in lockstep the simulated
clock, as the bag's log times).
"""

import json
from typing import NamedTuple

NS_PER_S = 1_000_000_000
STATE_TYPE = 'heli_msgs/msg/AttitudeState'
REFERENCE_TYPE = 'heli_msgs/msg/AttitudeReference'
COMMAND_TYPE = 'heli_msgs/msg/ServoCommand'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
TRACKING_ERROR_SCHEMA = 'heli.TrackingError'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
PARAMETER_EVENT_TYPE = 'rcl_interfaces/msg/ParameterEvent'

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


def tracking_error_schema():
    return {'title': TRACKING_ERROR_SCHEMA, 'type': 'object', 'description': 'e1 = eta_r - eta, rad',
            'properties': {'header': _HEADER, 'e1': _array(3)}}


def channel_specs(law_states):
    """Every channel, in order; `law_states`: {relative topic: message type} of the laws' internals."""
    passed = [(TRUE_STATE, STATE_TYPE), (REFERENCE, REFERENCE_TYPE), (SERVO_COMMAND, COMMAND_TYPE),
              *law_states.items(), (POSE, POSE_TYPE), (REFERENCE_POSE, POSE_TYPE)]
    specs = [ChannelSpec(topic, 'cdr', type_name, 'ros2msg') for topic, type_name in passed]
    specs += [ChannelSpec(TRACKING_ERROR, 'json', TRACKING_ERROR_SCHEMA, 'jsonschema', tracking_error_schema()),
              ChannelSpec(DIAGNOSTICS, 'cdr', DIAGNOSTICS_TYPE, 'ros2msg'),
              ChannelSpec(PARAMETER_EVENTS, 'cdr', PARAMETER_EVENT_TYPE, 'ros2msg')]
    return specs


# ----- payloads ------------------------------------------------------------------------------------------

def _dumps(payload):
    return json.dumps(payload, separators=(',', ':')).encode('utf-8')


def tracking_error_payload(header, eta, eta_r):
    """e1 = eta_r - eta per axis, rad, under the header of the state (a dict: {'stamp': {'sec', 'nanosec'},
    'frame_id'})."""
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

    def would_take(self, stamp_ns):
        """Whether `due(stamp_ns)` would be True now, without taking the sample."""
        return self.period <= 0 or self._next is None or stamp_ns >= self._next


def period_ns(rate):
    """The decimation period of `rate` Hz, integer ns; 0 (every sample) for rate 0."""
    return 0 if rate <= 0 else round(NS_PER_S / rate)
