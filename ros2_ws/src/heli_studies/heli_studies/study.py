"""Running a study: plan, check, compute on an engine, write the table, the summary, plots and the report.
No ROS import.

    from heli_studies import run_study
    result = run_study('robustness', engine='dask', workers=2, out='out/study-robustness', runs=100)
    result.table        # pandas DataFrame, one row per run, in index order
    result.summary      # the summary.json document
"""

import json
import math
import shlex
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heli_offline.metrics import AXES

from heli_studies import runner
from heli_studies.engine import make_engine
from heli_studies.kinds import kind_named
from heli_studies.report import write_report
from heli_studies.spec import load_study
from heli_studies.summary import group_summary

WORST = 10


@dataclass
class StudyResult:
    study: object
    table: object
    summary: dict
    out_dir: Path


def run_study(spec, engine='dask', workers=None, scheduler=None, out=None, runs=None, extra_set=None,
              progress=None, report=True, engine_object=None):
    """Run a study file (a shipped study's name, a path, or a mapping) and write its outputs into `out`
    (default out/study-<name>). Every check of the study file happens before the engine starts.
    `progress`: None (a bar on a terminal), True or False. `engine_object`: an engine already made."""
    import pandas as pd

    study = load_study(spec, runs=runs, extra_set=extra_set)
    kind = kind_named(study.kind)
    out_dir = Path(out or Path('out') / f'study-{study.name}')
    plans = kind.plan(study)
    eng = engine_object or make_engine(engine, workers=workers, scheduler=scheduler)
    started = time.perf_counter()
    try:
        rows, extra = kind.run(study, plans, eng, out_dir, progress)
    finally:
        wall = time.perf_counter() - started
        engine_text = eng.describe()
        if engine_object is None:
            eng.close()
    table = pd.DataFrame(rows)
    summary = summarise(study, table)
    summary.update(kind.summary_results(study, table))
    summary.update(extra)
    summary['engine'] = engine_text
    summary['core'] = runner.core_name()
    summary['wall_time_s'] = wall
    summary['runs_per_s'] = len(table) / wall if wall > 0 else None
    out_dir.mkdir(parents=True, exist_ok=True)
    table.to_csv(out_dir / 'runs.csv', index=False)
    with open(out_dir / 'summary.json', 'w', encoding='utf-8') as fh:
        json.dump(summary, fh, indent=2, default=_json_default, allow_nan=False)
        fh.write('\n')
    if report:
        write_report(study, table, summary, out_dir)
    return StudyResult(study=study, table=table, summary=summary, out_dir=out_dir)


def _json_default(obj):
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f'not JSON serialisable: {obj!r}')


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def badness(table):
    """Sort key of the worst runs: diverged first (earliest first), then the largest RMS |e1| of any axis."""
    worst_rms = table[[f'rms_e1_deg_{a}' for a in AXES]].max(axis=1).fillna(np.inf)
    div_time = table['divergence_time_s'].fillna(np.inf)
    return table.assign(_div=~table['diverged'], _t=div_time, _rms=-worst_rms).sort_values(
        ['_div', '_t', '_rms', 'index']).drop(columns=['_div', '_t', '_rms'])


def summarise(study, table):
    """The summary's common header, the kind's settings, the figures of all rows and of the kind's groups,
    and the worst runs."""
    kind = kind_named(study.kind)
    summary = {'study': study.name, 'kind': study.kind, 'file': study.path, 'description': study.description,
               'scenario': study.scenario, 'seed': study.seed, 'fixed': study.fixed,
               'draws': {k: d.describe() for k, d in study.draws.items()},
               'replay': f'{study.replay_prefix()} --set KEY=VALUE ... (the overrides column of runs.csv)'}
    summary.update(kind.summary_settings(study))
    if len(table) == 0:
        return summary
    summary['overall'] = group_summary(table, study.success_rms_deg)
    summary.update(kind.summary_groups(study, table))
    worst = badness(table).head(WORST)
    summary['worst_runs'] = [
        {'index': int(r['index']), 'variant': r.get('variant'), 'diverged': bool(r['diverged']),
         'divergence_time_s': _finite(r['divergence_time_s']),
         'rms_e1_deg': {a: _finite(r[f'rms_e1_deg_{a}']) for a in AXES},
         'overrides': r['overrides'],
         'replay': f"{study.replay_prefix()} " + ' '.join(f'--set {shlex.quote(o)}' for o in r['overrides'].split())}
        for _, r in worst.iterrows()]
    return summary
