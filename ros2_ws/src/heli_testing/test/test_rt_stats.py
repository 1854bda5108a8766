"""heli_testing.rt_stats on synthetic receive times and stamps (no DDS): exact fractions and gaps."""

import numpy as np
import pytest

from heli_testing.rt_stats import latency_stats, period_stats

MS = 1_000_000


def test_periods_of_a_stream_with_known_late_gaps():
    # 1000 periods of 2 ms, of which 10 are 3.5 ms (over 1.5x, not 2x) and 2 are 9 ms (over both).
    gaps = np.full(1000, 2 * MS)
    gaps[100:110] = 3.5 * MS
    gaps[500] = gaps[900] = 9 * MS
    t = np.concatenate([[0], np.cumsum(gaps)])
    s = period_stats(t, 0.002)
    assert s['count'] == 1001
    assert s['over_1_5x'] == pytest.approx(12 / 1000)
    assert s['over_2x'] == pytest.approx(2 / 1000)
    assert s['max_gap_ms'] == pytest.approx(9.0)
    assert s['rate_hz'] == pytest.approx(1000 / (t[-1] / 1e9))


def test_period_input_refused():
    with pytest.raises(ValueError, match='receive_ns: need at least 2 receptions to measure periods, got 1'):
        period_stats([5], 0.002)
    with pytest.raises(ValueError, match='nominal_period_s: expected > 0, got 0'):
        period_stats([0, 1], 0)
    with pytest.raises(ValueError, match='receive_ns: receive times must not decrease'):
        period_stats([0, 5, 3], 0.002)


def test_latency_percentiles():
    src = np.arange(1000) * 2 * MS
    lat = np.full(1000, MS // 2)       # 0.5 ms, then the last 10 at 3 ms
    lat[-10:] = 3 * MS
    s = latency_stats(src + lat, src)
    assert s['p50_ms'] == pytest.approx(0.5)
    assert s['max_ms'] == pytest.approx(3.0) and s['min_ms'] == pytest.approx(0.5)
    assert 0.5 < s['p99_ms'] <= 3.0
    with pytest.raises(ValueError, match=r'lengths differ \(2 vs 1\)'):
        latency_stats([1, 2], [1])
