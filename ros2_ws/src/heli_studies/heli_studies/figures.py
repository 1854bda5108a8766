"""Figures every kind shares: distributions of the tracking error, the error and success rate against
the drawn values, box plots per variant; and the saving of a figure into the study's folder. The PNG
files go into the study's folder, the report embeds them. No ROS import.

`plt` is pyplot on the Agg backend (files only, no display); the kinds draw their own figures with it.
"""

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from heli_offline.metrics import AXES  # noqa: E402

COLOURS = {'roll': 'C0', 'pitch': 'C1', 'yaw': 'C2'}


def save_figure(fig, out_dir, name):
    """out_dir/name as a PNG of `fig` (closed afterwards); returns the path."""
    # Leave room for a figure title above the panels.
    fig.tight_layout(rect=(0, 0, 1, 0.96) if fig._suptitle is not None else None)
    path = out_dir / name
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def finite_values(values):
    """The finite entries of `values` as a float array."""
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]


def fig_distributions(table, out_dir, title):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    completed = table[~table['diverged'].astype(bool)]
    for a in AXES:
        v = np.sort(finite_values(completed[f'rms_e1_deg_{a}']))
        if len(v):
            axes[0].step(v, np.arange(1, len(v) + 1) / len(table), where='post', color=COLOURS[a], label=a)
        m = finite_values(table[f'max_abs_e1_deg_{a}'])
        if len(m):
            lo, hi = max(m.min(), 1e-6), max(m.max(), 1e-6)
            bins = np.logspace(np.log10(lo), np.log10(hi) + 1e-9, 30) if hi > lo else 10
            axes[1].hist(m, bins=bins, histtype='step', color=COLOURS[a], label=a)
    for ax in axes:
        ax.set_xscale('log')
        ax.grid(True, alpha=0.3)
        ax.legend()
    n_div = int(table['diverged'].sum())
    axes[0].set_xlabel('RMS |e1| over the window [deg]')
    axes[0].set_ylabel('fraction of runs (ECDF)')
    axes[0].set_title(f'{title}: ECDF of RMS |e1| of the completed runs\n({n_div} of {len(table)} runs diverged: '
                      'the curves end below 1)',
                      fontsize=10)
    axes[1].set_xlabel('max |e1| over the window [deg]')
    axes[1].set_ylabel('runs')
    axes[1].set_title('histogram of max |e1| per axis')
    return save_figure(fig, out_dir, 'distributions.png')


def _panel_grid(n):
    cols = min(4, n)
    rows = math.ceil(n / cols)
    return rows, cols


def fig_vs_parameters(table, keys, out_dir):
    # Seeds carry no order worth plotting against.
    keys = [k for k in keys if k in table and not k.endswith('.seed') and _numeric(table[k])]
    if not keys:
        return []
    rows, cols = _panel_grid(len(keys))
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.8 * rows), squeeze=False)
    worst = table[[f'rms_e1_deg_{a}' for a in AXES]].max(axis=1).to_numpy(dtype=float)
    top = np.nanmax(worst) * 2 if np.isfinite(worst).any() else 1.0
    for ax, key in zip(axes.flat, keys):
        x = table[key].to_numpy(dtype=float)
        for a in AXES:
            ax.scatter(x, table[f'rms_e1_deg_{a}'], s=4, color=COLOURS[a], alpha=0.5, label=a)
        div = table['diverged'].to_numpy()
        if div.any():
            ax.scatter(x[div], np.full(div.sum(), top), marker='x', color='r', s=14, label='diverged')
        ax.set_yscale('log')
        ax.set_xlabel(key, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis('off')
    axes[0][0].set_ylabel('RMS |e1| [deg]')
    axes[0][0].legend(fontsize=7)
    fig.suptitle('RMS |e1| per axis against each drawn parameter (red x: diverged runs)')
    paths = [save_figure(fig, out_dir, 'rms_vs_parameters.png')]

    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.4 * rows), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        x = table[key].to_numpy(dtype=float)
        edges = np.unique(np.quantile(x, np.linspace(0, 1, 11)))
        if len(edges) < 2:
            edges = np.array([x.min() - 0.5, x.max() + 0.5])
        idx = np.clip(np.searchsorted(edges, x, side='right') - 1, 0, len(edges) - 2)
        rate = [table['success'].to_numpy()[idx == b].mean() if (idx == b).any() else np.nan
                for b in range(len(edges) - 1)]
        centres = 0.5 * (edges[1:] + edges[:-1])
        ax.plot(centres, rate, 'o-', ms=3)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(key, fontsize=8)
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis('off')
    axes[0][0].set_ylabel('success rate')
    fig.suptitle('success rate against each drawn parameter (deciles of the drawn values)')
    paths.append(save_figure(fig, out_dir, 'success_vs_parameters.png'))
    return paths


def _numeric(series):
    try:
        values = series.to_numpy(dtype=float)
    except (TypeError, ValueError):
        return False
    return np.isfinite(values).all() and len(np.unique(values)) > 1


def fig_boxes(table, out_dir, variants):
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, a in zip(axes, AXES):
        data, labels = [], []
        for name in variants:
            sub = table[table['variant'] == name]
            vals = finite_values(sub.loc[~sub['diverged'].astype(bool), f'rms_e1_deg_{a}'])
            data.append(vals if len(vals) else [np.nan])
            labels.append(f'{name}\n{int(sub["diverged"].sum())}/{len(sub)} div.')
        ax.boxplot(data, tick_labels=labels, showfliers=True)
        ax.set_yscale('log')
        ax.set_title(f'{a}: RMS |e1| [deg]')
        ax.grid(True, alpha=0.3)
        ax.tick_params(axis='x', labelsize=8)
    fig.suptitle('variants on identical draws: runs that completed (diverged runs counted under each box)')
    return [save_figure(fig, out_dir, 'compare_boxes.png')]
