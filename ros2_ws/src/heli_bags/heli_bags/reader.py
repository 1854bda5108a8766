"""Reading a rosbag2 MCAP bag of the heli stack: `open_bag` -> `Bag` (topics with types, counts, hashes
and offered QoS; custom_data; messages in log-time order as CDR bytes; decoding; checks of a needed topic).

A closed bag is read through rosbags. A bag without its MCAP footer and summary (the recorder was killed,
the file truncated) is refused with a hint, or, with `recover=True`, read sequentially with the `mcap`
library's stream reader, keeping every complete chunk (`recover_unclosed`). Every failure is one
`BagError` line naming the file.
"""

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError
from ruamel.yaml import YAML

from heli_bags.errors import BagError
from heli_bags.errors import one_line as _one_line
from heli_bags.msgtypes import ensure_type, type_hash

MCAP_MAGIC = b'\x89MCAP0\r\n'

@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int
    digest: str = ''
    offered_qos: list = field(default_factory=list)   # rosbags Qos
    definition: str = ''        # the message definition the bag recorded (its schema text), if any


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
            return recover_unclosed(path, mcap_path, meta_info)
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
                                               list(conn.ext.offered_qos_profiles), _definition(conn))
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


def _definition(conn):
    """The message definition text of a rosbags connection ('' when it has none)."""
    msgdef = getattr(conn, 'msgdef', None)
    data = getattr(msgdef, 'data', msgdef)
    return data if isinstance(data, str) else ''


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


def recover_unclosed(path, mcap_path, meta_info):
    """Read an MCAP without footer/summary: every record up to the first incomplete one."""
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk
    from rosbags.rosbag2.metadata import parse_qos

    schemas, channels, messages = {}, {}, []
    counts = {}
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
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        msgtype = schema.name if schema is not None else ''
        try:
            qos = parse_qos(ch.metadata.get('offered_qos_profiles', ''))
        except Exception:
            qos = []
        definition = schema.data.decode('utf-8', 'replace') if schema is not None else ''
        topics[ch.topic] = TopicInfo(ch.topic, msgtype, counts.get(ch.topic, 0), hashes.get(ch.topic, ''), qos,
                                     definition)
    note = (f'{mcap_path}: not closed cleanly; recovered {len(messages)} messages from {complete_chunks} '
            f'complete chunk(s) up to byte {good_end} of {size} ({stop_reason})')
    bag = Bag(path, mcap_path, topics, custom, recovered=True, note=note, recovered_messages=messages,
               start_ns=messages[0][1] if messages else 0, end_ns=messages[-1][1] if messages else 0)
    bag.recovered_chunks, bag.recovered_bytes = complete_chunks, good_end
    return bag
