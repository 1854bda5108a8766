"""heli_bringup.host_starvation: run-queue wait read from /proc, and the evidence it names."""

import os
import time

from heli_bringup.host_starvation import StarvationWatch, cpu_steal, run_queue


def test_run_queue_reads_this_process_and_none_for_a_gone_one():
    on_cpu, waiting = run_queue(os.getpid())
    assert on_cpu > 0 and waiting >= 0
    assert run_queue(2 ** 31 - 1) is None
    steal, total = cpu_steal()
    assert 0 <= steal <= total and total > 0


def test_watch_measures_a_share_per_process_and_names_those_over_the_threshold():
    watch = StarvationWatch(lambda: {'self': os.getpid()}, interval=0.05, threshold=-1.0,
                            steal_threshold_percent=101.0)
    deadline = time.monotonic() + 0.4
    while time.monotonic() < deadline:
        pass                         # busy: the watch samples a thread that is on a CPU or waiting for one
    watch.stop()
    assert 0.0 <= watch.worst['self'] <= 1.0
    assert watch.evidence() == [f"self waited for a CPU {100 * watch.worst['self']:.0f} % of a 0.05 s interval"]
    watch.threshold = 1.0            # no share exceeds the whole interval
    assert watch.evidence() == []


def test_a_process_that_appears_later_is_watched_from_then_on():
    pids = {}
    watch = StarvationWatch(lambda: pids, interval=0.05)
    time.sleep(0.12)
    assert watch.worst == {}
    pids['self'] = os.getpid()
    time.sleep(0.2)
    watch.stop()
    assert set(watch.worst) == {'self'}
