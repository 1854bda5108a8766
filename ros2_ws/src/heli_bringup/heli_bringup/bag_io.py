"""rosbag2 bags (MCAP storage, format version 9: Jazzy's) of the heli stack, through PyPI `rosbags`.

No rclpy node or context here: writing (`BagWriter`), reading (`open_bag` -> `Bag`), the message types
(`typestore`: the Jazzy store plus heli_msgs registered from the .msg files found through the ament
index), and a bag turned into the `Trajectory` that metrics and figures read (`read_trajectory`), built
the way the one-process harness builds it, so that a bag's report equals the run's own.

Robustness on a killed recorder: the MCAP is written in chunks of at most `chunk_size` bytes (and at most
`max_chunk_age` seconds, the recorder closes older ones), each flushed to the file when closed; the
metadata.yaml is written as soon as the bag opens and again whenever a topic is added, so a recording
killed with SIGKILL keeps its custom data, topics, types, hashes and QoS, and every completed chunk.
Such a bag has no MCAP summary/footer, which rosbags refuses; `open_bag(path, recover=True)` reads it
sequentially with the `mcap` library's stream reader and keeps every complete chunk.
"""

import bisect
import json
import math
import struct
import time
from dataclasses import dataclass, field
from functools import lru_cache
from io import StringIO
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from heli_common.topics import CLOCK, CONTROLLER_STATE, MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE

from heli_bringup.trajectory import Trajectory

MCAP_MAGIC = b'\x89MCAP0\r\n'
BAG_VERSION = 9                      # rosbag2 metadata version of Jazzy
DEFAULT_CHUNK_SIZE = 64 * 1024       # bytes of uncompressed chunk: the most a SIGKILL can lose
DEFAULT_MAX_CHUNK_AGE = 0.5          # s (wall): the recorder closes a chunk older than this

STATE_TYPE = 'heli_msgs/msg/AttitudeState'
REFERENCE_TYPE = 'heli_msgs/msg/AttitudeReference'
COMMAND_TYPE = 'heli_msgs/msg/ServoCommand'
CONTROLLER_STATE_TYPE = 'heli_msgs/msg/RiseControllerState'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
PARAMETER_EVENTS = '/parameter_events'
PARAMETER_EVENT_TYPE = 'rcl_interfaces/msg/ParameterEvent'
DIAGNOSTICS = '/diagnostics'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'

# Stack topic (relative name, from heli_common.topics) -> type. The recorder's defaults, the reader's needs.
STACK_TOPIC_TYPES = {
    TRUE_STATE: STATE_TYPE,
    MEASURED_STATE: STATE_TYPE,
    REFERENCE: REFERENCE_TYPE,
    SERVO_COMMAND: COMMAND_TYPE,
    CONTROLLER_STATE: CONTROLLER_STATE_TYPE,
}
KNOWN_TOPIC_TYPES = {**STACK_TOPIC_TYPES, CLOCK: CLOCK_TYPE, PARAMETER_EVENTS: PARAMETER_EVENT_TYPE,
                     DIAGNOSTICS: DIAGNOSTICS_TYPE}

_RMW_DURATION_INFINITE = 2 ** 63 - 1


class BagError(ValueError):
    """A bag that cannot be used; the message names the file and what is wrong (one line)."""


# ----- message types -------------------------------------------------------------------------------

def _msg_dirs(package):
    """Directories holding <package>'s .msg files: the ament index first, then this source tree."""
    dirs = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            dirs.append(Path(get_package_share_directory(package)) / 'msg')
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    dirs.append(Path(__file__).resolve().parents[2] / package / 'msg')   # ros2_ws/src/<package>/msg
    return [d for d in dirs if d.is_dir()]


@lru_cache(maxsize=None)
def typestore():
    """rosbags typestore: ROS 2 Jazzy's types plus heli_msgs, registered from their .msg text."""
    store = get_typestore(Stores.ROS2_JAZZY)
    register_package(store, 'heli_msgs')
    return store


