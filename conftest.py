"""Test-session set-up shared by every package's tests.

DDS isolation: tests that start ROS 2 nodes take a domain id from the `ros_domain_id` fixture. Ids are
claimed with an exclusive lock file per id (/tmp/heli-ros-domains/<id>.lock) held for the test's
duration, so two test sessions on one machine, or a test and a developer's own stack started through
the same fixture, never share a domain. Discovery stays on this host.
"""

import contextlib
import os
import signal

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from heli_testing.domains import claim_domain  # noqa: E402


@pytest.fixture
def ros_domain_id(monkeypatch):
    """A DDS domain id of its own for one test; also set as ROS_DOMAIN_ID for child processes."""
    domain, handle = claim_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    try:
        yield domain
    finally:
        handle.close()


# Realtime flights of the separate-process stack run with the settings README says to run it with: the
# nodes on SCHED_FIFO REALTIME_NODE_PRIORITY with gc_mode freeze, the test's observers (probe, monitor)
# just below. Where the OS refuses SCHED_FIFO all stay on normal scheduling (gc_mode auto).
REALTIME_NODE_PRIORITY = 40
REALTIME_OBSERVER_PRIORITY = 30


class RealtimeFlight:
    def __init__(self):
        from heli_runtime.realtime import fifo_permitted
        # HELI_TEST_FIFO=0 flies them on normal scheduling (to compare).
        self.fifo = os.environ.get('HELI_TEST_FIFO', '1') != '0' and fifo_permitted()

    def parameters(self, parameters):
        """Stack node parameters ({node: values}) with rt_priority set where SCHED_FIFO is permitted."""
        if self.fifo:
            for values in parameters.values():
                values['rt_priority'] = REALTIME_NODE_PRIORITY
                values['gc_mode'] = 'freeze'
        return parameters

    def launch_arguments(self):
        """The same settings as arguments of heli_stack.launch.py."""
        return [f'rt_priority:={REALTIME_NODE_PRIORITY}', 'gc_mode:=freeze'] if self.fifo else []

    @property
    def observer_priority(self):
        """The observers' SCHED_FIFO priority, 0 where SCHED_FIFO is not used."""
        return REALTIME_OBSERVER_PRIORITY if self.fifo else 0

    def observer(self):
        """Context manager: the calling thread (and the threads it starts) on SCHED_FIFO below the nodes."""
        from heli_runtime.realtime import fifo_thread
        return fifo_thread(REALTIME_OBSERVER_PRIORITY) if self.fifo else contextlib.nullcontext(False)


def pytest_collection_modifyitems(items):
    # A test that asks for a real-time flight or a separate-process fault stack is judged against the
    # wall clock: it carries the `wallclock` mark without saying so (heli_testing.suite runs it alone).
    from heli_testing.suite import WALLCLOCK_FIXTURES
    for item in items:
        if WALLCLOCK_FIXTURES.intersection(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.wallclock)


@pytest.fixture
def realtime_flight():
    return RealtimeFlight()


# Spinning SCHED_FIFO children would starve the test that waits for them, and the whole suite with it:
# the guard (heli_testing.fifo_guard) kills them once they hold 80 % of the CPUs for 15 s, and the test
# during which it did so fails with its line.
_fifo_guard = []


def pytest_sessionstart(session):
    # A session started in the background of a non-interactive shell inherits SIGINT as ignored, and so
    # would every process the tests start: `ros2 launch` would then never hear the SIGINT the tests send it
    # (what Ctrl-C in a terminal does). A Python handler here is reset to the default action in each child
    # at exec, so the children get SIGINT as a terminal user's processes do.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    from heli_runtime.realtime import fifo_permitted
    if fifo_permitted():
        from heli_testing.fifo_guard import FifoGuard
        _fifo_guard.append(FifoGuard().start())


# The real-time tests record every retry and every ending not judged (heli_testing.verdicts): the summary
# lists them, and the session fails when more than verdicts.MAX_NOT_JUDGED of them ended not judged.
def pytest_runtest_logreport(report):
    from heli_testing import verdicts
    if report.when == 'call' or report.outcome != 'passed':
        verdicts.REGISTRY.finished(report.nodeid, report.outcome)


def pytest_sessionfinish(session, exitstatus):
    for guard in _fifo_guard:
        guard.ran_to_the_end = guard.alive
        guard.stop()
    from heli_testing import verdicts
    if verdicts.REGISTRY.session_failure() and session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter):
    from heli_testing import verdicts
    for line in verdicts.REGISTRY.summary_lines():
        terminalreporter.write_line(line)
    why = verdicts.REGISTRY.session_failure()
    if why:
        terminalreporter.write_line(why, red=True, bold=True)
    for guard in _fifo_guard:
        terminalreporter.write_line(
            f'fifo guard: SCHED_FIFO children held at most {guard.saturation.peak_share:.0%} of the CPUs in a '
            f'{guard.period_s:g} s interval; killed {len(guard.events)} time(s); '
            f'{"ran to the end" if guard.ran_to_the_end else "STOPPED EARLY"}; '
            f'sampling errors: {guard.errors or "none"}')


@pytest.fixture(autouse=True)
def _no_spinning_fifo_children():
    seen = len(_fifo_guard[0].events) if _fifo_guard else 0
    yield
    if _fifo_guard and len(_fifo_guard[0].events) > seen:
        pytest.fail('fifo guard: ' + '; '.join(_fifo_guard[0].events[seen:]))

