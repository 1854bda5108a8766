"""`./heli run`'s exit status: 0 when the run and its bag are complete, 3 when the run completed but its bag
did not (a write error, a full disk), 130 when Ctrl-C stopped the flight. heli_run runs in this process,
its bag writer made to fail as a full disk does: the MCAP storage's write raises ENOSPC once two chunks
are complete, below the bag writer's own handling of the failure (the bag cut back to those chunks and
closed). For Ctrl-C heli_run is its own process, sent SIGINT a second into its real-time flight: the part
flown is written and the bag closed, with one line and no traceback."""

import errno
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from heli_bags.reader import open_bag
from heli_bags.writer import _ChunkedMcapWriter
from heli_runtime.wire import serialized_stamp_ns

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


INTERRUPTED_LINE = re.compile(r'interrupted: Ctrl-C stopped the flight at (?P<at>[0-9.]+) s of 30 s; the outputs '
                              r'below are of the part flown')


def _interrupted(argv, when, after_s):
    """heli_run with `argv`, SIGINT `after_s` s after the first output line containing `when`; (status, text).
    SIGINT's default action restored in the child: a background job of a non-interactive shell inherits it
    ignored."""
    from ament_index_python.packages import get_package_prefix
    exe = Path(get_package_prefix('heli_bringup')) / 'lib' / 'heli_bringup' / 'heli_run'
    proc = subprocess.Popen([str(exe), *argv], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if when in line:
                break
        assert proc.poll() is None, ''.join(lines)
        time.sleep(after_s)
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, ''.join(lines) + rest


def test_ctrl_c_writes_the_part_flown_closes_the_bag_and_exits_130(ros_domain_id, tmp_path):
    out, bag = tmp_path / 'out', tmp_path / 'bag'
    status, text = _interrupted(['--timing', 'realtime', '--duration', '30', '--no-figures', '--quiet', '--out',
                                 str(out), '--bag-dir', str(bag), '--domain-id', str(ros_domain_id)],
                                'integration starts', 1.0)
    assert status == run.EXIT_INTERRUPTED == 130, text[-3000:]
    assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, text[-3000:]
    said = [INTERRUPTED_LINE.fullmatch(line) for line in text.splitlines() if line.startswith('interrupted:')]
    assert len(said) == 1 and said[0], text[-3000:]
    at = float(said[0]['at'])
    assert 0.5 < at < 29.0, at
    t = np.load(out / 'trajectory.npz')['t']
    assert abs(t[-1] - at) < 0.01, (t[-1], at)
    written = json.loads((out / 'metrics.json').read_text())
    assert written['metrics'] and written['run']['interrupted'] is True
    with open_bag(bag) as reader:             # closed: opens without recovery
        stamps = [serialized_stamp_ns(data) for _, _, data in reader.messages(['/true_state'])]
    # The bag holds the flight to its last state: its newest true state is the trajectory's last (the clock
    # time its t = 0 stands for, plus t[-1]), give or take the state published as the flight stopped.
    last = written['run']['clock_start_s'] + t[-1]
    assert abs(stamps[-1] / 1e9 - last) < 0.01, (stamps[-1] / 1e9, last)


def test_ctrl_c_while_the_live_server_waits_for_a_client_writes_nothing(ros_domain_id, tmp_path):
    out = tmp_path / 'out'
    status, text = _interrupted(['--live', '--live-port', '0', '--live-wait', '60', '--no-figures', '--quiet',
                                 '--out', str(out), '--domain-id', str(ros_domain_id)], 'waiting up to 60 s', 0.5)
    assert status == 130 and 'Traceback' not in text, text[-3000:]
    assert text.splitlines()[-1] == 'interrupted: Ctrl-C before the flight started; no outputs written', text[-3000:]
    assert not out.exists()
