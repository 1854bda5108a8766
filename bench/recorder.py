"""Recorder headroom: how many messages per second heli_record takes with zero drops, against the
stack's default rate.

A publisher (this process) sends the stack's own message mix (true_state, measured_state, reference,
servo_command, rise_state, /clock: real payloads, the stack's QoS) at rising total rates, each
burst into a fresh heli_record process (its own DDS domain, localhost discovery); the bag's counts are
compared with the published ones. The highest rate without a drop, minus the stack's rate at 500 Hz,
is the headroom. With --lockstep S, also times an S-second one-process lockstep run with and without
the in-process recorder (the cost of recording for heli_run).

    ./heli bench recorder [--seconds 3] [--rates 2000 4000 ...] [--lockstep 20]
"""

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Messages per control tick of the running stack (what a bag of it holds): /clock, true_state,
# measured_state, reference, servo_command, rise_state.
PER_TICK = ('/clock', 'true_state', 'measured_state', 'reference', 'servo_command', 'rise_state')
CONTROL_RATE = 500.0


def payloads():
    """(topic, message class, CDR bytes) of one tick, from real messages."""
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from heli_msgs.msg import AttitudeReference, AttitudeState, RiseControllerState, ServoCommand
    from heli_runtime import timeutil
    stamp = timeutil.to_msg(123_456_000)
    state = AttitudeState(eta=[0.1, 0.2, 0.3], eta_dot=[0.01, 0.02, 0.03], tick=61728)
    state.header.stamp, state.header.frame_id = stamp, 'world'
    ref = AttitudeReference(eta_r=[0.1, 0.2, 0.3], eta_r_dot=[0.0, 0.1, 0.2], eta_r_ddot=[0.0, 0.0, 0.1])
    ref.header.stamp = stamp
    cmd = ServoCommand(delta_lon=0.1, delta_lat=-0.2, delta_ped=0.3, measurement_stamp=stamp, measurement_tick=61728)
    cmd.header.stamp, cmd.header.frame_id = stamp, 'world'
    rise = RiseControllerState(tick=61728, e1=[0.1] * 3, e2=[0.2] * 3, e2_initial=[0.3] * 3,
                               integral_e2=[0.4] * 3, pi=[0.5] * 3, d=[1.0, -1.0, -1.0], k=[2.8, 1.3, 4.75],
                               beta=[3.6, 1.5, 4.2], alpha=[1.0] * 3, delta=[0.1, -0.2, 0.3])
    rise.header.stamp, rise.header.frame_id = stamp, 'world'
    msgs = {'/clock': Clock(clock=stamp), 'true_state': state, 'measured_state': state, 'reference': ref,
            'servo_command': cmd, 'rise_state': rise}
    return [(t, type(msgs[t]), serialize_message(msgs[t])) for t in PER_TICK]


def exe(name):
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix('heli_bags')) / 'lib' / 'heli_bags' / name)


def burst(rate, seconds, domain, workdir):
    """One burst at `rate` msg/s into a fresh recorder; returns (published, recorded, actual rate)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    import heli_bags as bag_io
    from heli_runtime.topics import CLOCK_QOS, STREAM_QOS
    bag = Path(workdir) / f'bag_{rate}'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    rec = subprocess.Popen([exe('heli_record'), '-o', str(bag)], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        node = Node('bench_publisher', context=ctx)
        tick = payloads()
        pubs = {}
        for topic, cls, _ in tick:
            if topic not in pubs:
                pubs[topic] = node.create_publisher(cls, topic, CLOCK_QOS if topic == '/clock' else STREAM_QOS)
        deadline = time.monotonic() + 30
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            if time.monotonic() > deadline or rec.poll() is not None:
                raise RuntimeError('heli_record did not subscribe within 30 s')
            time.sleep(0.05)
        time.sleep(0.5)
        sequence = [(pubs[t], data) for t, _, data in tick]
        n_total = int(rate * seconds)
        published = 0
        start = time.perf_counter()
        while published < n_total:
            due = start + published / rate
            now = time.perf_counter()
            if now < due:
                time.sleep(min(due - now, 0.001))
                continue
            pub, data = sequence[published % len(sequence)]
            pub.publish(data)
            published += 1
        elapsed = time.perf_counter() - start
        time.sleep(1.0)
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
        rclpy.try_shutdown(context=ctx)
    with bag_io.open_bag(bag) as opened:
        recorded = opened.message_count
    shutil.rmtree(bag, ignore_errors=True)
    return published, recorded, published / elapsed


def lockstep_cost(seconds, domain, workdir):
    from heli_bags.recorder import BagRecording
    from heli_bringup.harness import run_stack
    from heli_offline.scenario import load_scenario
    scenario = load_scenario('paper', {'duration': seconds})
    out = {}
    for label in ('without recording', 'with recording', 'without recording ', 'with recording '):
        recording = BagRecording(Path(workdir) / f'lockstep_{len(out)}', scenario, 'lockstep') \
            if label.strip() == 'with recording' else None
        traj = run_stack(scenario, domain_id=domain, extra_nodes=recording.extra_nodes() if recording else ())
        if recording:
            recording.close()
        out.setdefault(label.strip(), []).append(traj.meta['wall_time_s'])
    return {k: min(v) for k, v in out.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli bench recorder', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seconds', type=float, default=3.0, help='length of each burst, s')
    parser.add_argument('--rates', type=float, nargs='+',
                        default=[3000, 5000, 7000, 9000, 11000, 13000, 16000, 20000, 25000, 32000],
                        help='total publish rates to try, msg/s')
    parser.add_argument('--domain-id', type=int, default=180 + os.getpid() % 40)
    parser.add_argument('--lockstep', type=float, default=0.0,
                        help='also time a lockstep run of this many simulated seconds with and without recording')
    args = parser.parse_args(argv)
    default_rate = CONTROL_RATE * len(PER_TICK)
    print(f'stack default: {len(PER_TICK)} messages per tick at {CONTROL_RATE:g} Hz = {default_rate:g} msg/s '
          '(plus /diagnostics and /parameter_events, a few per second)')
    best = None
    with tempfile.TemporaryDirectory(prefix='bench_recorder_') as workdir:
        for rate in args.rates:
            published, recorded, actual = burst(rate, args.seconds, args.domain_id, workdir)
            drops = published - recorded
            print(f'  {actual:8.0f} msg/s for {args.seconds:g} s: published {published}, recorded {recorded}, '
                  f'dropped {drops}', flush=True)
            if drops > 0:
                break
            best = actual
            if actual < 0.9 * rate:
                print('  (the publisher cannot go faster in Python: the recorder took all of it)')
                break
        if best is None:
            print('headroom: none: the recorder dropped messages at the lowest rate tried')
        else:
            print(f'headroom: {best - default_rate:.0f} msg/s above the default {default_rate:g} msg/s '
                  f'({best / default_rate:.1f}x; zero drops up to {best:.0f} msg/s, a lower bound)')
        if args.lockstep > 0:
            times = lockstep_cost(args.lockstep, args.domain_id, workdir)
            a, b = times['without recording'], times['with recording']
            print(f'lockstep run of {args.lockstep:g} s simulated, one process: {a:.2f} s wall without recording, '
                  f'{b:.2f} s with (x{b / a:.2f}; best of 2)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
