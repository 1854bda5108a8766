"""Figures of a set of study rows: success rate, divergences and percentiles. No ROS import."""

import numpy as np

from heli_offline.metrics import AXES, SERVOS

PERCENTILES = (5, 25, 50, 75, 95, 99)


def percentiles(values):
    """{p5: .., p50: .., ...} over the finite values (None when there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {f'p{p}': None for p in PERCENTILES}
    return {f'p{p}': float(np.percentile(v, p)) for p in PERCENTILES}


def group_summary(table, success_rms_deg):
    """Success rate, divergences and percentiles of one set of rows."""
    n = len(table)
    diverged = int(table['diverged'].sum())
    out = {'runs': n, 'successes': int(table['success'].sum()),
           'success_rate': float(table['success'].mean()) if n else None,
           'success_rule': f'no divergence and RMS |e1| <= {success_rms_deg:g} deg on every axis',
           'diverged': diverged, 'divergence_rate': diverged / n if n else None, 'axes': {}, 'servos': {}}
    if diverged:
        out['divergence_time_s'] = percentiles(table.loc[table['diverged'], 'divergence_time_s'])
    # Percentiles over the runs that completed: a diverged run's window ends at its divergence.
    done = table[~table['diverged'].astype(bool)]
    out['percentiles_over'] = f'the {len(done)} runs that did not diverge'
    for a in AXES:
        out['axes'][a] = {'rms_e1_deg': percentiles(done[f'rms_e1_deg_{a}']),
                          'max_abs_e1_deg': percentiles(done[f'max_abs_e1_deg_{a}'])}
    for s in SERVOS:
        out['servos'][s] = {'rms': percentiles(done[f'rms_{s}']), 'peak_abs': percentiles(done[f'peak_abs_{s}'])}
    out['effort'] = percentiles(done['effort'])
    return out
