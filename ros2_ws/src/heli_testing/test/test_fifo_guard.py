"""heli_testing.fifo_guard: the decision on synthetic samples, the process tree read from /proc, and the
guard killing real spinning SCHED_FIFO children (where the OS permits SCHED_FIFO)."""

import os
import subprocess
import sys
import time

import pytest

from heli_testing.fifo_guard import SCHED_FIFO, FifoGuard, Saturation, descendants

# Judged against the wall clock: ./heli test runs this file alone, after the rest.
pytestmark = pytest.mark.wallclock


def test_saturation_needs_the_share_for_the_whole_hold():
    s = Saturation(cpus=2, share=0.9, hold_s=3.0)
    assert not s.sample(0.0, {1: 0.0, 2: 0.0})
    # 1.9 CPU s per second of the two processes: 95 % of 2 CPUs
    assert not s.sample(1.0, {1: 0.95, 2: 0.95})
    assert s.last_share == pytest.approx(0.95)
    assert s.last_use == {1: pytest.approx(0.95), 2: pytest.approx(0.95)}
    assert not s.sample(2.0, {1: 1.9, 2: 1.9})
    assert s.sample(4.0, {1: 3.8, 2: 3.8})    # saturated from t = 0 to 4


def test_saturation_restarts_after_a_dip_and_ignores_new_processes():
    s = Saturation(cpus=2, share=0.9, hold_s=2.0)
    s.sample(0.0, {1: 0.0})
    assert not s.sample(1.0, {1: 1.9})
    assert not s.sample(2.0, {1: 2.5})          # 30 %: the stretch ends
    assert s.last_share == pytest.approx(0.3)
    assert not s.sample(3.0, {1: 4.4, 7: 50.0})  # 95 %; pid 7 has no previous sample and adds nothing
    assert s.last_share == pytest.approx(0.95)
    assert s.sample(4.0, {1: 6.3, 7: 50.0})      # saturated from t = 2 to 4


def test_saturation_refuses_bad_settings():
    with pytest.raises(ValueError, match=r'share: 1\.5 is not in \(0, 1\]'):
        Saturation(cpus=2, share=1.5)
    with pytest.raises(ValueError, match='hold_s: 0 is not positive'):
        Saturation(cpus=2, hold_s=0)


def test_descendants_finds_children_and_grandchildren_with_their_policy():
    shell = subprocess.Popen(['sh', '-c', 'sleep 30 & exec sleep 30'])
    try:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            found = [p for p in descendants(os.getpid()) if p.name == 'sleep']
            if len(found) == 2:
                break
            time.sleep(0.05)
        assert sorted(p.name for p in found) == ['sleep', 'sleep']
        assert shell.pid in [p.pid for p in found]
        assert all(p.policy == 0 and p.priority == 0 and p.cpu_s >= 0.0 for p in found)
        assert os.getpid() not in [p.pid for p in descendants(os.getpid())]
    finally:
        for p in descendants(os.getpid()):
            if p.name == 'sleep':
                os.kill(p.pid, 9)
        shell.wait(timeout=5)


def _fifo_permitted():
    from heli_runtime.realtime import fifo_permitted
    return fifo_permitted()


@pytest.mark.skipif(sys.platform != 'linux' or not _fifo_permitted(), reason='SCHED_FIFO is not permitted here')
def test_guard_kills_spinning_fifo_children_and_spares_the_idle_ones():
    def fifo_40():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
    bystander = subprocess.Popen(['sleep', '60'])
    low = subprocess.Popen(['sleep', '60'], preexec_fn=lambda: os.sched_setscheduler(0, os.SCHED_FIFO,
                                                                                       os.sched_param(30)))
    spinners = [subprocess.Popen(['sh', '-c', 'while :; do :; done'], preexec_fn=fifo_40)
                for _ in range(os.cpu_count())]
    guard = FifoGuard(share=0.8, hold_s=2.0, period_s=0.5).start()
    try:
        for spinner in spinners:
            spinner.wait(timeout=30)
        assert [s.returncode for s in spinners] == [-9] * len(spinners)
        assert len(guard.events) == 1 and guard.errors == [], (guard.events, guard.errors)
        assert guard.events[0].count('sh (') == len(spinners), guard.events
        assert 'SCHED_FIFO processes sh (' in guard.events[0] and 'priority 40' in guard.events[0]
        assert f'of the {os.cpu_count()} CPUs for 2 s or more: killed' in guard.events[0]
        assert bystander.poll() is None and low.poll() is None
        assert [p.policy for p in descendants(os.getpid()) if p.pid == low.pid] == [SCHED_FIFO]
    finally:
        guard.stop()
        for proc in spinners + [bystander, low]:
            proc.kill()
            proc.wait(timeout=5)


def test_saturation_keeps_its_peak():
    s = Saturation(cpus=2, share=0.9, hold_s=5.0)
    s.sample(0.0, {1: 0.0})
    s.sample(1.0, {1: 1.2})
    s.sample(2.0, {1: 1.5})
    assert (s.peak_share, s.last_share) == (pytest.approx(0.6), pytest.approx(0.15))
    s.restart()
    assert not s.sample(3.0, {1: 3.5})          # a first sample again: no interval yet
    assert s.peak_share == pytest.approx(0.6)
