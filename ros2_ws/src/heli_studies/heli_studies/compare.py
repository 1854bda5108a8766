"""The compare kind: controller variants on identical draws. No ROS import.

    kind: compare
    runs: N                      draws; draw d comes from spawn key (d,) and every variant flies it
    draws: {key: distribution}
    variants:                    {name: key paths}, or {name: {gains: <gains file>}} (relative paths: from
      rise_sdu: {}               the study file's folder)
      pid: {controller.variant: pid}

The table holds draw d's runs in variant order (`group` d, `variant` its name); the summary has the
figures of every variant beside those of all runs. Figure beside the common ones: box plots of RMS |e1|
per axis and variant.
"""

from heli_offline.key_paths import load_gains_file
from heli_offline.scenario import apply_overrides, scenario_from_mapping
from heli_runtime.config_schema import ConfigError

from heli_studies.figures import fig_boxes
from heli_studies.plans import SCENARIO_ERRORS, RunPlan, check_path, draw_values, resolve_relative
from heli_studies.study_kind import StudyKind, read_drawn_runs
from heli_studies.summary import group_summary


class CompareKind(StudyKind):
    name = 'compare'

    def read(self, top, study, study_dir):
        read_drawn_runs(top, study)
        study.variants = read_variants(top.raw('variants'), study.base_data, study_dir)

    def plan(self, study):
        plans = []
        for d in range(study.runs):
            seed, values = draw_values(study.draws, study.seed, d)
            for name, variant in study.variants.items():
                plans.append(RunPlan(index=len(plans), seed=seed, values=dict(values),
                                     overrides={**values, **variant}, variant=name, group=d))
        return plans

    def summary_settings(self, study):
        return {'variants': study.variants}

    def summary_groups(self, study, table):
        return {'by_variant': {name: group_summary(table[table['variant'] == name], study.success_rms_deg)
                               for name in study.variants}}

    def console_groups(self, summary):
        return {'all': summary.get('overall'), **summary.get('by_variant', {})}

    def report_groups(self, study, table, summary):
        return {'all runs': summary['overall'], **summary['by_variant']}

    def figures(self, study, table, summary, out_dir):
        return fig_boxes(table, out_dir, list(study.variants)) if len(table) else []


KIND = CompareKind()


def read_variants(raw, base_data, study_dir):
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"key 'variants': expected a mapping of variant names to key paths, got {raw!r}")
    variants = {}
    for name, spec in raw.items():
        spec = {} if spec is None else spec
        if not isinstance(spec, dict):
            raise ConfigError(f"key 'variants.{name}': expected a mapping of key paths (or gains: FILE), got {spec!r}")
        overrides = {}
        for key, value in spec.items():
            if key == 'gains':
                overrides.update(load_gains_file(resolve_relative(value, study_dir)))
            else:
                check_path(key, f'variants.{name}')
                overrides[key] = value
        try:
            scenario_from_mapping(apply_overrides(base_data, overrides))
        except SCENARIO_ERRORS as exc:
            raise ConfigError(f"key 'variants.{name}': {overrides!r} is refused by the scenario: {exc}") from None
        variants[str(name)] = overrides
    return variants
