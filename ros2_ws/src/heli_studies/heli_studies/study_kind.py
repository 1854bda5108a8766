"""StudyKind: everything that makes one kind of study (monte_carlo, sweep, ...) what it is. No ROS import.

A kind is one module holding a StudyKind subclass and its instance `KIND`, listed in kinds.py. The
common parts of a study (spec.py: the keys every study file has; study.py: running, the table and the
summary's common figures; report.py: the common report and figures) call the kind's hooks below, in
this order, and never look at the kind's name:

    read               its section of the study file (the keys beside the common ones), into the Study
    plan               the runs to fly, in table order (None: the kind plans and runs them itself in run)
    run                the rows of those runs on an engine, and the summary entries the run produced;
                       with a planned study, through its RunStore (store.py: kept on disk, resumable)
    summary_settings   summary.json entries after the common header (what the kind's section set)
    summary_groups     summary.json entries after 'overall' (figures of named subsets of the rows)
    summary_results    summary.json entries after 'worst_runs' (what the kind computes from the table)
    console_groups     the sets of rows the command line prints a line for {name: group_summary}
    console_lines      lines the command line prints after those
    report_settings    HTML after the drawn keys (what the kind's section set)
    report_groups      the rows of the report's summary table {name: group_summary}
    report_results     HTML after the summary table
    figures            the kind's PNG files after the common ones

Every hook but plan has a default that adds nothing (the groups: all runs in one), so a kind overrides
only what it has.
"""

from heli_studies.batch import execute
from heli_studies.engine import Progress
from heli_studies.plans import read_count, read_draws


class StudyKind:
    name = None
    count_key = 'runs'    # the key `--runs` (run_study's `runs`) replaces

    def read(self, top, study, study_dir):
        """Read the kind's keys from `top` (the study file's Section) into `study`; `study_dir` is the
        file's folder (None for a mapping), against which relative paths resolve."""

    def plan(self, study):
        """The RunPlan list of the study, in table order; None when `run` plans the runs itself."""
        raise NotImplementedError(f'study kind {self.name!r}: no plan')

    def run(self, study, plans, engine, out_dir, progress, store=None):
        """(rows in plan order, summary entries of the run itself). `store`: the RunStore of `plans` that
        keeps each completed chunk (None: none kept)."""
        bar = Progress(len(plans), study.name, enabled=progress)
        try:
            rows = execute(study, plans, engine, progress=bar, store=store)
        finally:
            bar.close()
        return rows, {}

    def summary_settings(self, study):
        return {}

    def summary_groups(self, study, table):
        return {}

    def summary_results(self, study, table):
        return {}

    def console_groups(self, summary):
        return {'all': summary.get('overall')}

    def console_lines(self, summary):
        return []

    def report_settings(self, study):
        return []

    def report_groups(self, study, table, summary):
        return {'all runs': summary['overall']}

    def report_results(self, study, summary):
        return []

    def figures(self, study, table, summary, out_dir):
        return []


def read_drawn_runs(top, study, default_runs=...):
    """The `draws` and `runs` keys of the kinds that draw their runs (default_runs ...: required)."""
    study.draws = read_draws(top.raw('draws', {}) or {}, 'draws', study.base_data)
    study.runs = read_count(top, 'runs', default_runs)
