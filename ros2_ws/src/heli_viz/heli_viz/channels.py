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

A lockstep run faster than real time would send `rate` Hz of its simulated time, 250 messages per channel
and wall second at 10x: more than a viewer draws, and the server's cost would grow with the run's speed.
So the periods of the grid also pass a `WallGate`: at most `max_wall_rate` of them per wall second (bursts
of WALL_BURST), one decision per period for every stream, so that the state, its reference, its command
and its e1 go out together or not at all. In real time at a `rate` below `max_wall_rate` the gate never
refuses a period. Which periods pass then depends on the machine's speed; each sample sent is still the
stack's own, at its own stamp.
"""

import json
import time
from collections import OrderedDict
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


# Periods a WallGate lets through at once after a pause (its token bucket's depth): the jitter of a real-time
# stream never costs a period.
WALL_BURST = 3
# Decisions a WallGate remembers (by period index): the streams of one period reach it within a tick or two.
WALL_DECISIONS_KEPT = 64


class WallGate:
    """Lets at most `max_rate` periods of the decimation grid through per second of `clock` (time.monotonic
    when None; a token bucket of WALL_BURST; 0: every period). The first stream to reach a period decides it
    for every stream."""

    __slots__ = ('rate', '_clock', '_tokens', '_at', '_decided')

    def __init__(self, max_rate, clock=None):
        self.rate = float(max_rate)
        self._clock = clock or time.monotonic
        self._tokens = float(WALL_BURST)
        self._at = None
        self._decided = OrderedDict()          # period index -> passed, the newest WALL_DECISIONS_KEPT

    def passes(self, index):
        if self.rate <= 0:
            return True
        decided = self._decided.get(index)
        if decided is not None:
            return decided
        now = self._clock()
        if self._at is not None:
            self._tokens = min(float(WALL_BURST), self._tokens + (now - self._at) * self.rate)
        self._at = now
        decided = self._tokens >= 1.0
        if decided:
            self._tokens -= 1.0
        self._decided[index] = decided
        if len(self._decided) > WALL_DECISIONS_KEPT:
            self._decided.popitem(last=False)
        return decided

    def refused(self, index):
        """Whether period `index` was decided against (an undecided one is not)."""
        return self._decided.get(index) is False


class Decimator:
    """Whether a sample stamped `stamp_ns` opens a new period of `period_ns` (0: every sample): the first
    sample of each period [k p, (k + 1) p) by its stamp, a later or repeated one of the same period not;
    with a `gate` (WallGate), only in a period the gate lets through."""

    __slots__ = ('period', '_next', 'gate')

    def __init__(self, period_ns, gate=None):
        self.period = int(period_ns)
        self._next = None
        self.gate = gate

    def due(self, stamp_ns):
        if self.period <= 0:
            return True
        if self._next is not None and stamp_ns < self._next:
            return False
        index = stamp_ns // self.period
        self._next = (index + 1) * self.period
        return self.gate is None or self.gate.passes(index)

    def would_take(self, stamp_ns):
        """Whether `due(stamp_ns)` could be True now, without taking the sample (a period the gate has not
        decided yet could be)."""
        if self.period <= 0:
            return True
        if self._next is not None and stamp_ns < self._next:
            return False
        return self.gate is None or not self.gate.refused(stamp_ns // self.period)


def period_ns(rate):
    """The decimation period of `rate` Hz, integer ns; 0 (every sample) for rate 0."""
    return 0 if rate <= 0 else round(NS_PER_S / rate)
