"""The sweep kind: a grid of one to three keys, `runs` replicates per grid point. No ROS import.

    kind: sweep
    grid: {key: values}          one to three key paths; values: a list, {linspace: [a, b, n]} or
                                 {logspace: [a, b, n]}; every value is checked against the scenario
    runs: 1                      replicates per grid point; replicate r draws from spawn key (r,) at every
                                 point (common random numbers)
    draws: {key: distribution}   optional, what varies between replicates

Figure beside the common ones: the worst axis' RMS |e1| over the grid (heatmap; a line for one key),
diverging grid points hatched and the divergence boundary drawn.
"""

import itertools

import numpy as np

from heli_offline.metrics import AXES
from heli_runtime.config_schema import ConfigError

from heli_studies.distributions import grid_values
from heli_studies.figures import plt, save_figure
from heli_studies.html_parts import key_list
from heli_studies.plans import RunPlan, check_path, check_value, draw_values
from heli_studies.study_kind import StudyKind, read_drawn_runs


class SweepKind(StudyKind):
    name = 'sweep'

    def read(self, top, study, study_dir):
        read_drawn_runs(top, study, default_runs=1)
        study.grid = read_grid(top.raw('grid'), study.base_data)

    def plan(self, study):
        # Common random numbers: replicate r draws the same values at every grid point.
        plans = []
        keys = list(study.grid)
        for g, point in enumerate(itertools.product(*study.grid.values())):
            for r in range(study.runs):
                seed, values = draw_values(study.draws, study.seed, r)
                grid_point = dict(zip(keys, point))
                plans.append(RunPlan(index=len(plans), seed=seed, values={**grid_point, **values},
                                     overrides={**grid_point, **values}, group=g))
        return plans

    def summary_settings(self, study):
        return {'grid': study.grid}

    def report_settings(self, study):
        return [key_list('Grid', study.grid)]

    def figures(self, study, table, summary, out_dir):
        return fig_sweep(study, table, out_dir) if len(table) else []


KIND = SweepKind()


def read_grid(raw, base_data):
    if not isinstance(raw, dict) or not 1 <= len(raw) <= 3:
        raise ConfigError(f"key 'grid': expected a mapping of one to three key paths to their values, got {raw!r}")
    grid = {}
    for key, spec in raw.items():
        check_path(key, 'grid')
        values = grid_values(spec, f"key 'grid.{key}'")
        for value in values:
            check_value(base_data, key, value, f'grid.{key}', 'the grid value')
        grid[key] = values
    return grid


def fig_sweep(study, table, out_dir):
    keys = list(study.grid)
    # One value per grid point: the mean over replicates of the worst axis' RMS; diverged if any replicate did.
    worst = table[[f'rms_e1_deg_{a}' for a in AXES]].max(axis=1)
    per_point = table.assign(_worst=worst).groupby('group').agg(
        worst=('_worst', 'mean'), diverged=('diverged', 'mean'))
    shape = [len(study.grid[k]) for k in keys]
    value = per_point['worst'].to_numpy(dtype=float).reshape(shape)
    diverged = per_point['diverged'].to_numpy(dtype=float).reshape(shape)
    if len(keys) == 1:
        fig, ax = plt.subplots(figsize=(7, 4))
        x = np.asarray(study.grid[keys[0]], dtype=float)
        ax.semilogy(x, value, 'o-')
        for xi, dv in zip(x, diverged):
            if dv > 0:
                ax.axvline(xi, color='r', alpha=0.3 * dv + 0.1)
        ax.set_xlabel(keys[0])
        ax.set_ylabel('worst-axis RMS |e1| [deg]')
        ax.set_title('sweep (red: diverging grid points)')
        ax.grid(True, alpha=0.3)
        return [save_figure(fig, out_dir, 'sweep.png')]
    slices = [slice(None)] if len(keys) == 2 else list(range(shape[2]))
    fig, axes = plt.subplots(1, len(slices), figsize=(5.5 * len(slices), 4.6), squeeze=False)
    for ax, s in zip(axes[0], slices):
        v = value if len(keys) == 2 else value[:, :, s]
        d = diverged if len(keys) == 2 else diverged[:, :, s]
        xs, ys = study.grid[keys[0]], study.grid[keys[1]]
        logv = np.log10(np.where(np.isfinite(v) & (v > 0), v, np.nan))
        # Grid index space: one equal cell per grid value (log or irregular grids stay readable),
        # ticks labelled with the values.
        im = ax.imshow(logv.T, origin='lower', aspect='auto', cmap='viridis',
                       extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))
        fig.colorbar(im, ax=ax, label='log10 worst-axis RMS |e1| [deg]')
        for i in range(len(xs)):
            for j in range(len(ys)):
                if d[i, j] > 0:
                    ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1.0, 1.0, fill=False, edgecolor='red',
                                               hatch='xxx', lw=0.0))
                    ax.text(i, j, 'div', ha='center', va='center', color='red', fontsize=7)
        _boundary(ax, d > 0)
        ax.set_xticks(range(len(xs)))
        ax.set_xticklabels([grid_label(x) for x in xs], rotation=45, fontsize=8)
        ax.set_yticks(range(len(ys)))
        ax.set_yticklabels([grid_label(y) for y in ys], fontsize=8)
        ax.set_xlabel(keys[0])
        ax.set_ylabel(keys[1])
        label = '' if len(keys) == 2 else f'{keys[2]} = {grid_label(study.grid[keys[2]][s])}'
        ax.set_title(f'sweep {label} (red: diverged)')
    return [save_figure(fig, out_dir, 'sweep_heatmap.png')]


def grid_label(value):
    """A grid value as a tick label: a number to 3 digits, a vector of equal entries as that entry, another
    vector as its entries joined by '/', a name as it is."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return grid_label(value[0]) if len(set(value)) == 1 else '/'.join(grid_label(v) for v in value)
    return f'{value:.3g}'


def _boundary(ax, diverged):
    """The divergence boundary: the cell edges (grid index space) between a diverging and a
    non-diverging grid point."""
    nx, ny = diverged.shape
    for i in range(nx):
        for j in range(ny):
            if i + 1 < nx and diverged[i, j] != diverged[i + 1, j]:
                ax.plot([i + 0.5] * 2, [j - 0.5, j + 0.5], color='red', lw=2.5)
            if j + 1 < ny and diverged[i, j] != diverged[i, j + 1]:
                ax.plot([i - 0.5, i + 0.5], [j + 0.5] * 2, color='red', lw=2.5)
