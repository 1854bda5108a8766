"""The one-file HTML report of a study (its figures embedded as base64) and its figures. No ROS import.

The report: the study's file, scenario, engine and fixed overrides, the drawn keys, the kind's settings,
the summary table (the kind's groups), the kind's results, the worst runs with their replay commands,
and every figure. Figures (PNG files in the study's folder): the distributions of the tracking error
(ECDF of RMS |e1| and histograms of max |e1| per axis) of every kind, then the kind's own (its module
says which).
"""

import base64
import json

from heli_offline.metrics import AXES

from heli_studies.figures import fig_distributions
from heli_studies.html_parts import escape, group_table, key_list, number
from heli_studies.kinds import kind_named


def write_figures(study, table, summary, out_dir):
    paths = []
    if len(table):
        paths.append(fig_distributions(table, out_dir, study.name))
    return paths + kind_named(study.kind).figures(study, table, summary, out_dir)


def write_report(study, table, summary, out_dir):
    """report.html: the summary, the worst runs with their replay commands, every figure embedded."""
    kind = kind_named(study.kind)
    figures = write_figures(study, table, summary, out_dir)
    parts = [f'<h1>Study {escape(study.name)} ({escape(study.kind)})</h1>']
    if study.description:
        parts.append(f'<p>{escape(study.description)}</p>')
    parts.append(f'<p>File <code>{escape(study.path)}</code>, base scenario <code>{escape(study.scenario)}</code>, '
                 f'seed {study.seed}; {len(table)} runs on {escape(summary.get("engine"))}, core '
                 f'{escape(summary.get("core"))}, {summary.get("wall_time_s", 0):.1f} s wall.</p>')
    parts.append(f'<p>Fixed overrides: <code>{escape(json.dumps(study.fixed))}</code></p>')
    if study.draws:
        parts.append(key_list('Drawn keys', {k: d.describe() for k, d in study.draws.items()}))
    parts += kind.report_settings(study)
    if 'overall' in summary:
        parts.append('<h2>Summary</h2>' + group_table(kind.report_groups(study, table, summary)))
        parts.append(f'<p>Success: {escape(summary["overall"]["success_rule"])}.</p>')
    parts += kind.report_results(study, summary)
    if summary.get('worst_runs'):
        rows = ''.join(
            f'<tr><td>{w["index"]}</td><td>{escape(w.get("variant") or "")}</td>'
            f'<td>{"at " + number(w["divergence_time_s"]) + " s" if w["diverged"] else "no"}</td>'
            + ''.join(f'<td>{number(w["rms_e1_deg"][a])}</td>' for a in AXES)
            + f'<td><code>{escape(w["replay"])}</code></td></tr>' for w in summary['worst_runs'])
        parts.append('<h2>Worst runs</h2><table><tr><th>run</th><th>variant</th><th>diverged</th>'
                     + ''.join(f'<th>{a} RMS</th>' for a in AXES) + f'<th>replay</th></tr>{rows}</table>')
    parts.append('<h2>Figures</h2>')
    for path in figures:
        data = base64.b64encode(path.read_bytes()).decode('ascii')
        parts.append(f'<figure><img alt="{escape(path.name)}" src="data:image/png;base64,{data}">'
                     f'<figcaption>{escape(path.name)}</figcaption></figure>')
    style = ('body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em}'
             'table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #bbb;padding:3px 6px}'
             'code{font-size:12px;word-break:break-all}img{max-width:100%}figure{margin:1em 0}')
    doc = (f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>heli study {escape(study.name)}</title>'
           f'<style>{style}</style></head><body>{"".join(parts)}</body></html>\n')
    (out_dir / 'report.html').write_text(doc, encoding='utf-8')
    return out_dir / 'report.html'
