"""heli_testing.suite: the two passes of `./heli test` and the exit status they give."""

import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from heli_testing import suite, verdicts


def test_the_first_pass_spreads_the_unmarked_tests_and_the_others_run_the_wallclock_ones_one_at_a_time():
    (first_title, first), (second_title, second), (last_title, last) = suite.passes(2)
    assert first == ['-m', 'not wallclock', '-n', '2', '--dist', 'worksteal']
    assert first_title == 'not wallclock, 2 workers, SCHED_IDLE'
    assert second == ['-m', 'wallclock and not alone'] and second_title == 'wallclock, one at a time'
    assert last == ['-m', 'alone'] and last_title == 'alone, one at a time, after the others'


def test_the_second_pass_collects_only_the_files_that_can_hold_a_wallclock_test(tmp_path):
    tests = tmp_path / 'ros2_ws' / 'src' / 'pkg' / 'test'
    tests.mkdir(parents=True)
    (tests / 'test_marked.py').write_text('pytestmark = pytest.mark.wallclock\n')
    (tests / 'test_flight.py').write_text('def test_x(realtime_flight):\n    pass\n')
    (tests / 'test_kill.py').write_text('def test_y(make_stack):\n    pass\n')
    (tests / 'test_last.py').write_text('@pytest.mark.alone\ndef test_w():\n    pass\n')
    (tests / 'test_plain.py').write_text('def test_z(tmp_path):\n    pass\n')
    (tests / 'helper.py').write_text('# wallclock\n')
    wanted = [f'ros2_ws/src/pkg/test/test_{name}.py' for name in ('flight', 'kill', 'last', 'marked')]
    assert suite.wallclock_files(tmp_path) == wanted
    assert suite.passes(2, ['a.py'])[1][1] == ['-m', 'wallclock and not alone', 'a.py']
    assert suite.passes(2, ['a.py'])[2][1] == ['-m', 'alone', 'a.py']


def test_the_suites_wallclock_files_hold_every_wallclock_test():
    files = suite.wallclock_files()
    assert 'ros2_ws/src/heli_bringup/test/test_fault_injection.py' in files
    assert 'ros2_ws/src/heli_bringup/test/test_stack_realtime.py' in files
    assert 'ros2_ws/src/heli_control/test/test_sdu.py' not in files


@pytest.mark.parametrize('cpus, workers', [(None, None), (1, 1), (0, 1), (8, 8)])
def test_one_worker_per_cpu_and_at_least_one(cpus, workers, monkeypatch):
    monkeypatch.setattr(suite.os, 'cpu_count', lambda: 3)
    assert suite.worker_count(cpus) == (3 if workers is None else workers)


@pytest.mark.parametrize('statuses, status', [
    ([0, 0], 0),
    ([0, suite.NO_TESTS_COLLECTED], 0),      # a selection may leave one pass empty
    ([1, 0], 1),
    ([0, 2], 2),
    ([suite.NO_TESTS_COLLECTED, 1], 1),
    ([3, 1], 3),                             # the first failing pass's
])
def test_the_suite_fails_with_the_first_failing_pass(statuses, status):
    assert suite.combined_status(statuses) == status


def test_arguments_run_pytest_once_with_exactly_those(monkeypatch):
    calls = []
    monkeypatch.setattr(suite.subprocess, 'call', lambda argv: calls.append(argv) or 4)
    assert suite.main(['-k', 'sdu']) == 4
    assert [argv[1:] for argv in calls] == [['-m', 'pytest', '-k', 'sdu']]


class FakePass:
    """A pass that has run: writes `output` into the stdout it was given and exits with `status`."""
    started = []

    def __init__(self, argv, stdout=None, **options):
        self.argv, self.options, self.pid = argv, options, None
        FakePass.started.append(self)
        self.status = 1 if argv[-1] == 'fails' else 0
        if stdout is not None:
            stdout.write(f'output of {argv[-1]}\n'.encode())

    def wait(self, timeout=None):
        return self.status

    def poll(self):
        return self.status


