"""What a bag says about itself besides its messages: the offered QoS of each topic, rosbag2's
metadata.yaml, and custom_data (the scenario, the seeds and the git revision of the run), read back as
the scenario a report needs.
"""

import json
import math
from io import StringIO
from types import SimpleNamespace

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

from heli_control.laws.registry import DEFAULT_LAW, LAWS

_RMW_DURATION_INFINITE = 2 ** 63 - 1


# ----- QoS -----------------------------------------------------------------------------------------

def _qos_time(ns):
    ns = int(ns)
    return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def qos_from_rclpy(profile):
    """rosbags Qos of an rclpy QoSProfile (an offered profile from the graph: history unknown, depth 0)."""
    def enum(kind, value):
        try:
            return kind(int(value))
        except ValueError:
            return kind.UNKNOWN
    return Qos(history=enum(QosHistory, profile.history), depth=int(profile.depth),
               reliability=enum(QosReliability, profile.reliability),
               durability=enum(QosDurability, profile.durability),
               deadline=_qos_time(profile.deadline.nanoseconds), lifespan=_qos_time(profile.lifespan.nanoseconds),
               liveliness=enum(QosLiveliness, profile.liveliness),
               liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration.nanoseconds),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def qos_reliable_volatile(depth=10):
    """The stack's stream QoS as rosbags Qos (fallback when no publisher is known)."""
    inf = _qos_time(_RMW_DURATION_INFINITE)
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, QosDurability.VOLATILE, inf, inf,
               QosLiveliness.AUTOMATIC, inf, False)


# ----- metadata.yaml -------------------------------------------------------------------------------

def write_interim_metadata(writer, mcap_name):
    """metadata.yaml of an open rosbags `writer` as it will be at close, message counts aside (zero):
    what survives a recorder killed before it could close the bag. Written to a temporary file and
    renamed, so a reader never sees half a file."""
    info = {
        'version': writer.version,
        'storage_identifier': 'mcap',
        'relative_file_paths': [mcap_name],
        'duration': {'nanoseconds': 0},
        'starting_time': {'nanoseconds_since_epoch': 0},
        'message_count': 0,
        'topics_with_message_count': [
            {'topic_metadata': {'name': c.topic, 'type': c.msgtype,
                                'serialization_format': c.ext.serialization_format,
                                'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                                'type_description_hash': c.digest},
             'message_count': 0} for c in writer.connections],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': mcap_name, 'starting_time': {'nanoseconds_since_epoch': 0},
                   'duration': {'nanoseconds': 0}, 'message_count': 0}],
        'custom_data': writer.custom_data or None,
        'ros_distro': 'rosbags',
    }
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    text = StringIO()
    yaml.dump({'rosbag2_bagfile_information': info}, text)
    tmp = writer.metapath.with_suffix('.yaml.tmp')
    tmp.write_text(text.getvalue(), 'utf8')
    tmp.replace(writer.metapath)


# ----- custom_data ---------------------------------------------------------------------------------

def scenario_custom_data(scenario, timing=None, extra=None):
    """custom_data entries describing a run: scenario (JSON), seeds (JSON), git revision, timing."""
    from heli_offline.run_outputs import git_revision
    disturbance = scenario.disturbance.describe()
    data = {
        'scenario': json.dumps(scenario.describe(), default=_json_default),
        'seeds': json.dumps({'noise': int(scenario.noise.seed), 'disturbance': disturbance.get('seed')}),
        'git_revision': git_revision(),
    }
    if timing:
        data['timing'] = timing
    data.update({k: v if isinstance(v, str) else json.dumps(v, default=_json_default)
                 for k, v in (extra or {}).items()})
    return data


def recorder_custom_data(p, extra=None):
    """The custom_data of heli_record's bag from its parameter values `p` (scenario, timing, custom_data)
    and `extra` entries: the git revision, the scenario with its seeds, the timing mode, the user's JSON
    object; a bad scenario or custom_data is a ValueError naming the parameter."""
    from heli_offline.run_outputs import git_revision
    data = {'git_revision': git_revision(), 'recorder': 'heli_record'}
    if p['scenario']:
        from heli_offline.scenario import load_scenario
        try:
            data.update(scenario_custom_data(load_scenario(p['scenario'])))
        except Exception as exc:
            raise ValueError(f'parameter scenario: {exc}') from None
    if p['timing']:
        data['timing'] = p['timing']
    if p['custom_data']:
        try:
            user = json.loads(p['custom_data'])
        except ValueError as exc:
            raise ValueError(f'parameter custom_data: not JSON: {exc}') from None
        if not isinstance(user, dict):
            raise ValueError('parameter custom_data: expected a JSON object')
        data.update(user)
    data.update(extra or {})
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()}


def _json_default(obj):
    if hasattr(obj, 'tolist'):
        return obj.tolist()
    raise TypeError(f'not JSON serialisable: {obj!r}')


class BagScenario:
    """What write_run_outputs needs of a Scenario, from the scenario description stored in a bag."""

    def __init__(self, description, control_rate=None):
        self._description = dict(description or {})
        d = self._description
        self.name = str(d.get('name', 'bag'))
        self.variant = str(d.get('variant', 'unknown'))
        # The law flown (a bag of a law this install does not know keeps its name for the titles).
        name = str(d.get('law', DEFAULT_LAW))
        self.law = LAWS.get(name) or SimpleNamespace(name=name)
        rate = d.get('control_rate', control_rate)
        self.control_rate = float(rate) if rate is not None else float('nan')
        self.metrics_window = float(d.get('metrics_window', 20.0))

    def describe(self):
        return json.loads(json.dumps(self._description))


def bag_scenario(bag, traj=None):
    """The scenario recorded in `bag`'s custom_data; without one, the control rate from `traj`'s ticks."""
    description = bag.custom_json('scenario')
    rate = None
    if description is None and traj is not None and len(traj.t) > 1:
        import numpy as np
        dt = float(np.median(np.diff(traj.t)))
        rate = 1.0 / dt if dt > 0 and math.isfinite(dt) else None
    return BagScenario(description, rate)


# ----- MCAP channel metadata ---------------------------------------------------------------------------

def channel_metadata(raw):
    """The string map of an MCAP channel record's metadata field, from its raw bytes (as the rosbags MCAP
    reader hands it over): a sequence of (uint32 little-endian length, UTF-8 key, length, value). This is
    where rosbag2 looks for `offered_qos_profiles` and `topic_type_hash`."""
    out, i = {}, 0
    while i < len(raw):
        fields = []
        for _ in range(2):
            if i + 4 > len(raw):
                raise ValueError(f'channel metadata: truncated at byte {i} of {len(raw)}')
            n = int.from_bytes(raw[i:i + 4], 'little')
            if i + 4 + n > len(raw):
                raise ValueError(f'channel metadata: a field of {n} bytes at byte {i} passes the end ({len(raw)})')
            fields.append(bytes(raw[i + 4:i + 4 + n]).decode())
            i += 4 + n
        out[fields[0]] = fields[1]
    return out

