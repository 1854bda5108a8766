"""The loop over a lossy link: reliable on heli's Fast DDS profile, reliable on Fast DDS's own heartbeat
timing, and best effort.

Flies scripts/netns_stack.py (realtime, the nodes on SCHED_FIFO, `--drop-percent` of the datagrams each
namespace receives dropped) `--runs` times in each configuration, in turn: every stream reliable on heli's
profile (heli_runtime/fastdds_profile.xml, a heartbeat every 10 ms, what every heli process takes by
default), reliable on Fast DDS 2's defaults written out as a profile file (a heartbeat every 3 s), and
best effort on heli's profile. Prints each flight's crash, RMS |e1| over the second half and command
latency p99, then per configuration the flights that tracked within test_netns_stack.py's
LOSSY_TRACK_BOUND_DEG. Needs root and nftables, as the script does.

    ./heli bench lossy_timing [--runs 5] [--duration 8] [--drop-percent 2] [--out DIR]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from module_constants import module_constant

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / 'scripts' / 'netns_stack.py'
TRACK_BOUND_DEG = tuple(module_constant(ROOT / 'ros2_ws/src/heli_bringup/test/test_netns_stack.py',
                                        'LOSSY_TRACK_BOUND_DEG'))
# Fast DDS 2's own reliability timing (its defaults, written out), in place of heli's profile.
FAST_DDS_TIMING = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>
  <data_writer profile_name="fast_dds_timing_writer" is_default_profile="true"><times>
    <heartbeatPeriod><sec>3</sec><nanosec>0</nanosec></heartbeatPeriod>
    <nackResponseDelay><sec>0</sec><nanosec>5000000</nanosec></nackResponseDelay>
  </times></data_writer>
  <data_reader profile_name="fast_dds_timing_reader" is_default_profile="true"><times>
    <heartbeatResponseDelay><sec>0</sec><nanosec>5000000</nanosec></heartbeatResponseDelay>
  </times></data_reader>
</profiles></dds>
"""


def fly(out, tag, args, profile, reliability):
    """One flight; its figures.json (None if the loop never closed), the script's output beside it."""
    from heli_runtime.node_main import DDS_PROFILE_VARIABLES
    env = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_VARIABLES}
    if profile is not None:
        env.update({name: str(profile) for name in DDS_PROFILE_VARIABLES})
    done = subprocess.run([sys.executable, str(SCRIPT), '--duration', str(args.duration), '--out', str(out),
                           '--tag', tag, '--rt-priority', '40', '--drop-percent', str(args.drop_percent),
                           '--stream-reliability', reliability], env=env, capture_output=True, text=True,
                          timeout=300)
    (out / 'output.txt').write_text(done.stdout + done.stderr)
    figures = out / 'figures.json'
    return json.loads(figures.read_text()) if figures.exists() else None


def tracked(figures):
    return figures is not None and figures['plant_crashed'] is False and all(
        rms < bound for rms, bound in zip(figures['rms_e1_deg_second_half'].values(), TRACK_BOUND_DEG))


def describe(figures):
    if figures is None:
        return 'no servo command reached the recorder'
    rms = '/'.join(f'{v:.3f}' for v in figures['rms_e1_deg_second_half'].values())
    return (f'crashed {figures["plant_crashed"]}, RMS |e1| {rms} deg, latency p99 '
            f'{figures["latency_ms"]["p99"]:.1f} ms, load {figures["load_average"][0]:.1f}')


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli bench lossy_timing', description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--duration', type=float, default=8.0, help='wall seconds of each flight')
    parser.add_argument('--drop-percent', type=int, default=2)
    parser.add_argument('--out', help='folder of the flights (default: a new temporary folder)')
    args = parser.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix='lossy_timing_'))
    out.mkdir(parents=True, exist_ok=True)
    timing_file = out / 'fast_dds_timing.xml'
    timing_file.write_text(FAST_DDS_TIMING)
    # name: (letter of the flights' folders and tags, profile file (None: heli's), stream reliability)
    configurations = {'reliable, heli profile': ('h', None, 'reliable'),
                      'reliable, Fast DDS timing': ('f', timing_file, 'reliable'),
                      'best effort, heli profile': ('b', None, 'best_effort')}
    results = {name: [] for name in configurations}
    for run in range(1, args.runs + 1):
        for name, (letter, profile, reliability) in configurations.items():
            figures = fly(out / f'{letter}{run}', f'lt{letter}{run}', args, profile, reliability)
            results[name].append(figures)
            print(f'run {run}, {name}: {describe(figures)}', flush=True)
            time.sleep(2.0)
    print(f'{args.drop_percent} % dropped, {args.duration:g} s flights; tracked within {TRACK_BOUND_DEG} deg:')
    for name, flights in results.items():
        p99 = [f['latency_ms']['p99'] for f in flights if f is not None]
        spread = f'{min(p99):.1f}-{max(p99):.1f} ms' if p99 else 'none'
        print(f'  {name}: {sum(map(tracked, flights))} of {len(flights)}; latency p99 {spread}')
    print(f'flights in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
