"""The study report's interactive figures (plotly). Every point is a run: its hover names the run and
its figures; a click shows the command that flies it again under the figures, with a copy button (the
commands are in the page once, as `runs_json`, not in every point). No ROS import.

- the ECDF of RMS |e1| per axis, one curve per set of runs (all runs, or each variant);
- the worst axis' RMS |e1| against each drawn numeric value, axes labelled with the key's meaning and
  unit (heli_offline.key_labels), diverged runs drawn as crosses along the top, named so in their hover.
"""

import json
import math

import numpy as np

from heli_offline.html_page import plotly_div
from heli_offline.metrics import AXES

from heli_studies.runner import METRIC_COLUMNS

SYMBOLS = ('circle', 'square', 'diamond', 'triangle-up', 'star', 'hexagon')
# One colour per set of runs, the same in every panel (plotly's default cycles per trace).
SET_COLOURS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#9467bd', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22')
PLAN_COLUMNS = {'index', 'seed', 'variant', 'group', 'overrides'}
MAX_PANELS = 6        # drawn values plotted against: those of the strongest rank correlation
PANEL_PX, GAP_PX = 260, 80


def run_name(index, variant):
    return f'run {int(index)}' + (f' ({variant})' if isinstance(variant, str) and variant else '')


def runs_json(study, table):
    """{run index: {name, replay}} of every run, for the page's click handler."""
    variants = table['variant'] if 'variant' in table else [None] * len(table)
    return json.dumps({int(i): {'name': run_name(i, v), 'replay': study.replay_command(o)}
                       for i, v, o in zip(table['index'], variants, table['overrides'])})


def run_sets(table):
    """[(name, rows)]: each variant, or all runs when the study has none."""
    if 'variant' in table and table['variant'].notna().any() and table['variant'].nunique() > 1:
        return [(str(v), table[table['variant'] == v]) for v in table['variant'].dropna().unique()]
    return [('all runs', table)]


def drawn_numeric_keys(table):
    """The table's drawn or swept values worth plotting against: numeric, not constant, not seeds."""
    keys = []
    for key in table.columns:
        if key in PLAN_COLUMNS or key in METRIC_COLUMNS or key.endswith('seed'):
            continue
        try:
            values = table[key].to_numpy(dtype=float)
        except (TypeError, ValueError):
            continue
        if np.isfinite(values).all() and len(np.unique(values)) > 1:
            keys.append(key)
    return keys


def strongest_keys(table, keys, limit=MAX_PANELS):
    """The `limit` keys of `keys` whose values rank-correlate most with the worst axis' RMS |e1| (a diverged
    run ranks worst), strongest first; all of them, in their order, when there are at most `limit`."""
    if len(keys) <= limit:
        return list(keys)
    worst = table[[f'rms_e1_deg_{a}' for a in AXES]].max(axis=1).to_numpy(dtype=float)
    worst = np.where(table['diverged'].to_numpy(dtype=bool) | ~np.isfinite(worst), np.inf, worst)
    ranks = np.argsort(np.argsort(worst, kind='stable'), kind='stable').astype(float)

    def strength(key):
        x = np.argsort(np.argsort(table[key].to_numpy(dtype=float), kind='stable'), kind='stable').astype(float)
        c = np.corrcoef(x, ranks)[0, 1]
        return abs(c) if np.isfinite(c) else 0.0
    return sorted(keys, key=lambda k: -strength(k))[:limit]


