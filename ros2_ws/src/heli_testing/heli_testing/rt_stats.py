"""Statistics of a real-time stream, from receive times and stamps (integer nanoseconds). No ROS import.

Periods: the gaps between consecutive receptions of one stream, judged against its nominal period (the
fraction over 1.5x and over 2x, the largest gap). Latency: a command's stamp minus the stamp of the
measurement it answers (ServoCommand.measurement_stamp): both are taken by the stack's clocks, so it is
comparable across processes on one host.
"""

import numpy as np


def period_stats(receive_ns, nominal_period_s):
    """{'count', 'rate_hz', 'over_1_5x', 'over_2x', 'max_gap_ms', 'p99_gap_ms'} of one stream's receive
    times. Fractions are of the periods (count - 1 gaps)."""
    if not nominal_period_s > 0:
        raise ValueError(f'nominal_period_s: expected > 0, got {nominal_period_s!r}')
    t = np.asarray(receive_ns, dtype=np.int64)
    if t.size < 2:
        raise ValueError(f'receive_ns: need at least 2 receptions to measure periods, got {t.size}')
    gaps = np.diff(t) / 1e9
    if (gaps < 0).any():
        raise ValueError('receive_ns: receive times must not decrease')
    nominal = float(nominal_period_s)
    return {'count': int(t.size),
            'rate_hz': float((t.size - 1) / ((t[-1] - t[0]) / 1e9)) if t[-1] > t[0] else float('inf'),
            'over_1_5x': float(np.mean(gaps > 1.5 * nominal)),
            'over_2x': float(np.mean(gaps > 2.0 * nominal)),
            'max_gap_ms': float(gaps.max() * 1e3),
            'p99_gap_ms': float(np.percentile(gaps, 99) * 1e3)}


def latency_stats(stamp_ns, source_stamp_ns):
    """{'count', 'p50_ms', 'p99_ms', 'max_ms', 'min_ms'} of stamp - source stamp."""
    a = np.asarray(stamp_ns, dtype=np.int64)
    b = np.asarray(source_stamp_ns, dtype=np.int64)
    if a.shape != b.shape:
        raise ValueError(f'stamp_ns and source_stamp_ns: lengths differ ({a.size} vs {b.size})')
    if a.size == 0:
        raise ValueError('stamp_ns: no samples')
    lat = (a - b) / 1e6
    return {'count': int(a.size), 'p50_ms': float(np.percentile(lat, 50)), 'p99_ms': float(np.percentile(lat, 99)),
            'max_ms': float(lat.max()), 'min_ms': float(lat.min())}


def ratio(value, floor):
    """value / floor, or None where the floor is zero (a ratio to nothing says nothing)."""
    return None if not floor else value / floor
