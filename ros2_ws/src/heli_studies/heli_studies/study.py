"""Running a study: plan, check, compute on an engine, write the table, the summary, plots and the report.
No ROS import.

    from heli_studies import run_study
    result = run_study('robustness', engine='dask', workers=2, out='out/study-robustness', runs=100)
    result.table        # pandas DataFrame, one row per run, in index order
    result.summary      # the summary.json document

Every completed chunk of runs is kept in the folder's runs file as it comes in (store.py); with
`resume=True` a study goes on from the runs file of an interrupted one in the same folder, flies only
the runs not in it and writes the same table and summary as an uninterrupted study. A KeyboardInterrupt
(Ctrl-C) during a study raises StudyInterrupted, which says how many runs the folder keeps.
"""

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heli_offline.metrics import AXES
from heli_runtime.config_schema import ConfigError

from heli_studies import runner
from heli_studies.engine import check_dashboard_support, make_engine
from heli_studies.kinds import kind_named
from heli_studies.provenance import provenance
from heli_studies.report import write_report
from heli_studies.spec import load_study
from heli_studies.store import RUNS_FILE, RunStore, core_version, kept_on_disk, plain_json
from heli_studies.summary import group_summary

WORST = 10


@dataclass
class StudyResult:
    study: object
    table: object
    summary: dict
    out_dir: Path
    kept: int = 0       # runs taken from the folder's runs file (resume) instead of flown


class StudyInterrupted(KeyboardInterrupt):
    """A study of kind `kind` stopped by a KeyboardInterrupt: `kept` of its `total` runs are in `out_dir`'s
    runs file (`resumable` False: a kind whose runs are not kept, total None)."""

    def __init__(self, out_dir, kept, total, resumable, kind):
        super().__init__(f'{kept} of {total} runs kept in {out_dir}' if resumable else 'no runs kept')
        self.out_dir, self.kept, self.total, self.resumable, self.kind = out_dir, kept, total, resumable, kind


def run_study(spec, engine='dask', workers=None, scheduler=None, out=None, runs=None, extra_set=None,
              progress=None, report=True, engine_object=None, resume=False, dashboard=False, notify=None):
    """Run a study file (a shipped study's name, a path, or a mapping) and write its outputs into `out`
    (default out/study-<name>). Every check of the study file happens before the engine starts.
    `progress`: None (a bar on a terminal), True or False. `engine_object`: an engine already made.
    `resume`: go on from the runs file in `out` (the module doc). `dashboard`: start Dask's dashboard.
    `notify(line)`: receives what the run has to say before its result (resume counts, dashboard URL)."""
    import pandas as pd

    notify = notify or (lambda line: None)
    study = load_study(spec, runs=runs, extra_set=extra_set)
    kind = kind_named(study.kind)
    out_dir = Path(out or Path('out') / f'study-{study.name}')
    plans = kind.plan(study)
    if resume and plans is None:
        raise ConfigError(f'--resume: a {study.kind} study cannot be resumed (the runs it flies follow the '
                          'state of its optimiser, which is not kept); run it again without --resume')
    dashboard_note = check_dashboard_support(engine, scheduler) if dashboard and engine_object is None else None
    # The runs file is read (and a foreign one refused) before the engine starts, and written after.
    store = RunStore.load(out_dir, study, plans, resume=resume) if plans is not None else None
    if resume:
        notify(_resume_line(store, out_dir, len(plans)))
    try:
        eng = engine_object or make_engine(engine, workers=workers, scheduler=scheduler, dashboard=dashboard)
        if store is not None:
            store.start()
        if dashboard and engine_object is None:
            url = eng.dashboard_url
            note = ''
            if url and dashboard_note:
                note = f' ({dashboard_note}: {url.rsplit("/", 1)[0]}/info/main/workers.html)'
            notify(f'dask dashboard: {url}{note}' if url else 'dask dashboard: the scheduler serves none')
        kept = store.kept() if store is not None else 0
        started = time.perf_counter()
        try:
            rows, extra = kind.run(study, plans, eng, out_dir, progress, store=store)
        finally:
            wall = time.perf_counter() - started
            engine_text = eng.describe()
            if engine_object is None:
                eng.close()
            if store is not None:
                store.close()
        table = pd.DataFrame(rows)
        summary = summarise(study, table)
        summary.update(kind.summary_results(study, table))
        summary.update(extra)
        summary['engine'] = engine_text
        summary['core'] = runner.core_name()
        summary['wall_time_s'] = wall
        flown = len(table) - kept
        summary['runs_per_s'] = flown / wall if wall > 0 and flown > 0 else None
        summary['provenance'] = {**provenance(engine_text, summary['core'], core_version()),
                                 'runs_flown': flown, 'runs_kept_from_before': kept}
        out_dir.mkdir(parents=True, exist_ok=True)
        table.to_csv(out_dir / 'runs.csv', index=False)
        with open(out_dir / 'summary.json', 'w', encoding='utf-8') as fh:
            json.dump(summary, fh, indent=2, default=plain_json, allow_nan=False)
            fh.write('\n')
        if report:
            write_report(study, table, summary, out_dir)
    except KeyboardInterrupt:
        if store is not None:
            store.close()
        if plans is None:
            raise StudyInterrupted(out_dir, 0, None, False, study.kind) from None
        raise StudyInterrupted(out_dir, kept_on_disk(out_dir, study, plans), len(plans), True, study.kind) from None
    return StudyResult(study=study, table=table, summary=summary, out_dir=out_dir, kept=kept)


def _resume_line(store, out_dir, total):
    if not store.resumed:
        return f'resume: no runs file in {out_dir} yet: flying all {total} runs'
    kept = store.kept()
    line = f'resume: {kept} of {total} runs kept from {out_dir / RUNS_FILE}, {total - kept} to fly'
    if store.other_core:
        line += f' ({store.other_core} runs there came from another core version and are flown again)'
    return line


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
         'replay': study.replay_command(r['overrides'])}
        for _, r in worst.iterrows()]
    return summary
