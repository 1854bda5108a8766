"""`./heli run` progress: one self-overwriting line on a terminal (simulated time, speed, time left),
nothing in a pipe or with --quiet. The formatting is tested on its own; heli_run is run on a
pseudo-terminal and through a pipe."""

import io
import os
import pty
import select
import subprocess
import time
from pathlib import Path

import pytest

from heli_offline.progress import ProgressLine, format_progress


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_format_progress_gives_time_speed_and_eta():
    assert format_progress(40.0, 100.0, 20.0) == 'sim 40.0 / 100.0 s  2.00x real time  ETA 30 s'
    assert format_progress(0.0, 100.0, 1.5) == 'sim 0.0 / 100.0 s  0.00x real time  ETA -'
    assert format_progress(100.0, 100.0, 50.0) == 'sim 100.0 / 100.0 s  2.00x real time  done'
    assert format_progress(0.0, 100.0, 0.0) == 'sim 0.0 / 100.0 s  0.00x real time  ETA -'


def test_progress_line_overwrites_itself_on_a_terminal_and_clears_at_the_end():
    now = [0.0]
    out = FakeTerminal()
    line = ProgressLine(100.0, stream=out, clock=lambda: now[0])
    assert line.enabled
    now[0] = 10.0
    line.update(25.0)
    now[0] = 20.0
    line.update(50.0)
    first = 'sim 25.0 / 100.0 s  2.50x real time  ETA 30 s'
    second = 'sim 50.0 / 100.0 s  2.50x real time  ETA 20 s'
    assert out.getvalue() == '\r' + first + '\r' + second
    line.finish()
    assert out.getvalue().endswith('\r' + ' ' * len(second) + '\r')


@pytest.mark.parametrize('stream,quiet', [(io.StringIO(), False), (FakeTerminal(), True)], ids=['pipe', 'quiet'])
def test_progress_line_is_silent_in_a_pipe_or_quiet(stream, quiet):
    line = ProgressLine(100.0, stream=stream, quiet=quiet)
    assert not line.enabled
    line.update(50.0)
    line.finish()
    assert stream.getvalue() == ''


def test_run_stack_reports_progress_until_the_end_of_the_run(ros_domain_id):
    # Whatever the machine's speed, the periodic reports climb and the last one is the run's end.
    from heli_offline.scenario import load_scenario

    from heli_bringup.harness import run_stack
    seen = []
    run_stack(load_scenario('paper', {'duration': 1.0}), domain_id=ros_domain_id, progress=seen.append,
              progress_period=0.05)
    assert seen and seen == sorted(seen), seen
    assert seen[-1] == pytest.approx(1.0, abs=1e-9), seen


def _heli_run():
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix('heli_bringup')) / 'lib' / 'heli_bringup' / 'heli_run')


def _args(tmp_path, domain):
    return [_heli_run(), '--duration', '4', '--no-bag', '--no-figures', '--out', str(tmp_path / 'out'),
            '--domain-id', str(domain)]


def _on_a_terminal(argv):
    """(exit status, everything the command wrote) of `argv` run with stdout and stderr on a pseudo-terminal."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave)
    os.close(slave)
    chunks, deadline = [], time.monotonic() + 120.0
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 0.5)
        if ready:
            try:
                data = os.read(master, 4096)
            except OSError:          # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(timeout=30), b''.join(chunks).decode(errors='replace')


def test_heli_run_shows_progress_on_a_terminal_only(ros_domain_id, tmp_path):
    # On a terminal: progress lines with the simulated time, the speed and the time left, the last one at
    # the end of the run however fast it went, then the report.
    code, text = _on_a_terminal(_args(tmp_path, ros_domain_id))
    assert code == 0, text
    updates = [u.strip() for u in text.split('\r') if u.startswith('sim ')]
    assert updates, text
    assert all(' / 4.0 s  ' in u and 'x real time  ' in u and ('ETA' in u or 'done' in u) for u in updates), updates
    assert updates[-1].startswith('sim 4.0 / 4.0 s  '), updates
    assert 'ROS 2 lockstep run' in text and 'RMS |e1|' in text

    # On a terminal with --quiet, and through a pipe: the report only.
    code, text = _on_a_terminal(_args(tmp_path, ros_domain_id) + ['--quiet'])
    assert code == 0 and 'ROS 2 lockstep run' in text and 'real time  ETA' not in text, text
    done = subprocess.run(_args(tmp_path, ros_domain_id), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert 'ROS 2 lockstep run' in done.stdout
    assert 'real time  ETA' not in done.stderr + done.stdout and '\r' not in done.stderr, done.stderr