def register_package(store, package):
    """Register every .msg of `package` (found through the ament index) that `store` does not know."""
    dirs = _msg_dirs(package)
    if not dirs:
        raise BagError(f'{package}: no msg directory found through the ament index (is the workspace built '
                       f'and sourced?)')
    types = {}
    for path in sorted(dirs[0].glob('*.msg')):
        name = f'{package}/msg/{path.stem}'
        if name not in store.types:
            types.update(get_types_from_msg(path.read_text(encoding='utf-8'), name))
    store.register(types)
    return sorted(types)


def ensure_type(msgtype):
    """The typestore, knowing `msgtype` (its package's .msg files registered if needed)."""
    store = typestore()
    if msgtype not in store.types:
        package = msgtype.split('/', 1)[0]
        try:
            register_package(store, package)
        except Exception as exc:   # a .msg the parser refuses, a missing dependency
            raise BagError(f'message type {msgtype}: cannot register its definition: {exc}') from None
        if msgtype not in store.types:
            raise BagError(f'message type {msgtype}: unknown (no .msg of that name in package {package})')
    return store


def type_hash(msgtype):
    """RIHS01 type description hash (equal to the one rosidl generates)."""
    return ensure_type(msgtype).hash_rihs01(msgtype)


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


# ----- writing -------------------------------------------------------------------------------------

class _ChunkedMcapWriter(McapWriter):
    """rosbags' MCAP storage with a chunk size of our choice (rosbags: 1 MiB) and every closed chunk
    flushed to the file at once, so that a killed process leaves whole chunks behind."""

    chunk_size = DEFAULT_CHUNK_SIZE

    def __init__(self, path, compression):
        super().__init__(path, compression)
        self.chunk_opened = None      # time.monotonic() of the first message of the pending chunk
        self.chunks_written = 0

    def write(self, connection, timestamp, data):
        if self.chunk_opened is None:
            self.chunk_opened = time.monotonic()
        super().write(connection, timestamp, data)
        if self.chunk.bio.tell() >= self.chunk_size:
            self.close_chunk()

    def close_chunk(self):
        super().close_chunk()
        self.bio.flush()
        self.chunk_opened = None
        self.chunks_written += 1

    def pending_bytes(self):
        return self.chunk.bio.tell()


class _Writer(Writer):
    STORAGE_PLUGINS = {StoragePlugin.MCAP: _ChunkedMcapWriter}


