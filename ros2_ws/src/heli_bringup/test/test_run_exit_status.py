"""`./heli run`'s exit status: 0 when the run and its bag are complete, 3 when the run completed but its bag
did not (a write error, a full disk). heli_run runs in this process, its bag writer made to fail as a full
disk does: the MCAP storage's write raises ENOSPC once two chunks are complete, below the bag writer's
own handling of the failure (the bag cut back to those chunks and closed)."""

import errno
import json
import os
import re

import numpy as np
import pytest
import yaml

from heli_bags.reader import open_bag
from heli_bags.writer import _ChunkedMcapWriter

from heli_bringup import run

KEPT_CHUNKS = 2
FAILED_LINE = re.compile(r'error: (?P<bag>\S+): writing a chunk failed \(\[Errno 28\] No space left on device\): '
                         r'recording stopped; bag closed at its last complete chunk, keeping (?P<messages>\d+) '
                         r'messages on \d+ topics in (?P<chunks>\d+) complete chunks, [0-9.]+ s of log time')


def _run(tmp_path, domain):
    out, bag = tmp_path / 'out', tmp_path / 'bag'
    status = run.main(['--duration', '2', '--no-figures', '--out', str(out), '--bag-dir', str(bag),
                       '--domain-id', str(domain)])
    return status, out, bag


def _error_lines(text):
    return [line for line in text.splitlines() if line.startswith('error:')]


def test_a_complete_run_and_bag_exit_0(ros_domain_id, tmp_path, capfd):
    status, out, bag = _run(tmp_path, ros_domain_id)
    stdout, stderr = capfd.readouterr()
    assert status == 0, stderr[-3000:]
    assert not _error_lines(stdout + stderr), stderr[-3000:]
    assert f'bag: {bag}/ (' in stdout and (out / 'metrics.json').is_file()


def test_a_run_whose_bag_failed_exits_3_with_one_error_line_and_its_outputs(ros_domain_id, tmp_path, capfd,
                                                                          monkeypatch):
    real_write = _ChunkedMcapWriter.write

    def full_after_kept_chunks(storage, connection, timestamp, data):
        if storage.chunks_written >= KEPT_CHUNKS:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(storage, connection, timestamp, data)

    monkeypatch.setattr(_ChunkedMcapWriter, 'write', full_after_kept_chunks)
    status, out, bag = _run(tmp_path, ros_domain_id)
    stdout, stderr = capfd.readouterr()
    assert status == run.EXIT_BAG_FAILED == 3, stderr[-3000:]

    # One error line, on stderr, naming the bag and the reason (the recorder's own log line aside).
    assert not _error_lines(stdout), stdout
    (line,) = _error_lines(stderr)
    failed = FAILED_LINE.fullmatch(line)
    assert failed, line
    assert failed['bag'] == str(bag) and int(failed['chunks']) == KEPT_CHUNKS, line

    # The run's outputs and report as for a run without a bag failure.
    doc = json.loads((out / 'metrics.json').read_text())
    assert doc['run']['completed'] and doc['metrics']
    with np.load(out / 'trajectory.npz') as traj:
        assert traj['t'][-1] == pytest.approx(2.0, abs=0.01)
    assert 'ROS 2 lockstep run' in stdout and f'outputs in {out}/' in stdout

    # The bag holds its complete chunks, readable without recovery: the messages the line says it kept.
    kept = int(failed['messages'])
    assert kept > 0
    with open_bag(bag) as reader:
        assert not reader.recovered
        assert reader.message_count == kept
        assert sum(1 for _ in reader.messages()) == kept
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == kept


def test_help_lists_the_exit_statuses(capsys):
    with pytest.raises(SystemExit) as done:
        run.main(['--help'])
    assert done.value.code == 0
    text = capsys.readouterr().out
    epilog = text[text.index('exit status:'):]
    for status in range(4):
        assert re.search(rf'^  {status}  \S', epilog, re.M), epilog
    assert re.search(r'^  3  .*bag failed', epilog, re.M), epilog
