"""CPU cost of the signatures of every stream against the loop's own CPU per control tick.

    ./heli bench signing [--duration 5] [--repeats 3]

1. sign + verify of one serialized ServoCommand (heli_runtime.signing: the writer's sign_encoded, the
   reader's check_data), CPU time per command, median of batches;
2. the one-process lockstep stack (heli_bringup.harness), CPU time of this process per control tick,
   with signing (the default: a key per run) and without (command_key_file ''), runs interleaved in
   this invocation so that both see the same machine load;
3. in the signed runs, the time spent inside the signer's and the verifier's calls (perf_counter around
   each call, kept by the controller and the plant; the process's only thread runs them, so that is its
   CPU time but for preemption): what signing costs in the loop, where the other nodes' work between two
   calls has evicted its code and data from the caches, a few times the cost of 1. measured alone.

Prints the ratios sign+verify / unsigned loop CPU per tick, alone and in the loop (the goal: under 5 %);
the same within each signed run, its signatures' time against the rest of its own CPU per tick (both from
one run: the load's drift between runs stays out); and the measured difference between the signed and the
unsigned runs (noisier: it includes the load's variation).
"""

import argparse
import os
import statistics
import sys
import time
from pathlib import Path


def _sign_verify(type_name, data, decode, key, n, batches):
    """CPU s of signing the serialized sample `data` (as its writer does) plus verifying the signed bytes
    with their decoded values (as its reader does, the decoding not counted): median of `batches`."""
    from heli_runtime.signing import Signer, Verifier
    signer = Signer(type_name, key)
    decode(data).link_id    # a sample of the type
    costs = []
    for _ in range(batches):
        started = time.process_time()
        signed = [signer.sign_encoded(data) for _ in range(n)]
        signing = time.process_time() - started
        values = [decode.fields(d)[1] for d in signed]
        verifier = Verifier(type_name, key)
        check = verifier.check_data
        started = time.process_time()
        for d, v in zip(signed, values):
            check(d, v)
        verifying = time.process_time() - started
        if verifier.accepted != n:
            raise RuntimeError(f'verification failed: {verifier.last_refusal}')
        costs.append((signing + verifying) / n)
    return statistics.median(costs)


def stream_costs(n=20000, batches=5):
    """{type: CPU s of sign + verify of one sample} for the state and the reference, serialized."""
    from heli_runtime.signing import LINK_IDS, REFERENCE_TYPE, STATE_TYPE
    from heli_runtime.wire import (
        StateSample,
        decode_reference,
        decode_state,
        encode_reference,
        encode_state,
        reference_bytes,
    )
    key = os.urandom(32)
    state = StateSample.blank('world')
    state.eta, state.eta_dot, state.tick = (0.1, 0.2, 0.3), (0.01, 0.02, 0.03), 12345
    state.link_id = LINK_IDS['true_state']
    reference = decode_reference(reference_bytes('', 10**9, [0.1] * 9))
    reference.link_id = LINK_IDS['reference']
    return {'AttitudeState': _sign_verify(STATE_TYPE, encode_state(state), decode_state, key, n, batches),
            'AttitudeReference': _sign_verify(REFERENCE_TYPE, encode_reference(reference), decode_reference, key, n,
                                              batches)}


def sign_verify_cost(n=20000, batches=5):
    """CPU s of sign + verify of one serialized ServoCommand."""
    from heli_runtime.signing import COMMAND_TYPE
    from heli_runtime.wire import CommandSample, decode_command, encode_command
    msg = CommandSample.blank('world', mode=0)
    msg.delta_lon, msg.delta_lat, msg.delta_ped, msg.measurement_tick = -0.31, -0.08, -2.4, 12345
    msg.link_id = 1
    return _sign_verify(COMMAND_TYPE, encode_command(msg), decode_command, os.urandom(32), n, batches)


def loop_cost(duration, signed, domain_id):
    """(CPU s of this process per control tick, s per tick inside sign() and check()) of one lockstep run;
    the second from the totals the controller and the plant keep of their signer's and verifier's calls."""
    from heli_bringup.harness import run_stack
    from heli_offline.scenario import load_scenario
    scenario = load_scenario('paper')
    started = time.process_time()
    traj = run_stack(scenario, duration=duration, domain_id=domain_id, command_key_file=None if signed else '')
    cpu = time.process_time() - started
    if not traj.meta['completed']:
        raise RuntimeError('the lockstep run did not complete')
    return cpu / len(traj.t), traj.meta['command_auth_s'] / len(traj.t)


# The nodes' totals of time inside the signer and the verifier, on their /diagnostics.
SIGNING_TOTALS = {'rise_controller': ('command signing time (s, total)', 'input verification time (s, total)'),
                  'plant_simulator': ('command verification time (s, total)', 'true state signing time (s, total)'),
                  'sensor_noise': ('true state verification time (s, total)', 'measurement signing time (s, total)'),
                  'reference_generator': ('reference signing time (s, total)',)}
LAUNCH = Path(__file__).resolve().parents[1] / 'ros2_ws/install/heli_bringup/lib/heli_bringup/heli_launch'