class BagWriter:
    """A rosbag2 folder (metadata.yaml + <name>.mcap) written with rosbags, CDR messages as bytes.

    custom_data: {str: str}, stored in metadata.yaml (rosbag2's custom_data). Topics are added with
    `add_connection`; metadata.yaml is rewritten at each addition and at `close`.
    """

    def __init__(self, path, custom_data=None, chunk_size=DEFAULT_CHUNK_SIZE):
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists already; a bag is never overwritten (choose another path)')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = _Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(str(key), value if isinstance(value, str) else json.dumps(value))
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f'{self.path}: cannot create the bag: {exc}') from None
        self.storage = self._writer.storage
        self.storage.chunk_size = int(chunk_size)
        self.mcap_path = self.storage.path
        self.closed = False
        self._write_interim_metadata()

    @property
    def custom_data(self):
        return dict(self._writer.custom_data)

    def add_connection(self, topic, msgtype, offered_qos=()):
        store = ensure_type(msgtype)
        conn = self._writer.add_connection(topic, msgtype, typestore=store, serialization_format='cdr',
                                           offered_qos_profiles=list(offered_qos))
        self._write_interim_metadata()
        return conn

    def write(self, connection, timestamp_ns, data):
        self._writer.write(connection, int(timestamp_ns), data)

    def close_chunk_if_older(self, max_age):
        """Close the pending chunk if its first message is older than max_age s (wall)."""
        opened = self.storage.chunk_opened
        if opened is not None and time.monotonic() - opened >= max_age and self.storage.pending_bytes():
            self.storage.close_chunk()

    def message_counts(self):
        return {c.topic: self._writer.counts[c.id] for c in self._writer.connections}

    def close(self):
        """Write the pending chunk, the MCAP summary and footer, and the final metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        self._writer.close()

    def _write_interim_metadata(self):
        """metadata.yaml as it will be at close, message counts aside (zero): what survives a SIGKILL."""
        w = self._writer
        info = {
            'version': w.version,
            'storage_identifier': 'mcap',
            'relative_file_paths': [self.mcap_path.name],
            'duration': {'nanoseconds': 0},
            'starting_time': {'nanoseconds_since_epoch': 0},
            'message_count': 0,
            'topics_with_message_count': [
                {'topic_metadata': {'name': c.topic, 'type': c.msgtype,
                                    'serialization_format': c.ext.serialization_format,
                                    'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                                    'type_description_hash': c.digest},
                 'message_count': 0} for c in w.connections],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': self.mcap_path.name, 'starting_time': {'nanoseconds_since_epoch': 0},
                       'duration': {'nanoseconds': 0}, 'message_count': 0}],
            'custom_data': w.custom_data or None,
            'ros_distro': 'rosbags',
        }
        yaml = YAML(typ='safe')
        yaml.default_flow_style = False
        text = StringIO()
        yaml.dump({'rosbag2_bagfile_information': info}, text)
        tmp = w.metapath.with_suffix('.yaml.tmp')
        tmp.write_text(text.getvalue(), 'utf8')
        tmp.replace(w.metapath)


def scenario_custom_data(scenario, timing=None, extra=None):
    """custom_data entries describing a run: scenario (JSON), seeds (JSON), git revision, timing."""
    from heli_bringup.run_outputs import git_revision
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


def _json_default(obj):
    if hasattr(obj, 'tolist'):
        return obj.tolist()
    raise TypeError(f'not JSON serialisable: {obj!r}')


# ----- reading -------------------------------------------------------------------------------------

@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int
    digest: str = ''
    offered_qos: list = field(default_factory=list)   # rosbags Qos


class Bag:
    """An opened bag: `topics`, `custom_data`, `messages()` (topic, log time ns, CDR bytes), `decode`.

    Use as a context manager, or call close()."""

    def __init__(self, path, mcap_path, topics, custom_data, recovered=False, note=None, reader=None,
                 recovered_messages=None, start_ns=0, end_ns=0):
        self.start_ns, self.end_ns = start_ns, end_ns    # log times of the first and last message
        self.path = Path(path)
        self.mcap_path = Path(mcap_path)
        self.topics = topics
        self.custom_data = custom_data
        self.recovered = recovered
        self.note = note
        self._reader = reader
        self._recovered_messages = recovered_messages

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        reader, self._reader = self._reader, None
        if reader is not None:
            try:
                reader.close()
            except Exception:
                pass

    @property
    def message_count(self):
        return sum(t.count for t in self.topics.values())

    def custom_json(self, key):
        """custom_data[key] parsed as JSON, or None."""
        raw = self.custom_data.get(key)
        if raw is None:
            return None
        try:
            return json.loads(raw)
        except ValueError:
            raise BagError(f'{self.path}: custom_data {key!r} is not valid JSON') from None

    def messages(self, topics=None, start=None, stop=None):
        """(topic, log time ns, CDR bytes) in log-time order; start <= t < stop (ns) if given."""
        wanted = None if topics is None else set(topics)
        if self._recovered_messages is not None:
            for topic, t, data in self._recovered_messages:
                if (wanted is None or topic in wanted) and (start is None or t >= start) and (
                        stop is None or t < stop):
                    yield topic, t, data
            return
        conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        try:
            for conn, t, data in self._reader.messages(conns, start=start, stop=stop):
                yield conn.topic, t, data
        except (ReaderError, OSError, ValueError, struct.error, EOFError) as exc:
            raise BagError(f'{self.mcap_path}: unreadable data: {_one_line(exc)}') from None
        except Exception as exc:   # a library error on corrupt data: still one line naming the file
            raise BagError(f'{self.mcap_path}: unreadable data: {type(exc).__name__}: {_one_line(exc)}') from None

    def decode(self, topic, data):
        msgtype = self.topics[topic].msgtype
        try:
            return ensure_type(msgtype).deserialize_cdr(data, msgtype)
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f'{self.mcap_path}: a message on {topic} does not decode as {msgtype}: '
                           f'{type(exc).__name__}: {_one_line(exc)}') from None

    def require(self, topic, msgtype):
        """Check that `topic` is in the bag with messages of `msgtype` (name and type hash)."""
        info = self.topics.get(topic)
        if info is None or info.count == 0:
            have = ', '.join(sorted(self.topics)) or 'none'
            raise BagError(f'{self.path}: no messages on {topic} ({msgtype}); topics in the bag: {have}')
        if info.msgtype != msgtype:
            raise BagError(f'{self.path}: topic {topic} holds {info.msgtype}, expected {msgtype}')
        expected = type_hash(msgtype)
        if info.digest and info.digest != expected:
            raise BagError(f'{self.path}: topic {topic}: recorded type hash {info.digest} differs from this '
                           f"build's {msgtype} ({expected}): recorded with another definition")
        return info


def _one_line(exc):
    return ' '.join(str(exc).split()) or type(exc).__name__


def _mcap_files(path):
    """The .mcap file(s) of a bag folder or a bare .mcap path, and its metadata.yaml (or None)."""
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if meta.exists():
            try:
                doc = YAML(typ='safe').load(meta.read_text(encoding='utf-8'))
                info = doc['rosbag2_bagfile_information']
                files = [path / Path(p).name for p in info['relative_file_paths']]
                storage = info.get('storage_identifier')
            except Exception as exc:
                raise BagError(f'{meta}: not a rosbag2 metadata file: {_one_line(exc)}') from None
            if storage != 'mcap':
                raise BagError(f'{path}: storage {storage!r}; only MCAP bags are supported')
            missing = [str(f) for f in files if not f.exists()]
            if missing:
                raise BagError(f'{path}: metadata.yaml names missing file(s): {", ".join(missing)}')
            return files, meta, info
        files = sorted(path.glob('*.mcap'))
        if not files:
            raise BagError(f'{path}: not a bag (no metadata.yaml, no .mcap file)')
        return files, None, None
    if path.suffix != '.mcap':
        raise BagError(f'{path}: not a bag (expected a rosbag2 folder or an .mcap file)')
    return [path], None, None


def _check_mcap_ends(mcap_path):
    """None if the file starts and ends with the MCAP magic, else what is wrong."""
    try:
        size = mcap_path.stat().st_size
        with open(mcap_path, 'rb') as fh:
            head = fh.read(8)
            if size >= 16:
                fh.seek(-8, 2)
            tail = fh.read(8)
    except OSError as exc:
        return f'cannot read: {exc.strerror}'
    if size == 0:
        return 'empty file'
    if head != MCAP_MAGIC:
        return 'not an MCAP file (bad magic at the start)'
    if size < 16 or tail != MCAP_MAGIC:
        return 'truncated or not closed (no MCAP footer at the end)'
    return None


def open_bag(path, recover=False):
    """Open a rosbag2 MCAP bag (folder or .mcap file). Errors: BagError naming the file.

    recover=True: a bag without its MCAP footer (recorder killed, file truncated) is read sequentially
    and every complete chunk kept; `bag.recovered` and `bag.note` say so.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    files, meta_path, meta_info = _mcap_files(path)
    if len(files) != 1:
        raise BagError(f'{path}: {len(files)} storage files; split bags are not supported')
    mcap_path = files[0]
    problem = _check_mcap_ends(mcap_path)
    if problem is not None:
        if recover and problem.startswith('truncated'):
            return _recover(path, mcap_path, meta_info)
        hint = '; retry with --recover to read its complete chunks' if problem.startswith('truncated') else ''
        raise BagError(f'{mcap_path}: {problem}{hint}')
    try:
        reader = Reader(path if meta_path is not None else mcap_path)
        reader.open()
    except (ReaderError, OSError, KeyError, ValueError, struct.error, EOFError) as exc:
        raise BagError(f'{mcap_path if meta_path is None else path}: {_one_line(exc)}') from None
    except Exception as exc:
        raise BagError(f'{path}: {type(exc).__name__}: {_one_line(exc)}') from None
    try:
        topics = {}
        for conn in reader.connections:
            info = topics.get(conn.topic)
            if info is None:
                topics[conn.topic] = TopicInfo(conn.topic, conn.msgtype, conn.msgcount, conn.digest,
                                               list(conn.ext.offered_qos_profiles))
            else:
                info.count += conn.msgcount
        custom = {}
        if meta_info is not None:
            custom = dict(meta_info.get('custom_data') or {})
        else:
            custom = _custom_data_from_mcap(mcap_path)
        count = reader.message_count
        return Bag(path, mcap_path, topics, custom, reader=reader,
                   start_ns=reader.start_time if count else 0, end_ns=reader.end_time - 1 if count else 0)
    except BaseException:
        reader.close()
        raise


