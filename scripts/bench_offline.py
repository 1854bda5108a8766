"""Offline simulation speed: the paper's 100 s scenario (RK4 at 1 kHz, control at 500 Hz, no ROS).

    ./heli bench offline [--repeat N]

Prints the wall time of each run and the real-time factor; the goal is <= 10 s wall (>= 10x real time).
"""

import argparse
import time

from heli_bringup.scenario import load_scenario
from heli_bringup.simulation import run_offline


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--control-rate', type=float, default=500.0)
    args = parser.parse_args()
    scenario = load_scenario('paper', {'control_rate': args.control_rate})
    walls = []
    for i in range(args.repeat):
        started = time.perf_counter()
        traj = run_offline(scenario)
        walls.append(time.perf_counter() - started)
        print(f'run {i + 1}: {walls[-1]:.2f} s wall for {len(traj.t) / scenario.control_rate:.0f} s simulated '
              f'({scenario.duration / walls[-1]:.1f}x real time)')
    best = min(walls)
    print(f'offline 100 s scenario at {args.control_rate:g} Hz control: best {best:.2f} s wall, '
          f'{scenario.duration / best:.1f}x real time (goal: <= 10 s, >= 10x) -> '
          f'{"met" if best <= 10.0 else "NOT met"}')


if __name__ == '__main__':
    main()
