"""One study run: scenario from the base mapping and the run's overrides, simulation, one table row.
No ROS import.

`simulate` is the one door to the simulation: the compiled core `heli_offline.fast_simulation.run_metrics`
when it is installed, else the pure-Python loop `run_offline` and `compute_metrics` on its trajectory.
A row holds only what the run determines (no wall times), so a table is the same whatever process or
engine computed it.
"""

import math

import numpy as np

from heli_offline.key_paths import format_override
from heli_offline.metrics import AXES, SERVOS, compute_metrics
from heli_offline.scenario import apply_overrides, scenario_from_mapping

try:
    from heli_offline.fast_simulation import run_metrics as _fast_run_metrics
except ImportError:
    _fast_run_metrics = None

METRIC_COLUMNS = (['diverged', 'divergence_time_s']
                  + [f'rms_e1_deg_{a}' for a in AXES] + [f'max_abs_e1_deg_{a}' for a in AXES]
                  + [f'peak_abs_{s}' for s in SERVOS] + [f'rms_{s}' for s in SERVOS] + ['effort', 'success'])


def core_name():
    return 'numba (heli_offline.fast_simulation)' if _fast_run_metrics is not None else 'python (run_offline)'


def simulate(scenario):
    """compute_metrics' dict for `scenario`, with per-servo `rms` over the metrics window."""
    if _fast_run_metrics is not None:
        return _fast_run_metrics(scenario)
    from heli_offline.simulation import run_offline
    traj = run_offline(scenario)
    metrics = compute_metrics(traj, scenario.metrics_window)
    steady = traj.t >= traj.t[-1] - scenario.metrics_window
    for i, servo in enumerate(SERVOS):
        entry = metrics['servos'][servo]
        if 'rms' not in entry:
            value = float(np.sqrt(np.mean(traj.delta[steady, i] ** 2)))
            entry['rms'] = value if math.isfinite(value) else None
    return metrics


def _num(value):
    return float('nan') if value is None else float(value)


def metrics_row(metrics, success_rms_deg):
    row = {'diverged': bool(metrics['diverged']),
           'divergence_time_s': _num(metrics['divergence_time_s'])}
    for a in AXES:
        row[f'rms_e1_deg_{a}'] = _num(metrics['axes'][a]['rms_e1_deg'])
    for a in AXES:
        row[f'max_abs_e1_deg_{a}'] = _num(metrics['axes'][a]['max_abs_e1_deg'])
    for s in SERVOS:
        row[f'peak_abs_{s}'] = _num(metrics['servos'][s]['peak_abs'])
    for s in SERVOS:
        row[f'rms_{s}'] = _num(metrics['servos'][s].get('rms'))
    # Servo effort: the RMS of the three servo channels together over the window.
    row['effort'] = math.sqrt(sum(row[f'rms_{s}'] ** 2 for s in SERVOS) / 3.0)
    rms = [row[f'rms_e1_deg_{a}'] for a in AXES]
    row['success'] = (not row['diverged']) and all(math.isfinite(r) and r <= success_rms_deg for r in rms)
    return row


def plan_columns(plan):
    """The columns of a row that its RunPlan gives (index, seed, variant, group, drawn values, overrides)."""
    row = {'index': plan.index, 'seed': plan.seed}
    if plan.variant is not None:
        row['variant'] = plan.variant
    if plan.group is not None:
        row['group'] = plan.group
    row.update(plan.values)
    row['overrides'] = ' '.join(format_override(k, v) for k, v in plan.overrides.items())
    return row


def run_one(base_data, plan, success_rms_deg):
    """The table row of one RunPlan: its plan columns, then METRIC_COLUMNS."""
    scenario = scenario_from_mapping(apply_overrides(base_data, plan.overrides))
    row = plan_columns(plan)
    row.update(metrics_row(simulate(scenario), success_rms_deg))
    return row


def run_chunk(base_data, plans, success_rms_deg):
    """The rows of several runs (one engine task: fewer tasks, less scheduling per run)."""
    return [run_one(base_data, plan, success_rms_deg) for plan in plans]