def _custom_data_from_mcap(mcap_path):
    """custom_data of the serialized rosbag2 metadata inside a closed MCAP (bare .mcap without yaml)."""
    try:
        from mcap.reader import make_reader
        with open(mcap_path, 'rb') as fh:
            for record in make_reader(fh).iter_metadata():
                if record.name == 'rosbag2' and 'serialized_metadata' in record.metadata:
                    doc = YAML(typ='safe').load(record.metadata['serialized_metadata'])
                    return dict((doc or {}).get('custom_data') or {})
    except Exception:
        pass
    return {}


def _recover(path, mcap_path, meta_info):
    """Read an MCAP without footer/summary: every record up to the first incomplete one."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas, channels, messages = {}, {}, []
    counts = {}
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk
    stop_reason = 'end of file'
    complete_chunks = 0
    good_end = 8
    size = mcap_path.stat().st_size
    with open(mcap_path, 'rb') as fh:
        reader = StreamReader(fh, emit_chunks=True)
        try:
            for record in reader.records:
                good_end = fh.tell()     # the stream reader reads whole records: this one is complete
                inner = breakup_chunk(record) if isinstance(record, Chunk) else [record]
                if isinstance(record, Chunk):
                    complete_chunks += 1
                for rec in inner:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Message):
                        ch = channels.get(rec.channel_id)
                        if ch is None:
                            continue
                        messages.append((ch.topic, rec.log_time, bytes(rec.data)))
                        counts[ch.topic] = counts.get(ch.topic, 0) + 1
        except Exception as exc:   # the incomplete record at the end
            stop_reason = f'{type(exc).__name__} in the record after it'
    if not channels:
        raise BagError(f'{mcap_path}: truncated or not closed, and no complete chunk to recover')
    messages.sort(key=lambda m: m[1])
    hashes, custom = {}, {}
    if meta_info is not None:
        custom = dict(meta_info.get('custom_data') or {})
        for entry in meta_info.get('topics_with_message_count') or []:
            tm = entry.get('topic_metadata') or {}
            hashes[tm.get('name')] = tm.get('type_description_hash', '')
    topics = {}
    from rosbags.rosbag2.metadata import parse_qos
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        msgtype = schema.name if schema is not None else ''
        try:
            qos = parse_qos(ch.metadata.get('offered_qos_profiles', ''))
        except Exception:
            qos = []
        topics[ch.topic] = TopicInfo(ch.topic, msgtype, counts.get(ch.topic, 0), hashes.get(ch.topic, ''), qos)
    note = (f'{mcap_path}: not closed cleanly; recovered {len(messages)} messages from {complete_chunks} '
            f'complete chunk(s) up to byte {good_end} of {size} ({stop_reason})')
    bag = Bag(path, mcap_path, topics, custom, recovered=True, note=note, recovered_messages=messages,
               start_ns=messages[0][1] if messages else 0, end_ns=messages[-1][1] if messages else 0)
    bag.recovered_chunks, bag.recovered_bytes = complete_chunks, good_end
    return bag


# ----- a bag as a Trajectory -----------------------------------------------------------------------

def _ns(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def find_namespace(bag):
    """The namespace the stack was recorded under: '/' unless its servo_command topic lives elsewhere."""
    if '/' + SERVO_COMMAND in bag.topics:
        return '/'
    found = sorted(t for t, info in bag.topics.items() if t.rsplit('/', 1)[-1] == SERVO_COMMAND)
    if len(found) == 1:
        return found[0][:-len(SERVO_COMMAND)]
    return '/'


def stack_topic(namespace, name):
    return namespace.rstrip('/') + '/' + name


def bag_timing(bag, commands=None):
    """'lockstep' or 'realtime': from custom_data, else from the commands (lockstep stamps a command
    with its measurement's time)."""
    timing = bag.custom_data.get('timing')
    if timing in ('lockstep', 'realtime'):
        return timing
    if commands:
        same = all(_ns(c.header.stamp) == _ns(c.measurement_stamp) for c in commands[:1000])
        return 'lockstep' if same else 'realtime'
    return 'lockstep'


def read_stack_messages(bag, namespace=None, need_controller_state=False):
    """Decoded stack messages by role: {'true_state': [...], 'measured_state': [...], 'reference': [...],
    'servo_command': [...], 'rise_state': [...]} in log order, types checked."""
    ns = find_namespace(bag) if namespace is None else namespace
    roles = {TRUE_STATE: STATE_TYPE, MEASURED_STATE: STATE_TYPE, REFERENCE: REFERENCE_TYPE,
             SERVO_COMMAND: COMMAND_TYPE}
    if need_controller_state:
        roles[CONTROLLER_STATE] = CONTROLLER_STATE_TYPE
    # servo_command first: "no control command" is the most telling error.
    for role in sorted(roles, key=lambda r: r != SERVO_COMMAND):
        bag.require(stack_topic(ns, role), roles[role])
    by_topic = {stack_topic(ns, r): r for r in roles}
    out = {r: [] for r in roles}
    store = typestore()
    decode = store.deserialize_cdr
    for topic, _, data in bag.messages(topics=list(by_topic)):
        role = by_topic[topic]
        try:
            out[role].append(decode(data, roles[role]))
        except Exception as exc:
            raise BagError(f'{bag.mcap_path}: a message on {topic} does not decode as {roles[role]}: '
                           f'{type(exc).__name__}: {_one_line(exc)}') from None
    return out


def control_ticks(msgs, timing):
    """The control ticks of a recording, the harness's way: one per computed command (retransmitted
    duplicates dropped), in order, each with the true state, measurement and reference of its tick.

    Returns (ticks, info): ticks is a list of (command, true_state, measured, reference) tuples.
    lockstep: only the commands the plant applied (the next tick's state exists, or the plant crashed
    integrating it), as the harness keeps them; the reference is the one stamped with the measurement's
    time. realtime: every command; the reference is the newest one stamped at or before the command.
    """
    true_by_tick, crash_ns, crash_tick = {}, None, None
    for m in msgs[TRUE_STATE]:
        if m.tick not in true_by_tick and m.status == 0:
            true_by_tick[m.tick] = m
        if m.status != 0 and crash_ns is None:
            crash_ns, crash_tick = _ns(m.header.stamp), m.tick
    meas = {}
    for m in msgs[MEASURED_STATE]:
        meas.setdefault((m.tick, _ns(m.header.stamp)), m)
    refs = {}
    for r in msgs[REFERENCE]:
        refs.setdefault(_ns(r.header.stamp), r)
    ref_stamps = sorted(refs)
    seen, commands = set(), []
    for c in msgs[SERVO_COMMAND]:
        key = (_ns(c.header.stamp), c.measurement_tick, _ns(c.measurement_stamp))
        if key not in seen:
            seen.add(key)
            commands.append(c)
    commands.sort(key=lambda c: (_ns(c.header.stamp), c.measurement_tick))
    last_tick = max(true_by_tick) if true_by_tick else -1
    ticks, missing, unapplied = [], 0, 0
    for c in commands:
        tick, m_ns = c.measurement_tick, _ns(c.measurement_stamp)
        if timing == 'lockstep' and tick + 1 not in true_by_tick and tick != crash_tick:
            unapplied += 1      # computed for the final published state: never applied by the plant
            continue
        state = true_by_tick.get(tick)
        measured = meas.get((tick, m_ns))
        if timing == 'lockstep':
            ref = refs.get(m_ns)
        else:
            i = bisect.bisect_right(ref_stamps, _ns(c.header.stamp)) - 1
            ref = refs[ref_stamps[i]] if i >= 0 else None
        if state is None or measured is None or ref is None:
            missing += 1
            continue
        ticks.append((c, state, measured, ref))
    info = {'commands': len(commands), 'unapplied_commands': unapplied, 'incomplete_ticks': missing,
            'last_state_tick': last_tick,
            'divergence_time': None if crash_ns is None else crash_ns / 1e9}
    return ticks, info


def read_trajectory(bag, namespace=None):
    """The bag's closed-loop run as a Trajectory, sampled as the one-process harness samples it."""
    import numpy as np
    msgs = read_stack_messages(bag, namespace)
    timing = bag_timing(bag, msgs[SERVO_COMMAND])
    ticks, info = control_ticks(msgs, timing)
    if not ticks:
        raise BagError(f'{bag.path}: no control tick with its true state, measurement and reference '
                       f'({info["commands"]} commands, {info["incomplete_ticks"]} incomplete)')
    stamps = [c.header.stamp for c, _, _, _ in ticks]
    t = np.array([s.sec + s.nanosec * 1e-9 for s in stamps])   # the harness's expression, bit for bit
    eta = np.array([s.eta for _, s, _, _ in ticks], dtype=float)
    eta_dot = np.array([s.eta_dot for _, s, _, _ in ticks], dtype=float)
    meta = {'source': 'bag', 'bag': str(bag.path), 'timing': timing, **info}
    if bag.recovered:
        meta['recovered'] = bag.note
    recorded_rev = bag.custom_data.get('git_revision')
    if recorded_rev:
        meta['recorded_git_revision'] = recorded_rev
    traj = Trajectory(
        t=t, eta=eta[:, :3], eta_dot=eta_dot[:, :3],
        eta_r=np.array([r.eta_r for _, _, _, r in ticks], dtype=float),
        delta=np.array([(c.delta_lon, c.delta_lat, c.delta_ped) for c, _, _, _ in ticks], dtype=float),
        eta_measured=np.array([m.eta for _, _, m, _ in ticks], dtype=float),
        eta_dot_measured=np.array([m.eta_dot for _, _, m, _ in ticks], dtype=float),
        divergence_time=info['divergence_time'], meta=meta)
    if timing == 'realtime':
        traj.meta['clock_start_s'] = float(traj.t[0])
        traj.t = traj.t - traj.t[0]     # as the harness does for realtime runs
    return traj


class BagScenario:
    """What write_run_outputs needs of a Scenario, from the scenario description stored in a bag."""

    def __init__(self, description, control_rate=None):
        self._description = dict(description or {})
        d = self._description
        self.name = str(d.get('name', 'bag'))
        self.variant = str(d.get('variant', 'unknown'))
        rate = d.get('control_rate', control_rate)
        self.control_rate = float(rate) if rate is not None else float('nan')
        self.metrics_window = float(d.get('metrics_window', 20.0))

    def describe(self):
        return json.loads(json.dumps(self._description))


def bag_scenario(bag, traj=None):
    description = bag.custom_json('scenario')
    rate = None
    if description is None and traj is not None and len(traj.t) > 1:
        import numpy as np
        dt = float(np.median(np.diff(traj.t)))
        rate = 1.0 / dt if dt > 0 and math.isfinite(dt) else None
    return BagScenario(description, rate)


def clock_stamp_ns(cdr):
    """Time of a serialized rosgraph_msgs/Clock (CDR: 4-byte encapsulation, int32 sec, uint32 nanosec)."""
    sec, nanosec = struct.unpack_from('<iI' if cdr[1] == 1 else '>iI', cdr, 4)
    return sec * 1_000_000_000 + nanosec
