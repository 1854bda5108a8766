"""CPU cost of the servo-command signatures against the loop's own CPU per control tick.

    ./heli bench signing [--duration 5] [--repeats 3]

1. sign + verify of one ServoCommand (heli_common.signing), CPU time per command, median of batches;
2. the one-process lockstep stack (heli_bringup.harness), CPU time of this process per control tick,
   with signing (the default: a key per run) and without (command_key_file ''), runs interleaved in
   this invocation so that both see the same machine load;
3. in the signed runs, the time spent inside the signer's and the verifier's calls (perf_counter around
   each call; the process's only thread runs them, so that is its CPU time but for preemption): what
   signing costs in the loop, where the other nodes' work between two calls has evicted its code and data
   from the caches, a few times the cost of 1. measured alone.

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


def sign_verify_cost(n=20000, batches=5):
    from heli_common.signing import CommandSigner, CommandVerifier
    from heli_msgs.msg import ServoCommand
    key = os.urandom(32)
    signer, verifier = CommandSigner(key), CommandVerifier(key)
    msg = ServoCommand(delta_lon=-0.31, delta_lat=-0.08, delta_ped=-2.4, measurement_tick=12345,
                       mode=ServoCommand.MODE_ACTIVE)
    msg.header.frame_id = 'world'
    costs = []
    for _ in range(batches):
        started = time.process_time()
        for _ in range(n):
            signer.sign(msg)
            if verifier.check(msg) is not None:
                raise RuntimeError(f'verification failed: {verifier.last_refusal}')
        costs.append((time.process_time() - started) / n)
    return statistics.median(costs)


def loop_cost(duration, signed, domain_id):
    """(CPU s of this process per control tick, s per tick inside sign() and check()) of one lockstep run."""
    from heli_bringup.harness import run_stack
    from heli_bringup.scenario import load_scenario
    from heli_common.signing import CommandSigner, CommandVerifier
    scenario = load_scenario('paper')
    inside = [0]
    real = [(CommandSigner, 'sign', CommandSigner.sign), (CommandVerifier, 'check', CommandVerifier.check)]

    def timed(fn):
        def call(self, msg):
            started = time.perf_counter_ns()
            try:
                return fn(self, msg)
            finally:
                inside[0] += time.perf_counter_ns() - started
        return call
    for cls, name, fn in real:
        setattr(cls, name, timed(fn))
    try:
        started = time.process_time()
        traj = run_stack(scenario, duration=duration, domain_id=domain_id, command_key_file=None if signed else '')
        cpu = time.process_time() - started
    finally:
        for cls, name, fn in real:
            setattr(cls, name, fn)
    if not traj.meta['completed']:
        raise RuntimeError('the lockstep run did not complete')
    return cpu / len(traj.t), inside[0] * 1e-9 / len(traj.t)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration', type=float, default=5.0, help='simulated seconds per lockstep run')
    parser.add_argument('--repeats', type=int, default=3, help='signed/unsigned run pairs')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '0')))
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
    print(f'lockstep loop, unsigned: {u * 1e6:.0f} us CPU per control tick (median of {args.repeats}: '
          + ', '.join(f'{v * 1e6:.0f}' for v in unsigned) + ')')
    print(f'lockstep loop, signed:   {s * 1e6:.0f} us CPU per control tick (median of {args.repeats}: '
          + ', '.join(f'{v * 1e6:.0f}' for v in signed) + ')')
    print(f'sign + verify in the loop: {i * 1e6:.1f} us per control tick (median of {args.repeats}: '
          + ', '.join(f'{v * 1e6:.1f}' for v in in_loop) + ')')
    print(f'sign + verify / unsigned loop CPU per tick: {100 * per_command / u:.2f} % alone, '
          f'{100 * i / u:.2f} % in the loop (goal < 5 %)')
    # Within each signed run: the signatures' time against the rest of that run's own CPU per tick, so the
    # load's drift between runs does not enter the ratio.
    added = [inside / (cost - inside) for cost, inside in zip(signed, in_loop)]
    print(f'sign + verify added to the rest of the same signed run\'s loop CPU: {100 * statistics.median(added):.2f} % '
          f'(median of {args.repeats}: ' + ', '.join(f'{100 * a:.2f}' for a in added) + '; goal < 5 %)')
    print(f'measured signed - unsigned: {100 * (s - u) / u:+.2f} % (includes the machine load\'s variation)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