def fig_ecdf(table):
    """One panel per axis: the fraction of each set's runs whose RMS |e1| is at most x (diverged runs have
    none: a curve ends below 1 by their share)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    fig = make_subplots(rows=1, cols=3, subplot_titles=list(AXES), shared_yaxes=True)
    for k, (set_name, rows) in enumerate(run_sets(table)):
        completed = rows[~rows['diverged'].astype(bool)]
        for col, axis in enumerate(AXES, start=1):
            values = completed[f'rms_e1_deg_{axis}'].to_numpy(dtype=float)
            finite = np.isfinite(values)
            order = np.argsort(values[finite], kind='stable')
            x = values[finite][order]
            fig.add_trace(go.Scatter(
                x=x, y=np.arange(1, len(x) + 1) / max(len(rows), 1), mode='lines+markers',
                line={'shape': 'hv', 'width': 1.2, 'color': SET_COLOURS[k % len(SET_COLOURS)]},
                marker={'size': 4, 'symbol': SYMBOLS[k % len(SYMBOLS)]},
                name=set_name, legendgroup=set_name, showlegend=col == 1,
                customdata=completed['index'].to_numpy()[finite][order],
                hovertemplate=f'run %{{customdata}}: RMS |e1| {axis} %{{x:.4g}} deg<extra>{set_name}</extra>'),
                row=1, col=col)
            fig.update_xaxes(type='log', title_text=f'RMS |e1| {axis} over the window [deg]', row=1, col=col)
    fig.update_yaxes(title_text='fraction of the runs', range=[0, 1.02], row=1, col=1)
    n_div = int(table['diverged'].sum())
    fig.update_layout(title=f'ECDF of RMS |e1| per axis: {n_div} of {len(table)} runs diverged (a curve ends '
                            'below 1 by its diverged share)', height=430,
                      margin={'l': 60, 'r': 20, 't': 70, 'b': 50})
    return fig


def fig_against_keys(table, keys, labels):
    """The worst axis' RMS |e1| against each key of `keys` ({key: label} in `labels`); diverged runs as
    crosses along the top of each panel."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    cols = min(3, len(keys))
    rows_n = math.ceil(len(keys) / cols)
    height = PANEL_PX * rows_n + GAP_PX * rows_n + 60
    fig = make_subplots(rows=rows_n, cols=cols, horizontal_spacing=0.08,
                        vertical_spacing=GAP_PX / height if rows_n > 1 else 0.1)
    worst = table[[f'rms_e1_deg_{a}' for a in AXES]].max(axis=1).to_numpy(dtype=float)
    diverged = table['diverged'].to_numpy(dtype=bool)
    flown = worst[~diverged & np.isfinite(worst)]
    top = float(flown.max()) * 2 if len(flown) else 1.0
    sets = run_sets(table)
    for n, key in enumerate(keys):
        r, c = n // cols + 1, n % cols + 1
        for k, (set_name, rows) in enumerate(sets):
            mask = table.index.isin(rows.index)
            ok = mask & ~diverged & np.isfinite(worst)
            fig.add_trace(go.Scatter(
                x=table[key].to_numpy(dtype=float)[ok], y=worst[ok], mode='markers',
                marker={'size': 5, 'symbol': SYMBOLS[k % len(SYMBOLS)], 'opacity': 0.6,
                        'color': SET_COLOURS[k % len(SET_COLOURS)]}, name=set_name,
                legendgroup=set_name, showlegend=n == 0, customdata=table['index'].to_numpy()[ok],
                hovertemplate=(f'run %{{customdata}}: {labels[key]} = %{{x:.6g}}, worst-axis RMS |e1| '
                               f'%{{y:.4g}} deg<extra>{set_name}</extra>')), row=r, col=c)
        if diverged.any():
            fig.add_trace(go.Scatter(
                x=table[key].to_numpy(dtype=float)[diverged], y=np.full(int(diverged.sum()), top), mode='markers',
                marker={'symbol': 'x', 'size': 8, 'color': 'black'}, name='diverged', legendgroup='diverged',
                showlegend=n == 0,
                customdata=np.column_stack([table['index'].to_numpy()[diverged],
                                            table['divergence_time_s'].to_numpy(dtype=float)[diverged]]),
                hovertemplate=(f'run %{{customdata[0]}}: diverged at t = %{{customdata[1]:.3f}} s, {labels[key]} = '
                               '%{x:.6g}<extra>diverged</extra>')), row=r, col=c)
        fig.update_xaxes(title_text=labels[key], row=r, col=c)
        fig.update_yaxes(type='log', title_text='worst-axis RMS |e1| [deg]' if c == 1 else None, row=r, col=c)
    fig.update_layout(title='worst-axis RMS |e1| against each drawn value (crosses along the top: diverged runs)',
                      height=height, margin={'l': 60, 'r': 20, 't': 70, 'b': 50})
    return fig


def interactive_figures(table, labels):
    """The report's plotly divs, in order; `labels`: {key: label} of the drawn numeric keys, of which the
    MAX_PANELS of the strongest rank correlation are plotted against."""
    if not len(table):
        return []
    figures = [fig_ecdf(table)]
    if labels:
        keys = strongest_keys(table, list(labels))
        fig = fig_against_keys(table, keys, labels)
        if len(keys) < len(labels):
            fig.update_layout(title=f'worst-axis RMS |e1| against the {len(keys)} of {len(labels)} drawn values of the '
                                    'strongest rank correlation with it (crosses along the top: diverged runs)')
        figures.append(fig)
    return [plotly_div(fig) for fig in figures]
