"""`./heli run` progress: a tqdm bar on a terminal (simulated time against the duration, speed, time
left), left with the final state when the run ends; nothing in a pipe or with --quiet. The text is tested
on its own; heli_run is run on a pseudo-terminal and through a pipe."""

import io
import os
import pty
import re
import select
import subprocess
import time
from pathlib import Path

import pytest

from heli_offline.progress import ProgressLine, format_progress


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_format_progress_gives_time_speed_and_time_left():
    assert format_progress(40.0, 100.0, 20.0) == 'sim 40.0 / 100.0 s  40%|████      | 2.00x real time, 00:30 left'
    assert format_progress(100.0, 100.0, 50.0) == 'sim 100.0 / 100.0 s 100%|██████████| 2.00x real time, done'
    assert format_progress(30.0, 100.0, 50.0, ended=True) == \
        'sim 30.0 / 100.0 s  30%|███       | 0.60x real time, stopped'
    # No speed yet: no time left either.
    assert format_progress(0.0, 100.0, 0.0) == 'sim 0.0 / 100.0 s   0%|          | starting'
    assert format_progress(0.0, 100.0, 1.5) == 'sim 0.0 / 100.0 s   0%|          | starting'
    # A realtime run stops on the wall clock a tick short of its duration: done, as shown.
    assert format_progress(19.998, 20.0, 20.0) == 'sim 20.0 / 20.0 s 100%|█████████▉| 1.00x real time, done'
    # Given a width, the bar fills it.
    assert len(format_progress(40.0, 100.0, 20.0, ncols=90)) == 90


# One drawing of the bar: what tqdm writes after a carriage return.
DRAWN = re.compile(r'sim (\d+\.\d) / (\d+\.\d) s +\d+%\|[^|]*\| (.*)')


# The nodes' log records share the terminal with the bar and may land inside one of its drawings (whose
# \r then comes after them): they are taken out, with their colour codes, before the drawings are read.
LOG_RECORD = re.compile(r'\x1b\[[0-9;]*m|\[(?:DEBUG|INFO|WARN|ERROR|FATAL)\] \[[0-9.]+\] \[[^\]]+\]: [^\r\n\x1b]*')


def _drawings(text):
    parts = re.split(r'[\r\n]|(?=sim \d+\.\d / )', LOG_RECORD.sub('', text))
    return [m for m in (DRAWN.fullmatch(part.strip()) for part in parts) if m]


def test_progress_bar_redraws_at_every_report_and_stays_at_the_end():
    out = FakeTerminal()
    line = ProgressLine(100.0, stream=out)
    assert line.enabled and out.getvalue() == ''            # nothing drawn before the first report
    time.sleep(0.01)
    line.update(25.0)
    line.update(50.0)
    line.finish()
    line.finish()                                          # idempotent
    text = out.getvalue()
    drawn = _drawings(text)
    assert [(m[1], m[2]) for m in drawn] == [('25.0', '100.0'), ('50.0', '100.0'), ('50.0', '100.0')], text
    assert all(re.fullmatch(r'\d+\.\d\dx real time, \d\d:\d\d left', m[3]) for m in drawn[:2]), text
    assert re.fullmatch(r'\d+\.\d\dx real time, stopped', drawn[-1][3]), text
    assert text.startswith('\r') and text.endswith('\n') and text.count('\n') == 1, repr(text)


def test_progress_bar_says_done_at_the_end_of_the_duration():
    out = FakeTerminal()
    line = ProgressLine(4.0, stream=out)
    line.update(4.0)
    line.finish()
    assert _drawings(out.getvalue())[-1][3].endswith('x real time, done'), out.getvalue()


def test_progress_bar_draws_nothing_without_a_report():
    out = FakeTerminal()
    line = ProgressLine(4.0, stream=out)
    line.finish()
    assert out.getvalue() == ''


@pytest.mark.parametrize('stream,quiet', [(io.StringIO(), False), (FakeTerminal(), True)], ids=['pipe', 'quiet'])
def test_progress_bar_is_silent_in_a_pipe_or_quiet(stream, quiet):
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
    # On a terminal: the bar with the simulated time against the duration, the speed and the time left;
    # however fast the run went, its last drawing is the end of the run (done), then the report.
    code, text = _on_a_terminal(_args(tmp_path, ros_domain_id))
    assert code == 0, text
    drawn = _drawings(text)
    assert drawn, text
    assert all(m[2] == '4.0' for m in drawn), text
    assert all(m[3] == 'starting' or re.fullmatch(r'\d+\.\d\dx real time, (\d\d:\d\d left|done)', m[3])
               for m in drawn), text
    assert drawn[-1][1] == '4.0' and drawn[-1][3].endswith('x real time, done'), text
    assert 'ROS 2 lockstep run' in text and 'RMS |e1|' in text
    assert text.index('x real time, done') < text.index('ROS 2 lockstep run'), text

    # On a terminal with --quiet, and through a pipe: the report only.
    code, text = _on_a_terminal(_args(tmp_path, ros_domain_id) + ['--quiet'])
    assert code == 0 and 'ROS 2 lockstep run' in text and not _drawings(text), text
    done = subprocess.run(_args(tmp_path, ros_domain_id), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert 'ROS 2 lockstep run' in done.stdout
    assert not _drawings(done.stderr + done.stdout) and '\r' not in done.stderr, done.stderr
