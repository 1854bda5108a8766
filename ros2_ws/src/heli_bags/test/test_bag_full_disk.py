"""A full disk or a failing bag writer never costs the run: one error line naming the bag and what was
kept, the bag closed at its last complete chunk (readable without recovery), the run's metrics and
figures still written. Also: channel metadata carries topic_type_hash, as rosbag2_storage_mcap writes.

Two ways to fail: a writer whose file raises ENOSPC after a byte budget (any machine), and a real 1 MiB
tmpfs under a recorded lockstep run (root only: `mount -t tmpfs`; skipped otherwise).
"""

import errno
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml
from rosbags.rosbag2.storage_mcap import McapReader

from heli_bags.metadata import channel_metadata, qos_reliable_volatile
from heli_bags.msgtypes import STATE_TYPE, type_hash, typestore
from heli_bags.reader import open_bag
from heli_bags.writer import RESERVE_BYTES, RESERVE_NAME, BagWriteFailed, BagWriter


def _state_cdr(tick):
    store = typestore()
    cls = store.types[STATE_TYPE]
    header = store.types['std_msgs/msg/Header'](stamp=store.types['builtin_interfaces/msg/Time'](
        sec=tick // 500, nanosec=(tick % 500) * 2_000_000), frame_id='world')
    msg = cls(header=header, eta=np.array([0.001 * tick, 0.0, 0.0]), eta_dot=np.zeros(3), tick=tick, status=0,
              link_id=0, signature_timestamp=0, signature=0)
    return bytes(store.serialize_cdr(msg, STATE_TYPE))


class FullAfter:
    """A file object that raises ENOSPC once `budget` bytes have been written (as a full disk does)."""

    def __init__(self, raw, budget):
        self.raw, self.budget = raw, budget

    def write(self, data):
        if self.raw.tell() + len(data) > self.budget:
            self.raw.write(bytes(data)[:max(0, self.budget - self.raw.tell())])   # a partial write
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.raw.write(data)

    def __getattr__(self, name):
        return getattr(self.raw, name)


def test_failing_writer_closes_the_bag_at_its_last_complete_chunk(tmp_path):
    path = tmp_path / 'bag'
    writer = BagWriter(path, custom_data={'scenario': '{"name": "t"}'}, chunk_size=4096)
    conn = writer.add_connection('/true_state', STATE_TYPE, [qos_reliable_volatile()])
    assert (path / RESERVE_NAME).stat().st_size == RESERVE_BYTES    # space held back for the summary
    writer.storage.bio = FullAfter(writer.storage.bio, 40_000)
    written = 0
    with pytest.raises(BagWriteFailed) as info:
        for k in range(5000):
            writer.write(conn, k * 2_000_000, _state_cdr(k))
            written += 1
    kept = info.value.kept['messages']
    chunks = info.value.kept['chunks']
    assert 0 < kept < written and chunks > 0
    assert str(info.value) == (
        f'{path}: writing a chunk failed ([Errno 28] No space left on device): recording stopped; bag closed at '
        f'its last complete chunk, keeping {kept} messages on 1 topics in {chunks} complete chunks, '
        f'{(kept - 1) * 0.002:.3f} s of log time')
    # Later writes and the close are no-ops; the bag opens without recovery and holds exactly the kept
    # messages, in order, intact.
    assert not (path / RESERVE_NAME).exists()                      # released for the summary
    writer.write(conn, 10 ** 10, _state_cdr(9999))
    writer.close()
    with open_bag(path) as bag:
        assert not bag.recovered
        stamps = [ts for _, ts, _ in bag.messages()]
        assert len(stamps) == kept and stamps == [k * 2_000_000 for k in range(kept)]
    info_yaml = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info_yaml['message_count'] == kept
    assert info_yaml['topics_with_message_count'][0]['message_count'] == kept


def test_channels_carry_topic_type_hash(tmp_path):
    path = tmp_path / 'bag'
    writer = BagWriter(path)
    conn = writer.add_connection('/true_state', STATE_TYPE, [qos_reliable_volatile()])
    writer.write(conn, 1, _state_cdr(0))
    writer.close()
    assert sorted(p.name for p in path.iterdir()) == ['bag.mcap', 'metadata.yaml']   # reserve removed
    reader = McapReader(path / 'bag.mcap')
    reader.open()
    try:
        (channel,) = reader.channels.values()
        metadata = channel_metadata(channel.metadata)
    finally:
        reader.close()
    assert metadata['topic_type_hash'] == type_hash(STATE_TYPE)
    assert metadata['topic_type_hash'].startswith('RIHS01_')
    assert 'offered_qos_profiles' in metadata


def _can_mount_tmpfs(directory):
    if os.geteuid() != 0 or not shutil.which('mount'):
        return False
    result = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=1m', 'tmpfs', str(directory)],
                            capture_output=True)
    return result.returncode == 0


def test_full_tmpfs_under_a_recorded_run_keeps_the_run(ros_domain_id, tmp_path):
    """heli_run with its bag on a 1 MiB tmpfs: the disk fills after about 2 s of the 4 s run; the run
    completes, prints one error line, writes its metrics, and the bag opens with what was kept."""
    disk = tmp_path / 'disk'
    disk.mkdir()
    if not _can_mount_tmpfs(disk):
        pytest.skip('needs root to mount a tmpfs')
    try:
        out = tmp_path / 'out'
        run = subprocess.run([sys.executable, '-m', 'heli_bringup.run', '--duration', '4', '--no-figures',
                              '--out', str(out), '--bag-dir', str(disk / 'bag')],
                             capture_output=True, text=True, timeout=240)
        assert run.returncode == 3, run.stderr[-2000:]   # completed, its bag did not
        errors = [line for line in run.stdout.splitlines() + run.stderr.splitlines()
                  if line.startswith('error:')]
        assert len(errors) == 1, errors
        assert errors[0].startswith(f'error: {disk / "bag"}: writing ') and \
            'No space left on device' in errors[0] and 'bag closed at its last complete chunk' in errors[0], errors[0]
        metrics = json.loads((out / 'metrics.json').read_text())
        assert metrics, 'no metrics written'
        with open_bag(disk / 'bag') as bag:
            assert not bag.recovered and bag.message_count > 0
    finally:
        subprocess.run(['umount', str(disk)], check=False)
