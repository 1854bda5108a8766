"""Figures of merit of a closed-loop run, from a Trajectory. No ROS import.

Per axis: RMS and max |e1| over the last `window` seconds (deg); per servo: peak |delta| over the whole
run and RMS delta over the window (servo units, the effort a study weighs against tracking); the time of
divergence if any. The same function serves the offline simulation, the ROS
harness and the bag report.
"""

import json
import math

import numpy as np

AXES = ('roll', 'pitch', 'yaw')
SERVOS = ('delta_lon', 'delta_lat', 'delta_ped')


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def compute_metrics(traj, window=20.0):
    """The metrics dict (JSON-ready: non-finite values become null)."""
    if len(traj.t) == 0:
        raise ValueError('compute_metrics: the trajectory holds no samples')
    t_end = float(traj.t[-1])
    steady = traj.t >= t_end - window
    return metrics_from_window(window, t_end, len(traj.t), traj.divergence_time, traj.e1[steady],
                               traj.delta[steady], np.max(np.abs(traj.delta), axis=0))


def metrics_from_window(window, t_end, samples, divergence_time, e1_window, delta_window, delta_peak_abs):
    """The metrics dict from what it reads of a run: e1 and delta over the steady-state window (the samples
    with t >= t_end - window, (M, 3) arrays), the peak |delta| per servo over the whole run, the last
    sample's time, the number of samples and the divergence time.

    `compute_metrics` takes these from a Trajectory; the compiled core (`fast_simulation.run_metrics`)
    accumulates them while it runs, without keeping the trajectory, and both end here."""
    e1_deg = np.degrees(e1_window)
    out = {
        'window_s': float(window),
        'window_start_s': float(t_end - window),
        'samples': int(samples),
        'simulated_s': float(t_end),
        'diverged': divergence_time is not None,
        'divergence_time_s': divergence_time,
        'axes': {},
        'servos': {},
    }
    for i, axis in enumerate(AXES):
        out['axes'][axis] = {
            'rms_e1_deg': _finite_or_none(np.sqrt(np.mean(e1_deg[:, i] ** 2))),
            'max_abs_e1_deg': _finite_or_none(np.max(np.abs(e1_deg[:, i]))),
        }
    for i, servo in enumerate(SERVOS):
        out['servos'][servo] = {'peak_abs': _finite_or_none(delta_peak_abs[i]),
                                'rms': _finite_or_none(np.sqrt(np.mean(delta_window[:, i] ** 2)))}
    return out


def write_metrics(path, metrics, scenario_description=None, extra=None):
    doc = {'metrics': metrics}
    if scenario_description is not None:
        doc['scenario'] = scenario_description
    if extra:
        doc.update(extra)
    with open(path, 'w', encoding='utf-8') as fh:
        json.dump(doc, fh, indent=2, sort_keys=False, default=_json_default, allow_nan=False)
        fh.write('\n')
    return doc


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    raise TypeError(f'not JSON serialisable: {obj!r}')


def summary_lines(metrics):
    """A short human-readable table of the metrics."""
    lines = []
    if metrics['diverged']:
        lines.append(f"DIVERGED at t = {metrics['divergence_time_s']:.3f} s")
    if metrics['window_start_s'] > 0:
        lines.append(f"steady state over the last {metrics['window_s']:g} s of {metrics['simulated_s']:.3f} s:")
    else:
        lines.append(f"over the whole run of {metrics['simulated_s']:.3f} s (shorter than the "
                     f"{metrics['window_s']:g} s steady-state window):")
    for axis in AXES:
        a = metrics['axes'][axis]
        rms = 'n/a' if a['rms_e1_deg'] is None else f"{a['rms_e1_deg']:.5f}"
        mx = 'n/a' if a['max_abs_e1_deg'] is None else f"{a['max_abs_e1_deg']:.5f}"
        lines.append(f'  {axis:5s}  RMS |e1| = {rms} deg   max |e1| = {mx} deg')
    rms = ', '.join(f"{s} {metrics['servos'][s]['rms']:.4g}"
                    if metrics['servos'][s]['rms'] is not None else f'{s} n/a' for s in SERVOS)
    lines.append(f'  RMS delta over the window: {rms}')
    peaks = ', '.join(f"{s} {metrics['servos'][s]['peak_abs']:.4g}"
                      if metrics['servos'][s]['peak_abs'] is not None else f'{s} n/a' for s in SERVOS)
    lines.append(f'  peak |delta|: {peaks}')
    return lines