def test_no_argument_runs_both_passes_at_once_and_reports_each(monkeypatch, tmp_path):
    FakePass.started = []
    monkeypatch.setattr(suite.subprocess, 'Popen', FakePass)
    monkeypatch.setattr(suite, 'FIRST_PASS_LOG', tmp_path / 'first.log')
    out = io.StringIO()
    monkeypatch.setattr(suite.sys, 'stdout', out)
    assert suite.main([]) == 0
    wanted = [[sys.executable, '-m', 'pytest', *arguments]
              for _, arguments in suite.passes(suite.worker_count(), suite.wallclock_files())]
    assert [p.argv for p in FakePass.started] == wanted
    background, foreground, last = FakePass.started
    assert background.options['preexec_fn'] is suite.lowest_priority and background.options['start_new_session']
    assert foreground.options == last.options
    carried = foreground.options['env'][verdicts.NOT_JUDGED_FILE_ENV]
    assert carried.endswith('not_judged.txt') and verdicts.NOT_JUDGED_FILE_ENV not in os.environ
    assert 'output of' in (tmp_path / 'first.log').read_text()


def test_every_status_and_time_is_reported_and_the_background_log_printed_whole(tmp_path):
    FakePass.started = []
    out = io.StringIO()
    statuses = suite.run_all(('first', ['pytest', 'passes']), ('second', ['pytest', 'fails']),
                             ('last', ['pytest', 'passes']), log_path=tmp_path / 'log' / 'first.log', popen=FakePass,
                             out=out)
    assert statuses == (0, 1, 0)
    text = out.getvalue()
    assert text.index('===== ./heli test: second, while first runs in the background') < text.index(
        '===== ./heli test: first =====\noutput of passes\n') < text.index('===== ./heli test: last =====')
    assert re.search(r'first: exit status 0, \d+ s; second: exit status 1, \d+ s; last: exit status 0, \d+ s; '
                     r'in all \d+ s =====\n$', text), text
    assert suite.combined_status(statuses) == 1


def test_the_background_pass_runs_at_the_lowest_priority():
    child = subprocess.run([sys.executable, '-c', 'import os; print(os.sched_getscheduler(0), os.nice(0))'],
                           preexec_fn=suite.lowest_priority, capture_output=True, text=True, check=True)
    assert child.stdout.split() == [str(os.SCHED_IDLE), str(suite.BACKGROUND_NICE)]


def test_an_interrupted_suite_stops_the_background_pass_and_what_it_started(tmp_path, monkeypatch):
    """Ctrl-C during the foreground pass: the background pass's whole session is stopped, a grandchild
    that ignores SIGINT included."""
    pid_file = tmp_path / 'grandchild.pid'
    # The grandchild writes its pid once it ignores SIGINT: only the SIGKILL to the whole session ends it.
    grandchild_code = (f'import os, signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                       f'open({str(pid_file)!r}, "w").write(str(os.getpid())); time.sleep(60)')
    script = (f'import subprocess, sys, time; subprocess.Popen([sys.executable, "-c", {grandchild_code!r}]); '
              f'time.sleep(60)')

    def interrupted_foreground(argv, **options):
        if argv[-1] == 'foreground':
            deadline = time.monotonic() + 20
            while not pid_file.exists() or not pid_file.read_text():
                assert time.monotonic() < deadline, 'the background pass never started its grandchild'
                time.sleep(0.05)
            raise KeyboardInterrupt
        return subprocess.Popen(argv, **options)

    monkeypatch.setattr(suite.stop_session, '__defaults__', (0.5,))   # grace_s
    with pytest.raises(KeyboardInterrupt):
        suite.run_all(('first', [sys.executable, '-c', script]), ('second', ['foreground']), ('last', ['never']),
                      log_path=tmp_path / 'first.log', popen=interrupted_foreground, out=io.StringIO())
    grandchild = int(pid_file.read_text())
    deadline = time.monotonic() + 5
    while Path(f'/proc/{grandchild}').exists() and Path(f'/proc/{grandchild}/stat').read_text().split()[2] != 'Z':
        assert time.monotonic() < deadline, f'grandchild {grandchild} of the background pass still runs'
        time.sleep(0.05)
