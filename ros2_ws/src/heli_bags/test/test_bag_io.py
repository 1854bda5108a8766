"""heli_bags without ROS nodes: types and hashes, writing, reading, recovery, bad input."""

import json
import os

import numpy as np
import pytest
import yaml

from heli_bags.errors import BagError
from heli_bags.metadata import BagScenario, qos_reliable_volatile
from heli_bags.msgtypes import CLOCK_TYPE, STATE_TYPE, clock_stamp_ns, msg_dirs, type_hash, typestore
from heli_bags.reader import open_bag
from heli_bags.writer import BagWriter


def _state_cdr(tick, stamp_ns, eta=(0.1, 0.2, 0.3), status=0):
    store = typestore()
    cls = store.types[STATE_TYPE]
    header_cls = store.types['std_msgs/msg/Header']
    time_cls = store.types['builtin_interfaces/msg/Time']
    msg = cls(header=header_cls(stamp=time_cls(sec=stamp_ns // 10 ** 9, nanosec=stamp_ns % 10 ** 9),
                                frame_id='world'),
              eta=np.array(eta, dtype=float), eta_dot=np.zeros(3), tick=tick, status=status,
              link_id=0, signature_timestamp=0, signature=0)
    return bytes(store.serialize_cdr(msg, STATE_TYPE))


def _write_bag(path, n=2000, chunk_size=4096, custom=None, close=True):
    writer = BagWriter(path, custom_data=custom or {'scenario': '{"name": "t"}', 'seeds': '{}'},
                              chunk_size=chunk_size)
    conn = writer.add_connection('/true_state', STATE_TYPE, [qos_reliable_volatile()])
    for k in range(n):
        writer.write(conn, k * 2_000_000, _state_cdr(k, k * 2_000_000))
    if close:
        writer.close()
    return writer


def test_heli_msgs_hashes_equal_the_ones_rosidl_generated():
    """The type_description_hash written to bags equals rosidl's (share/heli_msgs/msg/*.json)."""
    share = msg_dirs('heli_msgs')[0]
    names = sorted(p.stem for p in share.glob('*.msg'))
    assert names == ['AttitudeReference', 'AttitudeState', 'RiseControllerState', 'ServoCommand',
                     'SuperTwistingState']
    for name in names:
        generated = share / f'{name}.json'
        if not generated.exists():
            pytest.skip('rosidl type description files not installed')
        hashes = {h['type_name']: h['hash_string'] for h in json.loads(generated.read_text())['type_hashes']}
        assert type_hash(f'heli_msgs/msg/{name}') == hashes[f'heli_msgs/msg/{name}']


def test_roundtrip_with_metadata(tmp_path):
    bag_path = tmp_path / 'bag'
    writer = _write_bag(bag_path, n=500, custom={'scenario': '{"name": "t"}', 'git_revision': 'abc'})
    assert writer.message_counts() == {'/true_state': 500}
    info = yaml.safe_load((bag_path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert (info['version'], info['storage_identifier'], info['message_count']) == (9, 'mcap', 500)
    assert info['custom_data'] == {'scenario': '{"name": "t"}', 'git_revision': 'abc'}
    topic = info['topics_with_message_count'][0]
    assert topic['message_count'] == 500
    tm = topic['topic_metadata']
    assert (tm['name'], tm['type'], tm['serialization_format']) == ('/true_state', STATE_TYPE, 'cdr')
    assert tm['type_description_hash'] == type_hash(STATE_TYPE)
    assert tm['offered_qos_profiles'][0]['reliability'] == 'reliable'
    with open_bag(bag_path) as bag:
        assert not bag.recovered
        info = bag.topics['/true_state']
        assert (info.msgtype, info.count) == (STATE_TYPE, 500)
        assert info.digest == type_hash(STATE_TYPE)
        assert bag.custom_data['git_revision'] == 'abc'
        assert bag.custom_json('scenario') == {'name': 't'}
        msgs = list(bag.messages())
        assert [t for _, t, _ in msgs] == [k * 2_000_000 for k in range(500)]
        assert bag.decode('/true_state', msgs[7][2]).tick == 7
    # A bare .mcap (no metadata.yaml beside it) opens too, custom data from the MCAP's own metadata record.
    with open_bag(bag_path / 'bag.mcap') as bag:
        assert bag.custom_data['git_revision'] == 'abc' and bag.topics['/true_state'].count == 500


def test_chunks_are_bounded_and_flushed(tmp_path):
    """Every chunk holds at most chunk_size bytes (plus one message), and closed chunks are on disk
    while the writer is still open: what a SIGKILL leaves behind."""
    writer = _write_bag(tmp_path / 'bag', n=2000, chunk_size=4096, close=False)
    on_disk = (tmp_path / 'bag' / 'bag.mcap').stat().st_size
    assert writer.storage.chunks_written >= 30
    assert on_disk >= writer.storage.chunks_written * 4096
    with open_bag(tmp_path / 'bag', recover=True) as bag:
        assert bag.recovered and bag.recovered_chunks == writer.storage.chunks_written
        ticks = [bag.decode('/true_state', d).tick for _, _, d in bag.messages()]
        assert ticks == list(range(len(ticks)))            # a prefix, without a hole
        assert 2000 - len(ticks) <= 4096 // 60 + 1          # at most the pending chunk is missing
        assert bag.custom_json('scenario') == {'name': 't'}      # from the metadata.yaml written at once
        assert bag.topics['/true_state'].digest == type_hash(STATE_TYPE)
    writer.close()


@pytest.mark.parametrize('fraction', [0.5, 0.77])
def test_truncated_bag_error_and_recovery(tmp_path, fraction):
    bag_path = tmp_path / 'bag'
    _write_bag(bag_path, n=2000, chunk_size=4096)
    mcap = bag_path / 'bag.mcap'
    full = mcap.stat().st_size
    with open(mcap, 'r+b') as fh:
        fh.truncate(int(full * fraction))
    with pytest.raises(BagError) as err:
        open_bag(bag_path)
    assert str(err.value).startswith(f'{mcap}: truncated') and '\n' not in str(err.value)
    with open_bag(bag_path, recover=True) as bag:
        ticks = [bag.decode('/true_state', d).tick for _, _, d in bag.messages()]
    assert ticks == list(range(len(ticks)))
    assert 0 < len(ticks) < 2000


def test_not_a_bag(tmp_path):
    random_file = tmp_path / 'noise.mcap'
    random_file.write_bytes(os.urandom(5000))
    with pytest.raises(BagError, match='not an MCAP file'):
        open_bag(random_file)
    with pytest.raises(BagError, match='no such file'):
        open_bag(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='not a bag'):
        open_bag(tmp_path / 'empty')
    (tmp_path / 'x.txt').write_text('hello')
    with pytest.raises(BagError, match='not a bag'):
        open_bag(tmp_path / 'x.txt')
    bad_meta = tmp_path / 'badmeta'
    bad_meta.mkdir()
    (bad_meta / 'metadata.yaml').write_bytes(os.urandom(300))
    with pytest.raises(BagError, match='metadata'):
        open_bag(bad_meta)


def test_never_overwrites(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'bag')


def test_clock_stamp_parser():
    store = typestore()
    clock = store.types[CLOCK_TYPE](clock=store.types['builtin_interfaces/msg/Time'](sec=12, nanosec=345))
    assert clock_stamp_ns(bytes(store.serialize_cdr(clock, CLOCK_TYPE))) == 12 * 10 ** 9 + 345


def test_bag_scenario_defaults():
    s = BagScenario(None, control_rate=250.0)
    assert (s.name, s.metrics_window, s.control_rate) == ('bag', 20.0, 250.0)


def test_package_names_are_the_job_modules_objects():
    """`heli_bags` re-exports each job module's public names, the very same objects."""
    import heli_bags as package
    from heli_bags import errors, metadata, msgtypes, reader, stack, writer
    modules = (errors, metadata, msgtypes, reader, stack, writer)
    for name in package.__all__:
        owners = [m for m in modules if name in vars(m) and vars(m)[name] is getattr(package, name)]
        assert owners, f'{name}: not defined by any job module'
    assert package.open_bag is reader.open_bag and package.BagWriter is writer.BagWriter


def test_channel_metadata_parses_the_mcap_map_and_names_a_truncation():
    from heli_bags.metadata import channel_metadata

    def field(text):
        data = text.encode()
        return len(data).to_bytes(4, 'little') + data
    raw = field('topic_type_hash') + field('RIHS01_ab') + field('offered_qos_profiles') + field('')
    assert channel_metadata(raw) == {'topic_type_hash': 'RIHS01_ab', 'offered_qos_profiles': ''}
    assert channel_metadata(b'') == {}
    with pytest.raises(ValueError, match=r'a field of 15 bytes at byte 0 passes the end \(8\)'):
        channel_metadata(raw[:8])
    with pytest.raises(ValueError, match=r'a field of 9 bytes at byte 19 passes the end \(23\)'):
        channel_metadata(raw[:23])
    with pytest.raises(ValueError, match='truncated at byte 19 of 21'):
        channel_metadata(raw[:21])


def test_message_writes_give_the_bytes_of_rosbags_own_write_path(tmp_path, monkeypatch):
    """BagWriter packs each MCAP message record itself; the file is byte for byte the one rosbags' own
    Writer.write and McapWriter.write make of the same messages (two topics, timestamps out of order,
    chunks closed by size)."""
    import time

    from rosbags.rosbag2.storage_mcap import McapWriter

    from heli_bags import writer as writer_module

    rng = np.random.default_rng(4)
    messages = [(int(rng.integers(0, 2)), int(rng.integers(0, 10**12)), int(rng.integers(0, 10**6)))
                for _ in range(1500)]

    def write(path):
        writer = BagWriter(path, custom_data={'scenario': '{}'}, chunk_size=4096)
        conns = [writer.add_connection('/true_state', STATE_TYPE, [qos_reliable_volatile()]),
                 writer.add_connection('/clock', CLOCK_TYPE, [qos_reliable_volatile()])]
        for topic, stamp, tick in messages:
            writer.write(conns[topic], stamp, _state_cdr(tick, stamp) if topic == 0 else bytes(12 + tick % 7))
        writer.close()
        return (path / 'bag.mcap').read_bytes(), writer.message_counts()

    ours = write(tmp_path / 'fast' / 'bag')   # folder names of one length: the metadata holds the path

    def rosbags_storage_write(self, connection, timestamp, data):
        if self.chunk_opened is None:
            self.chunk_opened = time.monotonic()
        McapWriter.write(self, connection, timestamp, data)
        if self.chunk.bio.tell() >= self.chunk_size:
            self.close_chunk()

    def rosbags_bag_write(self, connection, timestamp_ns, data):
        self._writer.write(connection, int(timestamp_ns), data)

    monkeypatch.setattr(writer_module._ChunkedMcapWriter, 'write', rosbags_storage_write)
    monkeypatch.setattr(writer_module.BagWriter, 'write', rosbags_bag_write)
    theirs = write(tmp_path / 'slow' / 'bag')
    assert ours[1] == theirs[1] == {'/true_state': sum(1 for m in messages if m[0] == 0),
                                    '/clock': sum(1 for m in messages if m[0] == 1)}
    assert len(ours[0]) > 100_000 and ours[0] == theirs[0]