def separate_cost(duration, warmup, domain_id, rt_priority=0):
    """The stack as separate processes (heli_launch, real time, signed with a key of its own): (time inside
    sign() and check() a second, CPU of the four node processes a second), both over the same span after
    `warmup` s; the totals are read from the nodes' /diagnostics, the CPU from /proc at each report."""
    import signal
    import subprocess

    import psutil
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    argv = [str(LAUNCH)] + (['--rt-priority', str(rt_priority)] if rt_priority else [])
    launch = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('signing_cost_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    nodes = []
    marks = {name: [] for name in SIGNING_TOTALS}     # (monotonic s, node's total s, CPU s of all nodes)

    def cpu_s():
        return sum(sum(p.cpu_times()[:2]) for p in nodes)

    def on_diagnostics(msg):
        for status in msg.status:
            keys = SIGNING_TOTALS.get(status.name, ())
            values = {kv.key: kv.value for kv in status.values}
            if keys and all(k in values for k in keys) and nodes and time.monotonic() >= started + warmup:
                marks[status.name].append((time.monotonic(), sum(float(values[k]) for k in keys), cpu_s()))
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    started = time.monotonic()
    try:
        deadline = started + 60
        while len(nodes) < 4 and time.monotonic() < deadline:
            nodes = psutil.Process(launch.pid).children()
            executor.spin_once(timeout_sec=0.1)
        if len(nodes) < 4:
            raise RuntimeError(f'heli_launch started {len(nodes)} node processes within 60 s, expected 4')
        end = started + warmup + duration
        while time.monotonic() < end:
            if launch.poll() is not None:
                raise RuntimeError(f'heli_launch exited with status {launch.returncode} during the run')
            executor.spin_once(timeout_sec=0.1)
    finally:
        launch.send_signal(signal.SIGINT)
        try:
            launch.wait(timeout=20)
        except subprocess.TimeoutExpired:
            launch.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    inside = cpu = 0.0
    for name, rows in marks.items():
        if len(rows) < 3:
            raise RuntimeError(f'{name}: {len(rows)} /diagnostics reports with {SIGNING_TOTALS[name]!r} after the '
                               f'warm-up, expected 3 or more')
        (t0, total0, cpu0), (t1, total1, cpu1) = rows[0], rows[-1]
        inside += (total1 - total0) / (t1 - t0)
        cpu += (cpu1 - cpu0) / (t1 - t0) / len(marks)
    return inside, cpu


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration', type=float, default=5.0, help='simulated seconds per lockstep run')
    parser.add_argument('--repeats', type=int, default=3, help='signed/unsigned run pairs')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    parser.add_argument('--separate-duration', type=float, default=20.0,
                        help='seconds of the separate-process stack measured (after a 5 s warm-up); 0: skip it')
    parser.add_argument('--rt-priority', type=int, default=0,
                        help='SCHED_FIFO priority of the separate-process stack (heli_launch --rt-priority)')
    args = parser.parse_args(argv)
    per_command = sign_verify_cost()
    signed, unsigned, in_loop = [], [], []
    for _ in range(args.repeats):
        unsigned.append(loop_cost(args.duration, False, args.domain_id)[0])
        cost, inside = loop_cost(args.duration, True, args.domain_id)
        signed.append(cost)
        in_loop.append(inside)
    u, s, i = statistics.median(unsigned), statistics.median(signed), statistics.median(in_loop)
    print(f'sign + verify of one ServoCommand: {per_command * 1e6:.1f} us CPU (median of 5 batches)')
    streams = stream_costs()
    for name, cost in streams.items():
        print(f'sign + verify of one {name}: {cost * 1e6:.1f} us CPU (median of 5 batches)')
    # A control tick signs and verifies one sample of each stream: the command, the true and the measured
    # state, the reference.
    per_tick = per_command + 2 * streams['AttitudeState'] + streams['AttitudeReference']
    print(f'sign + verify of the four streams of one tick, alone: {per_tick * 1e6:.1f} us CPU')
    print(f'lockstep loop, unsigned: {u * 1e6:.0f} us CPU per control tick (median of {args.repeats}: '
          + ', '.join(f'{v * 1e6:.0f}' for v in unsigned) + ')')
    print(f'lockstep loop, signed:   {s * 1e6:.0f} us CPU per control tick (median of {args.repeats}: '
          + ', '.join(f'{v * 1e6:.0f}' for v in signed) + ')')
    print(f'sign + verify in the loop: {i * 1e6:.1f} us per control tick (median of {args.repeats}: '
          + ', '.join(f'{v * 1e6:.1f}' for v in in_loop) + ')')
    print(f'sign + verify / unsigned loop CPU per tick: {100 * per_tick / u:.2f} % alone, '
          f'{100 * i / u:.2f} % in the loop (goal < 5 %)')
    # Within each signed run: the signatures' time against the rest of that run's own CPU per tick, so the
    # load's drift between runs does not enter the ratio.
    added = [inside / (cost - inside) for cost, inside in zip(signed, in_loop)]
    print(f'sign + verify added to the rest of the same signed run\'s loop CPU: {100 * statistics.median(added):.2f} % '
          f'(median of {args.repeats}: ' + ', '.join(f'{100 * a:.2f}' for a in added) + '; goal < 5 %)')
    print(f'measured signed - unsigned: {100 * (s - u) / u:+.2f} % (includes the machine load\'s variation)')
    if args.separate_duration > 0:
        inside, cpu = separate_cost(args.separate_duration, 5.0, args.domain_id, args.rt_priority)
        print(f'separate processes (heli_launch, real time, {args.separate_duration:g} s): sign + verify '
              f'{1e3 * inside:.1f} ms a second against {1e3 * cpu:.0f} ms a second of the four nodes\' CPU: '
              f'{100 * inside / (cpu - inside):.2f} % added to the rest (goal < 5 %)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
