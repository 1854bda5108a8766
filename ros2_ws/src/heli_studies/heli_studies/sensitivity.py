"""Global sensitivity: Sobol indices (SALib) of the RMS tracking error per axis. No ROS import.

    kind: sensitivity
    samples: 64                  SALib's base sample N: N (P + 2) runs for P parameters
    parameters:                  bounded distributions only (uniform, relative): the Sobol input ranges
      model.*: {relative: 20}
      model.rotor_speed: {uniform: [20, 60]}
      noise.snr_db: {uniform: [40, 60]}
    diverged_rms_deg: 90.0       the output value of a diverged run (its RMS |e1| has no value)

First-order (S1) and total (ST) indices with their 95 % bootstrap confidence, per axis, of
RMS |e1| over the metrics window (the summary's `sobol` entry). The sample is Saltelli's scheme on a
scrambled Sobol sequence seeded by the study seed; run i of the sample has the seed of spawn key (i,).
`--runs` replaces `samples`. Figures beside the common ones: RMS |e1| and the success rate against
each parameter, and bars of the Sobol indices per axis.
"""

import numpy as np

from heli_offline.metrics import AXES
from heli_runtime.config_schema import ConfigError

from heli_studies.figures import fig_vs_parameters, plt, save_figure
from heli_studies.html_parts import escape, key_list
from heli_studies.plans import RunPlan, read_draws, run_seed_sequence
from heli_studies.study_kind import StudyKind


class SensitivityKind(StudyKind):
    name = 'sensitivity'
    count_key = 'samples'

    def read(self, top, study, study_dir):
        study.options = read_sensitivity_options(top, study.base_data)

    def plan(self, study):
        keys = list(study.options['parameters'])
        plans = []
        for i, row in enumerate(sample_matrix(study)):
            seed = int(run_seed_sequence(study.seed, i).generate_state(1, dtype=np.uint32)[0])
            values = {k: float(v) for k, v in zip(keys, row)}
            plans.append(RunPlan(index=i, seed=seed, values=values, overrides=dict(values)))
        return plans

    def summary_results(self, study, table):
        return {'sobol': analyse(study, table)}

    def console_lines(self, summary):
        lines = []
        for axis, idx in summary['sobol']['indices'].items():
            top = sorted(idx.items(), key=lambda kv: -kv[1]['ST'])[:4]
            lines.append(f'  {axis}: largest total Sobol indices ' + ', '.join(f"{k} {v['ST']:.2f}" for k, v in top))
        return lines

    def report_settings(self, study):
        return [key_list('Parameters', {k: d.describe() for k, d in study.options['parameters'].items()})]

    def report_results(self, study, summary):
        return ['<h2>Sobol indices</h2>' + sobol_table(summary['sobol'])]

    def figures(self, study, table, summary, out_dir):
        keys = list(study.options['parameters'])
        return (fig_vs_parameters(table, keys, out_dir) if len(table) else []) + fig_sobol(summary, out_dir)


KIND = SensitivityKind()


def read_sensitivity_options(top, base_data):
    params = read_draws(top.raw('parameters'), 'parameters', base_data, allow=lambda d: d.bounds() is not None)
    if not params:
        raise ConfigError("key 'parameters': give at least one parameter with bounds")
    samples = top.raw('samples', 64)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"key 'samples': must be an integer >= 1, got {samples!r}")
    cap = top.number('diverged_rms_deg', 90.0, minimum=0.0, strict_minimum=True)
    return {'parameters': params, 'samples': samples, 'diverged_rms_deg': cap}


def problem(study):
    params = study.options['parameters']
    return {'num_vars': len(params), 'names': list(params), 'bounds': [list(d.bounds()) for d in params.values()]}


def sample_matrix(study):
    from SALib.sample import sobol

    return sobol.sample(problem(study), study.options['samples'], calc_second_order=False, seed=study.seed)


def analyse(study, table):
    """{axis: {parameter: {S1, S1_conf, ST, ST_conf}}} from the table's RMS |e1| (diverged runs capped)."""
    from SALib.analyze import sobol

    prob = problem(study)
    cap = study.options['diverged_rms_deg']
    out = {'output': f'RMS |e1| over the metrics window, deg (diverged runs: {cap:g})', 'samples': study.options[
        'samples'], 'runs': len(table), 'indices': {}}
    for axis in AXES:
        y = table[f'rms_e1_deg_{axis}'].to_numpy(dtype=float).copy()
        y[~np.isfinite(y) | table['diverged'].to_numpy()] = cap
        if np.ptp(y) == 0.0:
            out['indices'][axis] = {name: {'S1': 0.0, 'S1_conf': 0.0, 'ST': 0.0, 'ST_conf': 0.0}
                                    for name in prob['names']}
            continue
        res = sobol.analyze(prob, y, calc_second_order=False, seed=study.seed, print_to_console=False)
        out['indices'][axis] = {name: {'S1': float(res['S1'][j]), 'S1_conf': float(res['S1_conf'][j]),
                                       'ST': float(res['ST'][j]), 'ST_conf': float(res['ST_conf'][j])}
                                for j, name in enumerate(prob['names'])}
    return out


def fig_sobol(summary, out_dir):
    indices = summary['sobol']['indices']
    names = list(next(iter(indices.values())))
    fig, axes = plt.subplots(3, 1, figsize=(max(8, 0.45 * len(names) + 2), 9), sharex=True)
    x = np.arange(len(names))
    for ax, a in zip(axes, AXES):
        s1 = [indices[a][n]['S1'] for n in names]
        st = [indices[a][n]['ST'] for n in names]
        ax.bar(x - 0.2, s1, 0.4, yerr=[indices[a][n]['S1_conf'] for n in names], label='S1 (first order)')
        ax.bar(x + 0.2, st, 0.4, yerr=[indices[a][n]['ST_conf'] for n in names], label='ST (total)')
        ax.set_ylabel(f'{a}')
        ax.grid(True, axis='y', alpha=0.3)
    axes[0].legend()
    axes[0].set_title('Sobol indices of RMS |e1| per axis (95 % bootstrap confidence)')
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels(names, rotation=60, ha='right', fontsize=8)
    return [save_figure(fig, out_dir, 'sobol.png')]


def sobol_table(sobol):
    indices = sobol['indices']
    names = list(next(iter(indices.values())))
    head = '<tr><th>parameter</th>' + ''.join(f'<th>{a} S1</th><th>{a} ST</th>' for a in AXES) + '</tr>'
    rows = ''.join('<tr><td><code>' + escape(n) + '</code></td>' + ''.join(
        f'<td>{indices[a][n]["S1"]:.3f}</td><td>{indices[a][n]["ST"]:.3f}</td>' for a in AXES) + '</tr>'
        for n in names)
    return f'<p>{escape(sobol["output"])}; {sobol["runs"]} runs.</p><table>{head}{rows}</table>'
