"""Writing a rosbag2 bag (MCAP storage, format version 9: Jazzy's) through PyPI rosbags, robust to a
recorder killed with SIGKILL and to a write that fails (a full disk).

The MCAP is written in chunks of at most `chunk_size` bytes (and at most `max_chunk_age` wall seconds:
the recorder calls `close_chunk_if_older`), each flushed to the file when closed; metadata.yaml is written
as soon as the bag opens and again whenever a topic is added. A killed recording so keeps its custom
data, topics, types, hashes and QoS, and every completed chunk (`open_bag(path, recover=True)` reads it).

A write that fails (OSError: ENOSPC, EIO, ...) raises `BagWriteFailed` once, after the writer has cut the
MCAP back to its last complete chunk and closed it there (summary, footer and metadata.yaml of what was
kept). The space for them is reserved when the bag opens: a file `.space_reserve` of `RESERVE_BYTES` in
the bag folder, removed before the summary is written (and at a normal close); should the summary still
not fit, the file ends at its last complete chunk, readable with recover=True. Every later write is
ignored. Channel records carry `topic_type_hash` (RIHS01) next to `offered_qos_profiles`,
as rosbag2_storage_mcap writes them.
"""

import json
import os
import struct
import time
from collections import defaultdict
from io import BytesIO
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, PendingChunk, write_channel, write_string

from heli_bags.errors import BagError
from heli_bags.metadata import write_interim_metadata
from heli_bags.msgtypes import ensure_type

BAG_VERSION = 9                      # rosbag2 metadata version of Jazzy
DEFAULT_CHUNK_SIZE = 64 * 1024       # bytes of uncompressed chunk: the most a SIGKILL can lose
DEFAULT_MAX_CHUNK_AGE = 0.5          # s (wall): the recorder closes a chunk older than this
# Space held back for the summary and metadata.yaml after a failed write: the summary takes about 80 bytes
# per chunk (a 100 s paper run writes a few hundred chunks), metadata.yaml a few kB.
RESERVE_BYTES = 256 * 1024
RESERVE_NAME = '.space_reserve'
# An MCAP Message record's opcode, record length, channel id, sequence, log time and publish time.
_MESSAGE_RECORD = struct.Struct('<BQHIQQ')
_MESSAGE_OPCODE = 0x05
_MESSAGE_FIELDS = 22                 # bytes of the record after its length, before the data
_ROSBAGS_CHUNK_LIMIT = 2 ** 20       # rosbags closes a chunk beyond this size whatever chunk_size says


class BagWriteFailed(BagError):
    """Writing the bag failed (the OSError is `cause`); the bag is closed at its last complete chunk.
    `kept` says what the bag holds."""

    def __init__(self, message, cause, kept):
        super().__init__(message)
        self.cause = cause
        self.kept = kept


