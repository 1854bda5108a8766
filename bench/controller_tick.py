"""Cost of the rise_controller node's lockstep step path per tick, without DDS traffic.

Calls the node's raw measurement and reference callbacks directly (serialized samples) for N ticks
(publishers without subscribers), so the figure is the node's own work per tick: checks, pairing, the law, the messages.

    ./heli bench controller_tick [--ticks 5000] [--baseline REV]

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

from baseline import SRC, export_sources, package_path, with_path


def measure_here(ticks, domain):
    """Run in a child process (`--measure`): the step path's cost per tick, in us, of the code on PYTHONPATH.
    The node's raw subscription callbacks are fed serialized samples, as DDS hands them over."""
    import time

    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from heli_control.rise_controller_node import RiseControllerNode
    from heli_msgs.msg import AttitudeReference, AttitudeState
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = RiseControllerNode(context=ctx, parameter_overrides=[Parameter('timing_mode', value='lockstep'),
                                                         Parameter('command_auth', value='off')])
    samples = []
    for k in range(1, ticks + 1):
        stamp = Time(sec=k * 2_000_000 // 1_000_000_000, nanosec=k * 2_000_000 % 1_000_000_000)
        m = AttitudeState(tick=k, eta=[0.001, -0.002, 0.003], eta_dot=[0.0, 0.0, 0.0])
        m.header.stamp = stamp
        r = AttitudeReference(eta_r=[0.0, 0.0, 0.0], eta_r_dot=[0.0, 0.0, 0.0], eta_r_ddot=[0.0, 0.0, 0.0])
        r.header.stamp = stamp
        samples.append((serialize_message(m), serialize_message(r)))
    start = time.perf_counter()
    for m, r in samples:
        node.on_reference_data(r)
        node.on_measurement_data(m)
    elapsed = time.perf_counter() - start
    steps = getattr(node, 'loop', node).ticks
    assert steps == ticks, (steps, ticks)
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    return elapsed / ticks * 1e6


def measure(pythonpath, ticks):
    env = with_path(pythonpath)
    out = subprocess.run([sys.executable, __file__, '--measure', str(ticks), str(200 + os.getpid() % 30)], env=env,
                         check=True, capture_output=True, text=True).stdout
    return float(out.strip().splitlines()[-1])


def main():
    if len(sys.argv) == 4 and sys.argv[1] == '--measure':
        print(measure_here(int(sys.argv[2]), int(sys.argv[3])))
        return 0
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--ticks', type=int, default=5000)
    parser.add_argument('--baseline', help='git revision to compare against')
    opts = parser.parse_args()
    here = package_path(SRC)
    if not opts.baseline:
        print(f'controller lockstep step path: {measure(here, opts.ticks):.1f} us per tick')
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        there = package_path(export_sources(opts.baseline, tmp))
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
