"""The verdicts of a pytest session's real-time flights: every retry and every test that ended not judged.

The separate-process real-time tests decide after each failed attempt with heli_testing.retry_policy and
hand the Decision to `apply`, which records it here, then prints it (a retry), fails the test or skips it as
not judged. The records are held in this process (a pytest session runs its tests in one process);
conftest.py prints `summary_lines()` in the terminal summary and fails the session with `session_failure()`
when more than MAX_NOT_JUDGED real-time tests ended not judged: a run in which the real-time flights judged
nothing must not pass as one in which they passed.
"""

import collections
import os

from heli_testing.retry_policy import FAIL, NOT_JUDGED, RETRY

# More real-time tests than this ending not judged fail the session.
MAX_NOT_JUDGED = 1

Record = collections.namedtuple('Record', 'test kind outcome text')


def current_test():
    """The node id of the test running now (pytest's PYTEST_CURRENT_TEST without its phase)."""
    current = os.environ.get('PYTEST_CURRENT_TEST', '')
    return current.rsplit(' (', 1)[0] if current else '(outside a test)'


class Registry:
    """The records of one session: `flown` {test id: its outcome, None until pytest reports it}, `records`
    the decisions in order."""

    def __init__(self):
        self.flown = {}
        self.records = []

    def flying(self, test=None):
        """Count `test` (default: the current one) as a real-time test of the session."""
        self.flown.setdefault(test or current_test(), None)

    def finished(self, test, outcome):
        """pytest's outcome of `test` ('passed', 'failed', 'skipped'), kept for the tests that flew."""
        if test in self.flown and self.flown[test] is None:
            self.flown[test] = outcome

    def record(self, decision, test=None):
        test = test or current_test()
        self.flying(test)
        self.records.append(Record(test, decision.kind, decision.outcome, decision.text))
        if decision.outcome == NOT_JUDGED:
            self.flown[test] = NOT_JUDGED

    def retries(self):
        return [r for r in self.records if r.outcome == RETRY]

    def not_judged(self):
        """The tests that ended not judged (one record each)."""
        return [r for r in self.records if r.outcome == NOT_JUDGED]

    def session_failure(self):
        """The line that says why the session fails, or None."""
        tests = sorted({r.test for r in self.not_judged()})
        if len(tests) <= MAX_NOT_JUDGED:
            return None
        return (f'real-time verdicts: FAILED: {len(tests)} real-time tests ended not judged (at most '
                f'{MAX_NOT_JUDGED} may): {", ".join(t.rsplit("::", 1)[-1] for t in tests)}')

    def summary_lines(self):
        """The terminal summary: one line of counts, then one line per retry and per test not judged."""
        if not self.flown and not self.records:
            return []
        outcomes = collections.Counter(o or 'unfinished' for o in self.flown.values())
        kinds = collections.Counter(r.kind for r in self.retries())
        failed_at_once = [r for r in self.records if r.outcome == FAIL]
        lines = [f'real-time verdicts: {len(self.flown)} real-time test(s) ('
                 + ', '.join(f'{n} {o}' for o, n in sorted(outcomes.items()))
                 + f'); {len(self.retries())} retr{"y" if len(self.retries()) == 1 else "ies"}'
                 + (f' ({", ".join(f"{k} {n}" for k, n in sorted(kinds.items()))})' if kinds else '')
                 + f'; {len(self.not_judged())} not judged; {len(failed_at_once)} failed by the retry policy']
        for r in self.records:
            if r.outcome in (RETRY, NOT_JUDGED):
                first = r.text.splitlines()[0] if r.text else ''
                lines.append(f'  {r.outcome}: {r.test}: {first[:300]}')
        return lines


REGISTRY = Registry()


def flying(registry=None):
    (registry or REGISTRY).flying()


def apply(decision, cause=None, tails='', registry=None):
    """Record `decision` (retry_policy.Decision) for the current test, then act on it: print a retry and
    return; fail the test (AssertionError, `tails` appended: the logs); skip it as not judged."""
    (registry or REGISTRY).record(decision)
    if decision.outcome == RETRY:
        print(decision.text)
        return decision
    if decision.outcome == FAIL:
        raise AssertionError(decision.text + (f'\n{tails}' if tails else '')) from cause
    import pytest
    pytest.skip(f'not judged: {decision.text}')
