"""Figures and the one-file HTML report of a study (images embedded as base64). No ROS import.

Figures by kind (PNG files in the study's folder, the same ones embedded in report.html):
- every kind: ECDF of RMS |e1| per axis and histograms of max |e1| per axis;
- drawn parameters: RMS |e1| against each parameter (scatter, diverged runs marked) and the success
  rate against each parameter (binned);
- sweep: heatmap of the worst axis' RMS |e1| over the grid (1 key: a line), with the diverging cells
  hatched and the divergence boundary drawn;
- compare and tune: box plots of RMS |e1| per axis and variant;
- sensitivity: bars of the first-order and total Sobol indices per axis.
"""

import base64
import html
import json
import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from heli_offline.metrics import AXES  # noqa: E402

from heli_studies.summary import group_summary  # noqa: E402

COLOURS = {'roll': 'C0', 'pitch': 'C1', 'yaw': 'C2'}


def _save(fig, out_dir, name):
    # Leave room for a figure title above the panels.
    fig.tight_layout(rect=(0, 0, 1, 0.96) if fig._suptitle is not None else None)
    path = out_dir / name
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _finite(values):
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]


def fig_distributions(table, out_dir, title):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    completed = table[~table['diverged'].astype(bool)]
    for a in AXES:
        v = np.sort(_finite(completed[f'rms_e1_deg_{a}']))
        if len(v):
            axes[0].step(v, np.arange(1, len(v) + 1) / len(table), where='post', color=COLOURS[a], label=a)
        m = _finite(table[f'max_abs_e1_deg_{a}'])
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
    return _save(fig, out_dir, 'distributions.png')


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
    paths = [_save(fig, out_dir, 'rms_vs_parameters.png')]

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
    paths.append(_save(fig, out_dir, 'success_vs_parameters.png'))
    return paths


def _numeric(series):
    try:
        values = series.to_numpy(dtype=float)
    except (TypeError, ValueError):
        return False
    return np.isfinite(values).all() and len(np.unique(values)) > 1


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
        return [_save(fig, out_dir, 'sweep.png')]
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
        ax.set_xticklabels([f'{x:.3g}' for x in xs], rotation=45, fontsize=8)
        ax.set_yticks(range(len(ys)))
        ax.set_yticklabels([f'{y:.3g}' for y in ys], fontsize=8)
        ax.set_xlabel(keys[0])
        ax.set_ylabel(keys[1])
        label = '' if len(keys) == 2 else f'{keys[2]} = {study.grid[keys[2]][s]:g}'
        ax.set_title(f'sweep {label} (red: diverged)')
    return [_save(fig, out_dir, 'sweep_heatmap.png')]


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


def fig_boxes(table, out_dir, variants):
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, a in zip(axes, AXES):
        data, labels = [], []
        for name in variants:
            sub = table[table['variant'] == name]
            vals = _finite(sub.loc[~sub['diverged'].astype(bool), f'rms_e1_deg_{a}'])
            data.append(vals if len(vals) else [np.nan])
            labels.append(f'{name}\n{int(sub["diverged"].sum())}/{len(sub)} div.')
        ax.boxplot(data, tick_labels=labels, showfliers=True)
        ax.set_yscale('log')
        ax.set_title(f'{a}: RMS |e1| [deg]')
        ax.grid(True, alpha=0.3)
        ax.tick_params(axis='x', labelsize=8)
    fig.suptitle('variants on identical draws: runs that completed (diverged runs counted under each box)')
    return [_save(fig, out_dir, 'compare_boxes.png')]


