"""Deterministic offline figures of the loop's safety behaviour (docs/safety.md):

    ./heli bench safety_figures [--t-fault 20] [--horizon 30]

1. survival after a killed noise node (inputs lost for good: the plant holds the last command for the
   input timeout, 0.25 s, then the failsafe's neutral command) and after a deactivate (the neutral
   command at once), for each neutral_mode, on the paper scenario and in hover;
2. the transient after a ~/reset and after the recovery from a 0.5 s input loss, bumpless (the first
   command equals the command in force) against the law restarting from zero;
3. the servo step at the tick a run-time gain change (K x 1.5) takes effect, bumpless and not.

Every figure comes from heli_studies.safety (the offline loop; the scenario's seeds).
"""

import argparse
import math
import sys

import numpy as np

from heli_offline.scenario import load_scenario
from heli_studies import safety as study


def _fmt_survival(value, horizon):
    return f'> {horizon:g} s (no crash)' if value is None else f'{value:.3f} s'


def _scenarios(paper):
    """(name, scenario, input timeout of its noise-kill case)."""
    return [
        ('paper: sine reference, disturbance, 500 Hz', paper, 0.25),
        ('hover with the disturbance, 500 Hz', study.hover(paper), 0.25),
        ('fault tests: hover, no disturbance, 250 Hz', study.fault_test_scenario(), 0.05),
    ]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--t-fault', type=float, default=20.0, help='time of the fault, s')
    parser.add_argument('--horizon', type=float, default=30.0, help='seconds flown after the fault')
    parser.add_argument('--time-constant', type=float, default=0.5, help='hold_filtered time constant, s')
    parser.add_argument('--loss', type=float, default=0.3, help='input loss before the recovery, s')
    parser.add_argument('--only', choices=('survival', 'recovery', 'gains'), help='one part only')
    parser.add_argument('--scenario', type=int, choices=(0, 1, 2), help='one scenario only (index in the list)')
    args = parser.parse_args(argv)
    paper = load_scenario('paper')
    trim = paper.model.trim_command()
    scenarios = _scenarios(paper)
    if args.scenario is not None:
        scenarios = [scenarios[args.scenario]]
    if args.only in (None, 'survival'):
        print(f'1. survival after the fault at t = {args.t_fault:g} s, horizon {args.horizon:g} s '
              f'(neutral_time_constant {args.time_constant:g} s; trim = {np.round(trim, 4).tolist()})')
        for name, scenario, timeout in scenarios:
            for kind in ('kill', 'deactivate'):
                for mode in ('hold_filtered', 'centre', 'trim'):
                    value = study.survival(scenario, kind, mode, args.t_fault, args.horizon, args.time_constant,
                                           trim, timeout)
                    label = f'noise killed (timeout {timeout:g} s)' if kind == 'kill' else 'deactivate'
                    print(f'   {name:44s} {label:28s} {mode:14s} {_fmt_survival(value, args.horizon)}', flush=True)
    if args.only in (None, 'recovery'):
        print(f'2. largest |e1| (deg) within 5 s after the restart, and the servo step at the restart tick '
              f'(input loss {args.loss:g} s, neutral_mode trim as in the fault tests)')
        for name, scenario, timeout in scenarios:
            for loss, what in ((0.0, '~/reset'), (args.loss, 'recovery')):
                for bumpless in (False, True):
                    e1, step, start = study.recovery_excursion(scenario, bumpless, t_loss=args.t_fault, loss=loss,
                                                        mode='trim', time_constant=args.time_constant, trim=trim,
                                                        input_timeout=timeout)
                    how = 'bumpless ' if bumpless else 'from zero'
                    if e1 is None:
                        print(f'   {name:44s} {what:8s} {how}: crashed', flush=True)
                        continue
                    print(f'   {name:44s} {what:8s} {how}: roll {math.degrees(e1[0]):.3f}, pitch '
                          f'{math.degrees(e1[1]):.3f}, yaw {math.degrees(e1[2]):.3f} deg (at the restart '
                          f'{np.round(np.degrees(start), 3).tolist()}); step {np.round(step, 4).tolist()}',
                          flush=True)
    if args.only in (None, 'gains'):
        print(f'3. gain change K -> 1.5 K at t = {args.t_fault:g} s, paper scenario: command change at that tick '
              f'due to the change')
        new = paper.gains.replace(k=paper.gains.k * 1.5)
        for bumpless in (False, True):
            flight = study.fly(paper, args.t_fault + 2.0, bumpless=bumpless, t_gains=args.t_fault, new_gains=new)
            e1 = np.abs(flight.e1[int(round(args.t_fault * paper.control_rate)):]).max(axis=0)
            print(f'   {"bumpless " if bumpless else "plain    "}: step {np.abs(flight.gain_step).tolist()} '
                  f'servo units; largest |e1| in the 2 s after: {np.round(np.degrees(e1), 4).tolist()} deg')
    return 0


if __name__ == '__main__':
    sys.exit(main())
