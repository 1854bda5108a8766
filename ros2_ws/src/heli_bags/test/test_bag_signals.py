"""heli_record as its own process, recording a realtime stack (heli_run --timing realtime in another
process): SIGINT and SIGTERM close the bag cleanly; SIGKILL leaves a bag that open_bag(recover=True)
reads, with every message of every complete chunk and at most the pending chunk lost (README: at most 64 KiB
or 0.5 s), and that `heli_report --recover` reads (refused, naming the flag, without it)."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

import heli_bags as bag_io
from heli_bags import report as bag_report

CHUNK = bag_io.DEFAULT_CHUNK_SIZE
MAX_AGE = bag_io.DEFAULT_MAX_CHUNK_AGE


def _exe(name, package='heli_bags'):
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix(package)) / 'lib' / package / name)


@pytest.fixture
def realtime_stack(ros_domain_id, tmp_path):
    """The four nodes in one process, realtime, on this test's domain; stopped at the end."""
    proc = subprocess.Popen([_exe('heli_run', 'heli_bringup'), '--timing', 'realtime', '--duration', '40', '--no-bag',
                             '--no-figures', '--out', str(tmp_path / 'stack'), '--domain-id', str(ros_domain_id)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    yield proc
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _start_recorder(bag, log):
    return subprocess.Popen([_exe('heli_record'), '-o', str(bag), '--scenario', 'paper', '--timing', 'realtime'],
                            stdout=log, stderr=subprocess.STDOUT)


def _wait_recording(bag, proc, mcap_bytes=0, timeout=40.0):
    """Until the recorder has added the servo_command topic (and written mcap_bytes of chunks)."""
    deadline = time.monotonic() + timeout
    mcap = bag / f'{bag.name}.mcap'
    while time.monotonic() < deadline:
        assert proc.poll() is None, 'heli_record exited early'
        meta = bag / 'metadata.yaml'
        if meta.exists() and '/servo_command' in meta.read_text() and (
                mcap.exists() and mcap.stat().st_size >= mcap_bytes):
            return
        time.sleep(0.05)
    raise AssertionError(f'heli_record recorded nothing within {timeout} s')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_closes_the_bag_cleanly(realtime_stack, tmp_path, sig):
    bag = tmp_path / 'bag'
    log_path = tmp_path / 'record.log'
    with open(log_path, 'w') as log:
        rec = _start_recorder(bag, log)
        try:
            _wait_recording(bag, rec)
            time.sleep(1.0)
            rec.send_signal(sig)
            assert rec.wait(timeout=20) == 0
        finally:
            if rec.poll() is None:
                rec.kill()
    summary = [line for line in log_path.read_text().splitlines() if line.startswith('heli_record: ')]
    assert summary, log_path.read_text()
    reported = int(summary[-1].split(': ')[2].split()[0])
    with bag_io.open_bag(bag) as opened:           # strict: footer, summary and metadata all present
        assert not opened.recovered
        assert opened.message_count == reported > 100
        for topic in ('/true_state', '/measured_state', '/reference', '/servo_command', '/rise_state'):
            assert opened.topics[topic].count > 0, topic
        assert opened.custom_data['timing'] == 'realtime' and opened.custom_json('scenario')['name'] == 'paper'
        traj = bag_io.read_trajectory(opened)
    assert len(traj.t) > 100 and traj.meta['timing'] == 'realtime'
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == reported


def test_sigkill_keeps_every_complete_chunk(realtime_stack, tmp_path, capsys):
    from mcap.exceptions import EndOfFile
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader

    bag = tmp_path / 'bag'
    with open(tmp_path / 'record.log', 'w') as log:
        rec = _start_recorder(bag, log)
        try:
            _wait_recording(bag, rec, mcap_bytes=4 * CHUNK)
            time.sleep(0.3)
            killed_ns = time.time_ns()
            rec.send_signal(signal.SIGKILL)
            rec.wait(timeout=10)
        finally:
            if rec.poll() is None:
                rec.kill()
    mcap = bag / 'bag.mcap'
    with pytest.raises(bag_io.BagError, match='truncated or not closed'):
        bag_io.open_bag(bag)
    with bag_io.open_bag(bag, recover=True) as opened:
        assert opened.recovered and opened.recovered_chunks >= 4
        recovered = opened.message_count
        # What the metadata.yaml written at the start keeps: custom data, topics, hashes, QoS.
        assert opened.custom_json('scenario')['name'] == 'paper' and opened.custom_data['git_revision']
        for topic in ('/true_state', '/measured_state', '/reference', '/servo_command', '/rise_state'):
            info = opened.topics[topic]
            assert info.count > 0 and info.digest == bag_io.type_hash(info.msgtype), topic
            assert info.offered_qos, topic
        ticks = [opened.decode('/true_state', d).tick for _, _, d in opened.messages(topics=['/true_state'])]
        last_ns = max(t for _, t, _ in opened.messages())
        traj = bag_io.read_trajectory(opened)
    assert len(traj.t) > 100
    # In recorded order. Not asserted hole-free: across processes a sample the transport lost is repaired
    # from the publisher's history, which the stack keeps 10 deep (20 ms at 500 Hz), and on a loaded
    # machine some are lost before the recorder sees them; the in-process recorder of heli_run loses
    # none (test_bag_lockstep counts published against recorded).
    assert ticks == sorted(ticks) and len(ticks) > 100
    # Everything up to the last written chunk: the message indexes written after each chunk (records
    # the recovery does not read) list as many messages as were recovered from the chunks.
    indexed, chunks = 0, 0
    with open(mcap, 'rb') as fh:
        # The file ends without summary and footer: reading it through must end in EndOfFile, and in nothing
        # else (a corrupt record, a bad CRC would be a defect of the recorder).
        with pytest.raises(EndOfFile):
            for record in StreamReader(fh, emit_chunks=True).records:
                chunks += isinstance(record, Chunk)
                if isinstance(record, MessageIndex):
                    indexed += len(record.records)
    assert chunks == opened.recovered_chunks
    assert 0 <= recovered - indexed <= CHUNK // 60      # equal unless the kill fell between chunk and index
    # README: a SIGKILL loses at most 64 KiB or 0.5 s of data, whichever is less (the pending chunk is
    # closed when CHUNK bytes full or MAX_AGE s old). The newest recovered message was received at most
    # that long before the kill.
    lost_s = (killed_ns - last_ns) / 1e9
    print(f'SIGKILL: {recovered} messages in {opened.recovered_chunks} complete chunks recovered; the newest '
          f'{lost_s * 1e3:.0f} ms before the kill')
    assert CHUNK == 64 * 1024 and MAX_AGE == 0.5
    assert 0.0 <= lost_s <= MAX_AGE, f'{lost_s:.3f} s of data lost, more than the {MAX_AGE} s README claims'

    # The bag tools read it with --recover, and refuse it without, in one line that names the flag.
    report_dir = tmp_path / 'report'
    assert bag_report.main([str(bag), '--recover', '--no-figures', '--out', str(report_dir)]) == 0
    out = capsys.readouterr()
    assert 'warning: ' in out.err and 'recovered' in out.err, out.err
    assert json.loads((report_dir / 'metrics.json').read_text())['metrics']['samples'] == len(traj.t)
    with pytest.raises(SystemExit) as info:
        bag_report.main([str(bag), '--no-figures', '--out', str(tmp_path / 'refused')])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and 'truncated or not closed' in err[0] \
        and '--recover' in err[0], err
    os.remove(mcap)
