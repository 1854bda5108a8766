"""heli_testing.suite: the two passes of `./heli test` and the exit status they give."""

import subprocess

import pytest

from heli_testing import suite


def test_the_first_pass_spreads_the_unmarked_tests_and_the_second_runs_the_wallclock_ones_alone():
    (first_title, first), (second_title, second) = suite.passes(2)
    assert first == ['-m', 'not wallclock', '-n', '2', '--dist', 'worksteal']
    assert first_title == 'not wallclock, 2 workers'
    assert second == ['-m', 'wallclock'] and second_title == 'wallclock, one at a time'


def test_the_second_pass_collects_only_the_files_that_can_hold_a_wallclock_test(tmp_path):
    tests = tmp_path / 'ros2_ws' / 'src' / 'pkg' / 'test'
    tests.mkdir(parents=True)
    (tests / 'test_marked.py').write_text('pytestmark = pytest.mark.wallclock\n')
    (tests / 'test_flight.py').write_text('def test_x(realtime_flight):\n    pass\n')
    (tests / 'test_kill.py').write_text('def test_y(make_stack):\n    pass\n')
    (tests / 'test_plain.py').write_text('def test_z(tmp_path):\n    pass\n')
    (tests / 'helper.py').write_text('# wallclock\n')
    wanted = [f'ros2_ws/src/pkg/test/test_{name}.py' for name in ('flight', 'kill', 'marked')]
    assert suite.wallclock_files(tmp_path) == wanted
    assert suite.passes(2, ['a.py'])[1][1] == ['-m', 'wallclock', 'a.py']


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


def test_no_argument_runs_both_passes_and_reports_each(monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(suite.subprocess, 'call', lambda argv: calls.append(argv[3:]) or (0 if len(calls) == 1 else 1))
    monkeypatch.setattr(suite, 'clean_shared_memory', lambda: 'shared memory cleaned')
    assert suite.main([]) == 1
    assert calls == [arguments for _, arguments in suite.passes(suite.worker_count(), suite.wallclock_files())]
    out = capsys.readouterr().out
    assert 'wallclock, one at a time: exit status 1' in out and 'exit status 0' in out
    assert out.count('shared memory cleaned') == 2                # before each pass


def test_the_shared_memory_line_gives_the_tools_figures_or_why_it_did_not_run(monkeypatch):
    ran = []

    def fake_run(argv, **options):
        ran.append(argv[1:])
        return subprocess.CompletedProcess(argv, 0, stdout='shm.clean:\n0 ports in use\n2 segments in use\n'
                                                         '1 zombie ports cleaned\n5 zombie segments cleaned\n',
                                           stderr='')
    monkeypatch.setattr(suite.shutil, 'which', lambda name: '/venv/bin/fastdds')
    assert suite.clean_shared_memory(run=fake_run) == (
        'Fast DDS shared memory of dead processes (fastdds shm clean): 0 ports in use, 2 segments in use, '
        '1 zombie ports cleaned, 5 zombie segments cleaned')
    assert ran == [['shm', 'clean']]
    assert suite.clean_shared_memory(run=lambda argv, **o: subprocess.CompletedProcess(argv, 1, '', 'boom')) == (
        'Fast DDS shared memory: fastdds shm clean exited 1: boom')
    monkeypatch.setattr(suite.shutil, 'which', lambda name: None)
    assert suite.clean_shared_memory() == 'Fast DDS shared memory: not cleaned (no fastdds tool on PATH)'
