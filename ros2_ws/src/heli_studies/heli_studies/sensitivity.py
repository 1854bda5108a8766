"""Global sensitivity: Sobol indices (SALib) of the RMS tracking error per axis. No ROS import.

    kind: sensitivity
    samples: 64                  SALib's base sample N: N (P + 2) runs for P parameters
    parameters:                  bounded distributions only (uniform, relative): the Sobol input ranges
      model.*: {relative: 20}
      model.rotor_speed: {uniform: [20, 60]}
      noise.snr_db: {uniform: [40, 60]}
    diverged_rms_deg: 90.0       the output value of a diverged run (its RMS |e1| has no value)

First-order (S1) and total (ST) indices with their 95 % bootstrap confidence, per axis, of
RMS |e1| over the metrics window. The sample is Saltelli's scheme on a scrambled Sobol sequence seeded
by the study seed.
"""

import numpy as np

from heli_offline.metrics import AXES
from heli_runtime.config_schema import ConfigError

from heli_studies.plans import read_draws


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