def fig_sobol(summary, out_dir):
    indices = summary['sobol']['indices']
    names = list(next(iter(indices.values())))
    fig, axes = plt.subplots(3, 1, figsize=(max(8, 0.45 * len(names) + 2), 9), sharex=True)
    x = np.arange(len(names))
    for ax, a in zip(axes, AXES):
        s1 = [indices[a][n]['S1'] for n in names]
        st = [indices[a][n]['ST'] for n in names]
        ax.bar(x - 0.2, s1, 0.4, yerr=[indices[a][n]['S1_conf'] for n in names], label='S1 (first order)')
        ax.bar(x + 0.2, st, 0.4, yerr=[indices[a][n]['ST_conf'] for n in names], label='ST (total)')
        ax.set_ylabel(f'{a}')
        ax.grid(True, axis='y', alpha=0.3)
    axes[0].legend()
    axes[0].set_title('Sobol indices of RMS |e1| per axis (95 % bootstrap confidence)')
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels(names, rotation=60, ha='right', fontsize=8)
    return [_save(fig, out_dir, 'sobol.png')]


def fig_tune_history(summary, out_dir):
    history = summary['tune']['history']
    if not history:
        return []
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot([h['generation'] for h in history], [h['best_cost'] for h in history], 'o-')
    ax.axhline(summary['tune']['training_cost']['nominal'], color='k', ls='--', label='nominal gains')
    ax.set_xlabel('generation')
    ax.set_ylabel('best mean cost (training batch)')
    ax.set_title('differential evolution')
    ax.grid(True, alpha=0.3)
    ax.legend()
    return [_save(fig, out_dir, 'tune_history.png')]


def write_figures(study, table, summary, out_dir):
    paths = []
    if len(table):
        paths.append(fig_distributions(table, out_dir, study.name))
    if study.kind in ('monte_carlo', 'sensitivity') and len(table):
        paths += fig_vs_parameters(table, study.value_keys, out_dir)
    if study.kind == 'sweep' and len(table):
        paths += fig_sweep(study, table, out_dir)
    if study.kind in ('compare', 'tune') and len(table):
        paths += fig_boxes(table, out_dir, list(study.variants))
    if study.kind == 'tune':
        paths += fig_tune_history(summary, out_dir)
    if study.kind == 'sensitivity':
        paths += fig_sobol(summary, out_dir)
    return paths


def _e(x):
    return html.escape(str(x))


def _fmt(x, digits=4):
    if x is None:
        return 'n/a'
    if isinstance(x, float):
        return f'{x:.{digits}g}'
    return _e(x)


def _group_table(groups):
    head = ('<tr><th>set</th><th>runs</th><th>success rate</th><th>diverged</th>'
            + ''.join(f'<th>{a} RMS |e1| p50 / p95 [deg]</th>' for a in AXES)
            + '<th>effort p50</th></tr>')
    rows = []
    for name, g in groups.items():
        cells = [f'<td>{_e(name)}</td><td>{g["runs"]}</td><td>{_fmt(g["success_rate"])}</td>'
                 f'<td>{g["diverged"]}</td>']
        for a in AXES:
            p = g['axes'][a]['rms_e1_deg']
            cells.append(f'<td>{_fmt(p["p50"])} / {_fmt(p["p95"])}</td>')
        cells.append(f'<td>{_fmt(g["effort"]["p50"])}</td>')
        rows.append('<tr>' + ''.join(cells) + '</tr>')
    return f'<table>{head}{"".join(rows)}</table>'


