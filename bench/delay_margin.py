"""The loop's delay margin: RMS |e1| per axis against a transport delay of whole control ticks between the
controller's command and the plant, on the paper scenario (offline loop, its seeds; deterministic).

    ./heli bench delay_margin [--duration 100] [--max-ticks 10] [--search 60]

Prints one row per delay 0..max-ticks (500 Hz: 2 ms a tick) and then the smallest delay at which the loop
diverges (the attitude leaves the scenario's divergence limit within the run), searched up to --search
ticks. The figures go into docs/across_hosts.md.
"""

import argparse
import sys

from heli_offline.metrics import AXES, compute_metrics
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline


def run(duration, ticks):
    scenario = load_scenario('paper', {'duration': duration, 'transport_delay_ticks': ticks})
    traj = run_offline(scenario)
    return scenario, compute_metrics(traj, min(scenario.metrics_window, duration / 2))


def row(scenario, metrics, ticks):
    ms = 1e3 * ticks / scenario.control_rate
    if metrics['diverged']:
        return f"| {ticks} | {ms:g} | diverged at t = {metrics['divergence_time_s']:.3f} s | | |"
    cells = ' | '.join(f"{metrics['axes'][a]['rms_e1_deg']:.5f}" for a in AXES)
    return f'| {ticks} | {ms:g} | {cells} |'


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration', type=float, default=100.0, help='simulated s per run (paper: 100)')
    parser.add_argument('--max-ticks', type=int, default=10, help='largest delay of the table, ticks')
    parser.add_argument('--search', type=int, default=60, help='largest delay tried for the divergence, ticks')
    args = parser.parse_args(argv)
    print(f'paper scenario, {args.duration:g} s per run; RMS |e1| over the last '
          f'{min(20.0, args.duration / 2):g} s, deg')
    print('| delay (ticks) | delay (ms) | roll | pitch | yaw |')
    print('|---|---|---|---|---|')
    first_divergent = None
    for ticks in range(args.max_ticks + 1):
        scenario, metrics = run(args.duration, ticks)
        print(row(scenario, metrics, ticks), flush=True)
        if metrics['diverged'] and first_divergent is None:
            first_divergent = ticks
    ticks = args.max_ticks + 1
    while first_divergent is None and ticks <= args.search:
        scenario, metrics = run(args.duration, ticks)
        print(row(scenario, metrics, ticks), flush=True)
        if metrics['diverged']:
            first_divergent = ticks
        ticks += 1
    if first_divergent is None:
        print(f'no divergence up to {args.search} ticks')
    else:
        print(f'smallest divergent delay: {first_divergent} ticks '
              f'({1e3 * first_divergent / scenario.control_rate:g} ms)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
