"""Cost of the rise_controller node's lockstep step path per tick, without DDS traffic.

Calls the node's measurement and reference callbacks directly for N ticks (publishers without
subscribers), so the figure is the node's own work per tick: checks, pairing, the law, the messages.

    python scripts/bench_controller_tick.py [--ticks 5000] [--baseline REV]

--baseline REV also measures the controller and heli_runtime of git revision REV (exported to a temporary
folder), alternating with the working tree over three rounds in this one invocation, and prints the
ratio of the medians: on a shared machine only such a ratio is meaningful.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / 'ros2_ws' / 'src'

MEASURE = r'''
import sys, time
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from heli_runtime import timeutil
from heli_control.rise_controller_node import RiseControllerNode
from heli_msgs.msg import AttitudeReference, AttitudeState
ticks = int(sys.argv[1])
ctx = Context()
rclpy.init(context=ctx, domain_id=int(sys.argv[2]))
node = RiseControllerNode(context=ctx, parameter_overrides=[Parameter('timing_mode', value='lockstep')])
on_meas = getattr(node, '_on_lockstep_measurement', None) or node._on_measurement
on_ref = getattr(node, '_on_lockstep_reference', None) or node._on_reference
msgs = []
for k in range(1, ticks + 1):
    m = AttitudeState(tick=k, eta=[0.001, -0.002, 0.003], eta_dot=[0.0, 0.0, 0.0])
    m.header.stamp = timeutil.to_msg(k * 2_000_000)
    r = AttitudeReference(eta_r=[0.0, 0.0, 0.0], eta_r_dot=[0.0, 0.0, 0.0], eta_r_ddot=[0.0, 0.0, 0.0])
    r.header.stamp = m.header.stamp
    msgs.append((m, r))
start = time.perf_counter()
for m, r in msgs:
    on_ref(r)
    on_meas(m)
elapsed = time.perf_counter() - start
assert node.ticks == ticks, (node.ticks, ticks)
print(elapsed / ticks * 1e6)
node.destroy_node()
rclpy.try_shutdown(context=ctx)
'''


def package_path(src):
    """PYTHONPATH of every package folder under `src` (the layout of any revision of the workspace)."""
    return os.pathsep.join(str(d) for d in sorted(src.iterdir()) if (d / 'package.xml').exists())


def measure(pythonpath, ticks):
    env = dict(os.environ)
    env['PYTHONPATH'] = pythonpath + os.pathsep + env.get('PYTHONPATH', '')
    out = subprocess.run([sys.executable, '-c', MEASURE, str(ticks), str(200 + os.getpid() % 30)], env=env,
                         check=True, capture_output=True, text=True).stdout
    return float(out.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--ticks', type=int, default=5000)
    parser.add_argument('--baseline', help='git revision to compare against')
    opts = parser.parse_args()
    here = package_path(SRC)
    if not opts.baseline:
        print(f'controller lockstep step path: {measure(here, opts.ticks):.1f} us per tick')
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(['git', '-C', str(ROOT), 'archive', opts.baseline, 'ros2_ws/src'], check=True,
                                 capture_output=True).stdout
        subprocess.run(['tar', '-x', '-C', tmp], input=archive, check=True)
        base_src = Path(tmp) / 'ros2_ws' / 'src'
        there = package_path(base_src)
        rounds = {'working tree': [], opts.baseline: []}
        for _ in range(3):
            rounds['working tree'].append(measure(here, opts.ticks))
            rounds[opts.baseline].append(measure(there, opts.ticks))
    for name, values in rounds.items():
        print(f'{name}: ' + ', '.join(f'{v:.1f}' for v in values) + ' us per tick')
    ratio = statistics.median(rounds['working tree']) / statistics.median(rounds[opts.baseline])
    print(f'ratio working tree / {opts.baseline} (medians): {ratio:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