def write_report(study, table, summary, out_dir):
    """report.html: the summary, the worst runs with their replay commands, every figure embedded."""
    figures = write_figures(study, table, summary, out_dir)
    parts = [f'<h1>Study {_e(study.name)} ({_e(study.kind)})</h1>']
    if study.description:
        parts.append(f'<p>{_e(study.description)}</p>')
    parts.append(f'<p>File <code>{_e(study.path)}</code>, base scenario <code>{_e(study.scenario)}</code>, '
                 f'seed {study.seed}; {len(table)} runs on {_e(summary.get("engine"))}, core '
                 f'{_e(summary.get("core"))}, {summary.get("wall_time_s", 0):.1f} s wall.</p>')
    parts.append(f'<p>Fixed overrides: <code>{_e(json.dumps(study.fixed))}</code></p>')
    if study.draws:
        parts.append('<h2>Drawn keys</h2><ul>' + ''.join(
            f'<li><code>{_e(k)}</code>: {_e(d.describe())}</li>' for k, d in study.draws.items()) + '</ul>')
    if study.kind == 'sensitivity':
        parts.append('<h2>Parameters</h2><ul>' + ''.join(
            f'<li><code>{_e(k)}</code>: {_e(d.describe())}</li>'
            for k, d in study.options['parameters'].items()) + '</ul>')
    if study.kind == 'sweep':
        parts.append('<h2>Grid</h2><ul>' + ''.join(
            f'<li><code>{_e(k)}</code>: {_e(v)}</li>' for k, v in study.grid.items()) + '</ul>')
    if 'overall' in summary:
        groups = {'all runs': summary['overall']}
        if 'by_variant' in summary:
            groups.update(summary['by_variant'])
        if study.kind == 'tune':
            groups = {name: _tune_group(table, name, study) for name in ('nominal', 'tuned')}
        parts.append('<h2>Summary</h2>' + _group_table(groups))
        parts.append(f'<p>Success: {_e(summary["overall"]["success_rule"])}.</p>')
    if study.kind == 'tune':
        t = summary['tune']
        parts.append('<h2>Tuned gains</h2><pre>' + _e(json.dumps(t['tuned_gains'], indent=1)) + '</pre>'
                     f'<p>Training cost {t["training_cost"]["tuned"]:.5g} '
                     f'(nominal {t["training_cost"]["nominal"]:.5g}); held-out validation cost '
                     f'{t["validation_cost"]["tuned"]:.5g} (nominal {t["validation_cost"]["nominal"]:.5g}). '
                     'Files: tuned_gains.yaml, rise_controller.params.yaml.</p>')
    if study.kind == 'sensitivity':
        parts.append('<h2>Sobol indices</h2>' + _sobol_table(summary['sobol']))
    if summary.get('worst_runs'):
        rows = ''.join(
            f'<tr><td>{w["index"]}</td><td>{_e(w.get("variant") or "")}</td>'
            f'<td>{"at " + _fmt(w["divergence_time_s"]) + " s" if w["diverged"] else "no"}</td>'
            + ''.join(f'<td>{_fmt(w["rms_e1_deg"][a])}</td>' for a in AXES)
            + f'<td><code>{_e(w["replay"])}</code></td></tr>' for w in summary['worst_runs'])
        parts.append('<h2>Worst runs</h2><table><tr><th>run</th><th>variant</th><th>diverged</th>'
                     + ''.join(f'<th>{a} RMS</th>' for a in AXES) + f'<th>replay</th></tr>{rows}</table>')
    parts.append('<h2>Figures</h2>')
    for path in figures:
        data = base64.b64encode(path.read_bytes()).decode('ascii')
        parts.append(f'<figure><img alt="{_e(path.name)}" src="data:image/png;base64,{data}">'
                     f'<figcaption>{_e(path.name)}</figcaption></figure>')
    style = ('body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em}'
             'table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #bbb;padding:3px 6px}'
             'code{font-size:12px;word-break:break-all}img{max-width:100%}figure{margin:1em 0}')
    doc = (f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>heli study {_e(study.name)}</title>'
           f'<style>{style}</style></head><body>{"".join(parts)}</body></html>\n')
    (out_dir / 'report.html').write_text(doc, encoding='utf-8')
    return out_dir / 'report.html'


def _tune_group(table, name, study):
    return group_summary(table[table['variant'] == name], study.success_rms_deg)


def _sobol_table(sobol):
    indices = sobol['indices']
    names = list(next(iter(indices.values())))
    head = '<tr><th>parameter</th>' + ''.join(f'<th>{a} S1</th><th>{a} ST</th>' for a in AXES) + '</tr>'
    rows = ''.join('<tr><td><code>' + _e(n) + '</code></td>' + ''.join(
        f'<td>{indices[a][n]["S1"]:.3f}</td><td>{indices[a][n]["ST"]:.3f}</td>' for a in AXES) + '</tr>'
        for n in names)
    return f'<p>{_e(sobol["output"])}; {sobol["runs"]} runs.</p><table>{head}{rows}</table>'
