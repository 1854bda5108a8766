"""heli_runtime.diagnostics.CycleMonitor: cycles, compute time and deadline misses, one cycle at a time or
several closed together."""

import time

from heli_runtime.diagnostics import CycleMonitor


def test_cycles_closed_together_share_the_time():
    monitor = CycleMonitor(1000.0)          # a nominal period of 1 ms
    started = time.perf_counter() - 0.004   # 4 ms ago
    monitor.end(started, 10)                # ten cycles of 0.4 ms each: no deadline miss
    assert monitor.cycles == monitor.total_cycles == 10
    assert 0.0004 <= monitor.compute_max < 0.001 and monitor.compute_sum >= 0.004
    assert monitor.total_deadline_misses == 0
    monitor.end(time.perf_counter() - 0.003, 2)   # two of 1.5 ms: both missed
    assert monitor.total_deadline_misses == 2 and monitor.compute_max >= 0.0015
    monitor.end(time.perf_counter() - 0.002)      # one of 2 ms
    values = monitor.report(1.0)
    assert values['cycles (total)'] == 13 and values['deadline misses (total)'] == 3
    assert values['achieved rate (Hz)'] == 13.0
    assert values['compute time max (ms)'] >= 2.0
    assert values['compute time mean (ms)'] >= 9.0 / 13