class _ChunkedMcapWriter(McapWriter):
    """rosbags' MCAP storage with a chunk size of our choice (rosbags: 1 MiB), every closed chunk
    flushed to the file at once (a killed process leaves whole chunks behind), `topic_type_hash` in
    each channel's metadata, and a record of the state at the last complete chunk, to which `close`
    cuts back after a failed write."""

    chunk_size = DEFAULT_CHUNK_SIZE

    def __init__(self, path, compression):
        super().__init__(path, compression)
        self.chunk_opened = None      # time.monotonic() of the first message of the pending chunk
        self.chunks_written = 0
        self.failed = False
        self._mark()

    def _mark(self):
        """Remember the file as it stands: everything up to here is on disk, complete."""
        self.good = {'offset': self.bio.tell(), 'chunks': len(self.chunks), 'schemas': len(self.schemas),
                     'channels': len(self.channels), 'stats': dict(self.channel_stats),
                     'start': self.message_start_time, 'end': self.message_end_time}

    def add_connection(self, connection, offered_qos_profiles):
        metadata = BytesIO()
        write_string(metadata, 'offered_qos_profiles')
        write_string(metadata, offered_qos_profiles)
        write_string(metadata, 'topic_type_hash')
        write_string(metadata, connection.digest or '')
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     connection.ext.serialization_format, metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def _truncate_to_good(self):
        fd = os.open(self.path, os.O_RDWR)
        try:
            os.ftruncate(fd, self.good['offset'])
        finally:
            os.close(fd)

    def close(self, version, metadata):
        """Normal close; after a failed write (`failed` set) the close of the last complete chunk: drop
        what was not completely written (the pending chunk, any part of a chunk the failed flush left),
        then write the summary and footer of the complete chunks. If that fails too, the file is cut
        back to its last complete chunk again and the OSError raised."""
        if not self.failed:
            return super().close(version, metadata)
        good = self.good
        try:
            self.bio.close()          # flushes what it can (it may fail again), then closes the file
        except OSError:
            pass
        self._truncate_to_good()
        self.chunks = self.chunks[:good['chunks']]
        self.schemas = self.schemas[:good['schemas']]
        self.channels = self.channels[:good['channels']]
        self.channel_stats = dict(good['stats'])
        self.message_start_time, self.message_end_time = good['start'], good['end']
        self.chunk = PendingChunk(2 ** 63 - 1, 0, BytesIO(), defaultdict(list))
        self.bio = open(self.path, 'r+b')
        self.bio.seek(good['offset'])
        try:
            super().close(version, metadata)
        except OSError:
            try:
                self.bio.close()
            except OSError:
                pass
            self._truncate_to_good()
            raise

    def write(self, connection, timestamp, data):
        """rosbags' McapWriter.write with the record's header packed by one struct (rosbags writes each
        field through its own BytesIO call, which in a lockstep recording costs more than the rest of the
        message's path): the same bytes, statistics and message index (tested)."""
        if self.chunk_opened is None:
            self.chunk_opened = time.monotonic()
        cid = connection.id
        chunk = self.chunk
        if timestamp < self.message_start_time:
            self.message_start_time = timestamp
        if timestamp > self.message_end_time:
            self.message_end_time = timestamp
        self.channel_stats[cid] += 1
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
        bio = chunk.bio
        chunk.msgs[cid].append((timestamp, bio.tell()))
        bio.write(_MESSAGE_RECORD.pack(_MESSAGE_OPCODE, _MESSAGE_FIELDS + len(data), cid, 0, timestamp, timestamp))
        bio.write(data)
        size = bio.tell()
        if size >= self.chunk_size or size > _ROSBAGS_CHUNK_LIMIT:
            self.close_chunk()

    def close_chunk(self):
        super().close_chunk()
        self.bio.flush()
        self.chunk_opened = None
        self.chunks_written += 1
        self._mark()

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
        self.failure = None           # the BagWriteFailed, once a write failed
        self.reserve_path = self.path / RESERVE_NAME
        try:
            with open(self.reserve_path, 'wb') as reserve:
                reserve.write(bytes(RESERVE_BYTES))   # written, not sparse: the blocks are allocated
                reserve.flush()
                os.fsync(reserve.fileno())
            write_interim_metadata(self._writer, self.mcap_path.name)
        except OSError as exc:
            self._release_reserve()
            raise BagError(f'{self.path}: cannot create the bag: {exc}') from None

    @property
    def custom_data(self):
        return dict(self._writer.custom_data)

    def add_connection(self, topic, msgtype, offered_qos=()):
        store = ensure_type(msgtype)
        conn = self._writer.add_connection(topic, msgtype, typestore=store, serialization_format='cdr',
                                           offered_qos_profiles=list(offered_qos))
        if self.failure is None:
            try:
                write_interim_metadata(self._writer, self.mcap_path.name)
            except OSError as exc:
                self._fail(exc, 'metadata.yaml')
        return conn

    def write(self, connection, timestamp_ns, data):
        """Write one message; after a failed write, nothing (the bag is closed). Raises BagWriteFailed
        at the write that fails."""
        if self.failure is not None:
            return
        # rosbags' Writer.write with its checks left out: the connection is one of ours (add_connection)
        # and messages are not compressed one by one; its search of the connection list costs as much
        # as the write.
        timestamp = int(timestamp_ns)
        try:
            self.storage.write(connection, timestamp, data)
        except OSError as exc:
            self._fail(exc, 'a chunk')
        writer = self._writer
        writer.counts[connection.id] += 1
        if timestamp < writer.min_timestamp:
            writer.min_timestamp = timestamp
        if timestamp > writer.max_timestamp:
            writer.max_timestamp = timestamp

    def close_chunk_if_older(self, max_age):
        """Close the pending chunk if its first message is older than max_age s (wall)."""
        if self.failure is not None:
            return
        opened = self.storage.chunk_opened
        if opened is not None and time.monotonic() - opened >= max_age and self.storage.pending_bytes():
            try:
                self.storage.close_chunk()
            except OSError as exc:
                self._fail(exc, 'a chunk')

    def _fail(self, exc, what):
        """Close the bag at its last complete chunk after `exc` (writing `what`), then raise
        BagWriteFailed with one line naming the bag, the error and what was kept."""
        storage = self.storage
        good = storage.good
        kept_ids = {c.id for c in storage.channels[:good['channels']]}
        self._writer.counts = {c.id: good['stats'].get(c.id, 0) if c.id in kept_ids else 0
                               for c in self._writer.connections}
        kept = sum(self._writer.counts.values())
        if kept:
            self._writer.min_timestamp, self._writer.max_timestamp = good['start'], good['end']
        else:
            self._writer.min_timestamp = self._writer.max_timestamp = 0
        storage.failed = True
        self.closed = True
        self._release_reserve()
        closed_how = 'closed at its last complete chunk'
        try:
            self._writer.close()
        except OSError as again:
            closed_how = (f'cut at its last complete chunk, without its summary ({again.strerror}): read it '
                          f'with recover')
        reason = exc.strerror or str(exc)
        span = (f', {(good["end"] - good["start"]) * 1e-9:.3f} s of log time' if kept else '')
        topics = sum(1 for n in self._writer.counts.values() if n)
        kept_text = f'{kept} messages on {topics} topics in {good["chunks"]} complete chunks{span}'
        self.failure = BagWriteFailed(
            f'{self.path}: writing {what} failed ([Errno {exc.errno}] {reason}): recording stopped; bag '
            f'{closed_how}, keeping {kept_text}', exc, {'messages': kept, 'chunks': good['chunks']})
        raise self.failure

    def message_counts(self):
        return {c.topic: self._writer.counts[c.id] for c in self._writer.connections}

    def close(self):
        """Write the pending chunk, the MCAP summary and footer, and the final metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        self._release_reserve()
        try:
            self._writer.close()
        except OSError as exc:
            self.closed = False
            self._fail(exc, 'the summary')

    def _release_reserve(self):
        try:
            self.reserve_path.unlink()
        except FileNotFoundError:
            pass
