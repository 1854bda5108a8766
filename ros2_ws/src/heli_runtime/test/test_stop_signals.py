"""heli_runtime.node_main.watch_stop_signals: a process whose main thread never comes back from a blocking
call still stops within the grace time of a SIGINT, saying where it was stuck."""

import signal
import subprocess
import sys
import time

import pytest

# Judged against the wall clock: ./heli test runs this file alone, after the rest.
pytestmark = pytest.mark.wallclock

PROGRAM = '''
import threading
from heli_runtime.node_main import watch_stop_signals
stop = []
watch_stop_signals('probe', stop, ['a blocking call'], grace_s=0.5)
print('ready', flush=True)
threading.Event().wait()        # the main thread never returns to the spin loop
'''


def _run_to_its_end(program, ready, timeout, send=None):
    """Run `program` in a child Python until it exits by itself, after it printed `ready` (and after
    `send`, a signal sent at that line); (exit status, s from that line to the exit, its stderr)."""
    proc = subprocess.Popen([sys.executable, '-c', program], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == ready
        started = time.monotonic()
        if send is not None:
            proc.send_signal(send)
        status = proc.wait(timeout=timeout)
        took = time.monotonic() - started
    finally:
        proc.kill()
    return status, took, proc.stderr.read()


def test_a_stuck_main_thread_exits_within_the_grace_time_of_sigint():
    status, took, err = _run_to_its_end(PROGRAM, 'ready', 10, send=signal.SIGINT)
    assert status == 0, err
    assert 0.4 <= took < 5.0, took
    assert 'probe: still in a blocking call 0.5 s after the stop signal; exiting' in err, err
    assert 'Traceback' not in err, err


STALLED = '''
import re, sys, time
from heli_runtime.node_main import StallDump
watchdog = StallDump(after_s=1.0, rearm_s=0.1)
for _ in range(15):                # a loop that comes back every 0.1 s for 1.5 s: no dump
    watchdog.alive(time.monotonic())
    time.sleep(0.1)
print('stalling', flush=True)

def stuck_in_c_holding_the_gil():
    # A backtracking regular expression: the match runs in C for minutes and never releases the GIL.
    re.match(r'(a+)+$', 'a' * 40 + 'b')

stuck_in_c_holding_the_gil()
'''


def test_a_main_thread_stuck_in_c_holding_the_gil_gets_its_stack_dumped():
    """StallDump (the spin loop's watchdog): nothing while the loop comes back; once it stays away longer than
    `after_s`, faulthandler's SIGALRM handler writes the stuck thread's Python stack to stderr, although that
    thread holds the GIL (where the Python stop timer of watch_stop_signals cannot run)."""
    proc = subprocess.Popen([sys.executable, '-c', STALLED], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == 'stalling'
        stalled = time.monotonic()
        time.sleep(2.5)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    err = proc.stderr.read()
    assert time.monotonic() - stalled >= 2.5
    assert err.count('(most recent call first)') == 1, err     # one dump, of the one thread
    assert 'in stuck_in_c_holding_the_gil' in err, err
    assert 'Traceback' not in err, err


def test_the_stall_delay_comes_from_the_environment_or_is_refused_by_name():
    from heli_runtime.node_main import STALL_DUMP_S, StallDump, stall_dump_s
    assert stall_dump_s({}) == STALL_DUMP_S == 4.0
    assert stall_dump_s({'HELI_STALL_DUMP_S': '0.2'}) == 0.2
    for bad in ('0', '-1', 'soon', 'inf', 'nan'):
        with pytest.raises(ValueError) as err:
            stall_dump_s({'HELI_STALL_DUMP_S': bad})
        assert str(err.value) == f"HELI_STALL_DUMP_S: expected a number of seconds > 0, got {bad!r}"
    assert StallDump(0.2).rearm_s == 0.05 and StallDump(4.0).rearm_s == 1.0



STUCK_CLEAN_UP = '''
import re
from heli_runtime.node_main import StallDump
StallDump(stop_after_s=0.5).stopping()
print('cleaning up', flush=True)

def stuck_in_clean_up_holding_the_gil():
    re.match(r'(a+)+$', 'a' * 40 + 'b')

stuck_in_clean_up_holding_the_gil()
'''


def _ends_with_its_clean_up_dump(program, timeout):
    """`program` (STUCK_CLEAN_UP, or a variant of it) ended by StallDump.stopping()'s timer 0.5 s into its
    stuck clean-up: status 1, the dump first in its stderr, the stuck function in the dump."""
    from heli_runtime.node_main import dump_header
    status, took, err = _run_to_its_end(program, 'cleaning up', timeout)
    assert status == 1, err
    assert took < 10.0, took
    assert err.startswith(dump_header(0.5)), err
    assert 'in stuck_in_clean_up_holding_the_gil' in err, err


def test_a_clean_up_stuck_in_c_holding_the_gil_ends_with_its_stack_and_status_1():
    """StallDump.stopping(): a clean-up still running `stop_after_s` later gets its stack written and the
    process ended (status 1) by faulthandler's own thread, although the stuck thread holds the GIL."""
    from heli_runtime.node_main import dump_header
    assert dump_header(0.5) == 'Timeout (0:00:00.500000)!' and dump_header(2.0) == 'Timeout (0:00:02)!'
    _ends_with_its_clean_up_dump(STUCK_CLEAN_UP, 30)


# The same clean-up, its process first put on SCHED_FIFO 40 alone on CPU 0.
STUCK_CLEAN_UP_AT_FIFO = '''
import os
os.sched_setaffinity(0, {0})
os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
''' + STUCK_CLEAN_UP


def test_a_clean_up_spinning_on_sched_fifo_still_ends_with_its_stack():
    """The clean-up dump's timer thread runs above the node's priority: a main thread spinning on SCHED_FIFO
    40, alone on its CPU, would otherwise keep a timer thread of its own priority (which it inherits) off
    that CPU for good: the kernel leaves a share of a CPU to normal scheduling only."""
    from heli_runtime.realtime import fifo_permitted
    if not fifo_permitted():
        pytest.skip('SCHED_FIFO is not permitted here')
    _ends_with_its_clean_up_dump(STUCK_CLEAN_UP_AT_FIFO, 20)
