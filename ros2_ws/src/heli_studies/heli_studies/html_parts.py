"""Pieces of the HTML report that the common report and the kinds' sections share. No ROS import."""

import html

from heli_offline.metrics import AXES


def escape(x):
    return html.escape(str(x))


def number(x, digits=4):
    """A figure of the report: `digits` significant digits for a float, n/a for None."""
    if x is None:
        return 'n/a'
    if isinstance(x, float):
        return f'{x:.{digits}g}'
    return escape(x)


def key_list(title, items):
    """A heading and the list of `key: text` of {key path: text}."""
    return (f'<h2>{escape(title)}</h2><ul>'
            + ''.join(f'<li><code>{escape(k)}</code>: {escape(v)}</li>' for k, v in items.items()) + '</ul>')


def group_table(groups):
    """One row per set of runs {name: group_summary}: runs, success rate, divergences, RMS |e1|, effort."""
    head = ('<tr><th>set</th><th>runs</th><th>success rate</th><th>diverged</th>'
            + ''.join(f'<th>{a} RMS |e1| p50 / p95 [deg]</th>' for a in AXES)
            + '<th>effort p50</th></tr>')
    rows = []
    for name, g in groups.items():
        cells = [f'<td>{escape(name)}</td><td>{g["runs"]}</td><td>{number(g["success_rate"])}</td>'
                 f'<td>{g["diverged"]}</td>']
        for a in AXES:
            p = g['axes'][a]['rms_e1_deg']
            cells.append(f'<td>{number(p["p50"])} / {number(p["p95"])}</td>')
        cells.append(f'<td>{number(g["effort"]["p50"])}</td>')
        rows.append('<tr>' + ''.join(cells) + '</tr>')
    return f'<table>{head}{"".join(rows)}</table>'
