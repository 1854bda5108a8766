"""The one-file HTML report of a study, and its figures. No ROS import.

The report (templates/study_report.html.j2, on the common page of heli_offline.html_page), readable
first: the summary (runs, divergences, success, the kind's groups), then the figures (interactive, from
heli_studies.interactive: each point a run, its replay command a click away; then the study's PNG figures
embedded), then the tables (the kind's results, the worst runs with a copy button for their replay
commands, the settings and the drawn values, labelled with their meaning and unit). Diverged runs are
marked with a cross and the time, not by colour.

Figures (PNG files in the study's folder): the distributions of the tracking error (ECDF of RMS |e1|
and histograms of max |e1| per axis) of every kind, then the kind's own (its module says which).
"""

import base64
import json
from pathlib import Path

from markupsafe import Markup

from heli_offline.html_page import render_page
from heli_offline.key_labels import declared_keys, key_label
from heli_offline.metrics import AXES

from heli_studies.figures import fig_distributions
from heli_studies.html_parts import group_table, number
from heli_studies.interactive import drawn_numeric_keys, interactive_figures, runs_json
from heli_studies.kinds import kind_named

TEMPLATE = 'study_report.html.j2'


def write_figures(study, table, summary, out_dir):
    paths = []
    if len(table):
        paths.append(fig_distributions(table, out_dir, study.name))
    return paths + kind_named(study.kind).figures(study, table, summary, out_dir)


def _script_json(text):
    """JSON for inside a <script> element: no '<' that could close it."""
    return Markup(text.replace('<', '\\u003c'))


def report_context(study, table, summary, images):
    kind = kind_named(study.kind)
    declared = declared_keys(study.base_data)
    labels = {key: key_label(key, declared) for key in drawn_numeric_keys(table)} if len(table) else {}
    overall = summary.get('overall')
    return {
        'name': study.name, 'kind': study.kind, 'description': study.description, 'path': str(study.path),
        'scenario': study.scenario, 'seed': study.seed, 'fixed': json.dumps(study.fixed),
        'replay': summary.get('replay', ''), 'runs': len(table), 'engine': summary.get('engine'),
        'core': summary.get('core'), 'wall_time_s': summary.get('wall_time_s', 0.0), 'overall': overall,
        'success_rule': overall['success_rule'] if overall else '',
        'groups': Markup(group_table(kind.report_groups(study, table, summary))) if overall else None,
        'figures': interactive_figures(table, labels),
        'images': [{'name': p.name, 'data': base64.b64encode(Path(p).read_bytes()).decode('ascii')} for p in images],
        'results': [Markup(part) for part in kind.report_results(study, summary)],
        'settings': [Markup(part) for part in kind.report_settings(study)],
        'worst_runs': summary.get('worst_runs', []), 'axes': AXES,
        'draws': [{'key': k, 'label': key_label(k, declared), 'text': d.describe()} for k, d in study.draws.items()],
        'runs_json': _script_json(runs_json(study, table) if len(table) else '{}'),
    }


def write_report(study, table, summary, out_dir):
    """report.html (and the PNG figures it embeds, in `out_dir`)."""
    images = write_figures(study, table, summary, out_dir)
    html = render_page(Path(__file__).parent / 'templates', TEMPLATE, report_context(study, table, summary, images),
                       filters={'number': number})
    (out_dir / 'report.html').write_text(html, encoding='utf-8')
    return out_dir / 'report.html'
