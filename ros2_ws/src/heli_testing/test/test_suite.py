"""heli_testing.suite: the two passes of `./heli test` and the exit status they give."""

import pytest

from heli_testing import suite


def test_the_first_pass_spreads_the_unmarked_tests_and_the_second_runs_the_wallclock_ones_alone():
    (first_title, first), (second_title, second) = suite.passes(2)
    assert first == ['-m', 'not wallclock', '-n', '2', '--dist', 'worksteal']
    assert first_title == 'not wallclock, 2 workers'
    assert second == ['-m', 'wallclock'] and second_title == 'wallclock, one at a time'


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
    assert suite.main([]) == 1
    assert calls == [arguments for _, arguments in suite.passes(suite.worker_count())]
    out = capsys.readouterr().out
    assert 'wallclock, one at a time: exit status 1' in out and 'exit status 0' in out
