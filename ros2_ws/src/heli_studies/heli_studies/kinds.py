"""The registry of study kinds: every StudyKind by its name, in the order the `kind` key lists them.
No ROS import.

A new kind is one module with a StudyKind subclass and its instance `KIND` (study_kind.py says what
each hook does), and one line in STUDY_KINDS below; spec.py, study.py, report.py and cli.py reach it
through `kind_named`.
"""

from heli_studies import compare, monte_carlo, sensitivity, sweep, tune

STUDY_KINDS = {kind.name: kind for kind in (
    monte_carlo.KIND,
    sweep.KIND,
    compare.KIND,
    tune.KIND,
    sensitivity.KIND,
)}


def kind_named(name):
    """The StudyKind of a checked study's `kind`."""
    return STUDY_KINDS[name]
