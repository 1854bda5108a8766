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
PLAN_COLUMNS = {'index', 'seed', 'variant', 'group', 'overrides'}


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
                line={'shape': 'hv', 'width': 1.2}, marker={'size': 4, 'symbol': SYMBOLS[k % len(SYMBOLS)]},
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
    fig = make_subplots(rows=rows_n, cols=cols, horizontal_spacing=0.08,
                        vertical_spacing=min(0.25, 0.6 / rows_n) if rows_n > 1 else 0.1)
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
                marker={'size': 5, 'symbol': SYMBOLS[k % len(SYMBOLS)], 'opacity': 0.6}, name=set_name,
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
                      height=320 * rows_n + 90, margin={'l': 60, 'r': 20, 't': 70, 'b': 50})
    return fig


def interactive_figures(table, labels):
    """The report's plotly divs, in order; `labels`: {key: label} of the drawn numeric keys to plot against."""
    if not len(table):
        return []
    figures = [fig_ecdf(table)]
    if labels:
        figures.append(fig_against_keys(table, list(labels), labels))
    return [plotly_div(fig) for fig in figures]
