"""The monte_carlo kind: `runs` independent draws of the study's distributions. No ROS import.

    kind: monte_carlo
    runs: N                      run i draws from spawn key (i,)
    draws: {key: distribution}

Figures beside the common ones: RMS |e1| and the success rate against each drawn parameter.
"""

from heli_studies.figures import fig_vs_parameters
from heli_studies.plans import drawn_plans
from heli_studies.study_kind import StudyKind, read_drawn_runs


class MonteCarloKind(StudyKind):
    name = 'monte_carlo'

    def read(self, top, study, study_dir):
        read_drawn_runs(top, study)

    def plan(self, study):
        return drawn_plans(study, study.runs)

    def figures(self, study, table, summary, out_dir):
        return fig_vs_parameters(table, list(study.draws), out_dir) if len(table) else []


KIND = MonteCarloKind()
