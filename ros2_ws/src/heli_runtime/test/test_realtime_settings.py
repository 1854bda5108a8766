"""heli_runtime.realtime: values checked, OS refusals turned into one warning, the GC policy's effect."""

import gc
import os
import subprocess
import sys
import threading

import pytest

from heli_runtime.realtime import (
    GcPolicy,
    fifo_permitted,
    fifo_thread,
    lock_memory,
    normal_scheduling,
    parse_cpus,
    process_threads,
    set_affinity,
    set_fifo_priority,
)


def test_parse_cpus():
    assert parse_cpus('') == ()
    assert parse_cpus(' 1 ') == (1,)
    assert parse_cpus('0,2-3') == (0, 2, 3)
    for bad in ('x', '3-1', '-1', '1,,2'):
        with pytest.raises(ValueError, match=f"cpu_affinity: expected CPU ids like '1' or '0,2-3', got '{bad}'"):
            parse_cpus(bad)


def test_priority_value_checked():
    for bad in (-1, 100, 1.5, True):
        with pytest.raises(ValueError, match=r'rt_priority: expected an integer in 0\.\.99'):
            set_fifo_priority(bad)
    assert set_fifo_priority(0) is False     # normal scheduling: nothing asked of the OS


def test_priority_refused_warns_once(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    warnings = []
    assert set_fifo_priority(40, warnings.append) is False
    assert warnings == ['rt_priority 40: SCHED_FIFO refused by the OS (Operation not permitted); normal scheduling']


def test_affinity_applied_and_refused():
    before = os.sched_getaffinity(0)
    try:
        cpu = min(before)
        assert set_affinity((cpu,)) is True
        assert os.sched_getaffinity(0) == {cpu}
        assert all(os.sched_getaffinity(tid) == {cpu} for tid in process_threads())
        warnings = []
        assert set_affinity((4096,), warnings.append) is False
        assert warnings and warnings[0].startswith('cpu_affinity 4096: refused by the OS (')
    finally:
        os.sched_setaffinity(0, before)


def test_lock_memory_refused_warns():
    class Libc:
        @staticmethod
        def mlockall(flags):
            assert flags == 3          # MCL_CURRENT | MCL_FUTURE
            import ctypes
            ctypes.set_errno(12)
            return -1
    warnings = []
    assert lock_memory(warnings.append, libc=Libc()) is False
    assert warnings == ['lock_memory: mlockall refused by the OS (Cannot allocate memory; raise RLIMIT_MEMLOCK, '
                        '`ulimit -l unlimited`); memory not locked']


def test_gc_freeze_keeps_collection_out_until_chosen():
    policy = GcPolicy('freeze', collect_period=1.0)
    try:
        policy.after_startup(now=100.0)
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        assert policy.maybe_collect(100.5) is False
        assert policy.maybe_collect(101.0) is True
        assert policy.maybe_collect(101.5) is False and policy.collections == 1
    finally:
        policy.release()
    assert gc.isenabled() and gc.get_freeze_count() == 0
    auto = GcPolicy('auto')
    auto.after_startup(now=0.0)
    assert gc.isenabled() and auto.maybe_collect(1e9) is False
    with pytest.raises(ValueError, match="gc_mode: expected one of auto, freeze, got 'off'"):
        GcPolicy('off')


@pytest.mark.skipif(not fifo_permitted(), reason='SCHED_FIFO is not permitted here')
def test_threads_of_a_fifo_thread_inherit_it_and_processes_started_with_normal_scheduling_do_not():
    script = 'import os; print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)'
    seen = []
    policy = os.sched_getscheduler(0)   # SCHED_OTHER, or SCHED_IDLE in ./heli test's background pass
    with fifo_thread(30) as on:
        assert on
        thread = threading.Thread(target=lambda: seen.append((os.sched_getscheduler(0), os.sched_getparam(0))))
        thread.start()
        thread.join()
        child = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, check=True,
                               preexec_fn=normal_scheduling)
        inherited = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, check=True)
    assert seen == [(os.SCHED_FIFO, os.sched_param(30))]
    assert child.stdout.split() == [str(os.SCHED_OTHER), '0']
    assert inherited.stdout.split() == [str(os.SCHED_FIFO), '30']
    assert os.sched_getscheduler(0) == policy


LEAVES_FIFO = '''
import os, threading
from heli_runtime.realtime import leave_fifo, process_threads, set_fifo_priority
release = threading.Event()
workers = [threading.Thread(target=release.wait) for _ in range(2)]
for worker in workers:
    worker.start()
assert set_fifo_priority(40)
threads = process_threads()
before = {os.sched_getscheduler(t) for t in threads}
moved = leave_fifo()
after = {os.sched_getscheduler(t) for t in threads}
again = leave_fifo()
release.set()
print(len(threads), moved, sorted(before), sorted(after), again)
'''


def test_leave_fifo_puts_every_thread_of_the_process_back_on_normal_scheduling():
    """The clean-up's first step (heli_runtime.node_main.run_node): the main thread and two others, all on
    SCHED_FIFO 40, end on SCHED_OTHER; a second call finds none to move."""
    if not fifo_permitted():
        pytest.skip('SCHED_FIFO is not permitted here')
    out = subprocess.run([sys.executable, '-c', LEAVES_FIFO], capture_output=True, text=True, check=True,
                         timeout=30).stdout.strip().split(maxsplit=2)
    threads, moved, rest = int(out[0]), int(out[1]), out[2]
    assert threads == moved == 3
    assert rest == f'[{os.SCHED_FIFO}] [{os.SCHED_OTHER}] 0', rest
