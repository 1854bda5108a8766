#!/usr/bin/env python3
"""Real-time quality of the separate-process stack beside its floor, in one invocation (figures printed,
not asserted).

    ./heli bench realtime [--duration 60] [--scenario paper|PATH] [--rate HZ] [--rt-priority N] [--cpu-affinity CPUS]
                          [--lock-memory] [--gc-mode freeze] [--executor events|single]
                          [--only stack|floor] [--floor-transport serialized|typed] [--json PATH] [--png PATH]

1. The stack: heli_launch (the four nodes as separate processes, realtime) and a probe in a process of
   its own that subscribes to true_state, measured_state, reference and servo_command with the stack's
   QoS and records, per message, the receive time (steady clock) and the stamps.
2. The floor: bare rclpy processes with the same topology, message types, rates, QoS, executor and
   real-time settings, and no computation: a plant publishing true_state from a timer (and taking
   servo_command), a noise node forwarding it as measured_state, a reference publisher, a controller
   answering each measured_state with a ServoCommand stamped now that carries the measurement stamp.
   Its transport is the stack's by default: the streams travel serialized (heli_runtime.wire, raw
   subscriptions); `--floor-transport typed` passes rclpy's message objects instead. The same probe
   (typed subscriptions) records both phases. The floor's plant stamps each state with the time its timer call was
   due, as the stack's plant stamps each state with its grid time: the latency of both counts from the
   state's time, the timer's wake-up lateness included.

Per stream: the fraction of receive periods over 1.5x and 2x nominal and the largest gap; the servo
command's stamp minus its measurement stamp (p50/p99/max); CPU per node (psutil, % of one core over the
recorded window). Each phase has a DDS domain of its own; the load average is printed with the figures.
The same executable runs the floor nodes and the probe (`--role`).
"""

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STREAMS = ('true_state', 'measured_state', 'reference', 'servo_command')
FLOOR_ROLES = ('floor_noise', 'floor_reference', 'floor_controller', 'floor_plant')
STARTUP_TIMEOUT = 60.0


# ----- the ROS processes (floor nodes and probe) -----

def _ros_node(role, args):
    from rclpy.node import Node

    from heli_msgs.msg import AttitudeReference, AttitudeState, ServoCommand
    from heli_runtime import timeutil
    from heli_runtime.topics import PUBLISH_QOS, STREAM_QOS
    from heli_runtime.wire import (
        CommandSample,
        StateSample,
        decode_state,
        encode_command,
        encode_state,
        reference_bytes,
    )

    class Floor(Node):
        def __init__(self):
            super().__init__(role)
            for name, default in (('rt_priority', 0), ('cpu_affinity', ''), ('lock_memory', False),
                                  ('gc_mode', 'auto')):
                self.declare_parameter(name, default)
            period = 1.0 / args.rate
            now = lambda: self.get_clock().now().nanoseconds  # noqa: E731
            serialized = args.floor_transport == 'serialized'
            if role == 'floor_plant':
                pub = self.create_publisher(AttitudeState, 'true_state', PUBLISH_QOS)
                self.create_subscription(ServoCommand, 'servo_command', lambda m: None, STREAM_QOS, raw=serialized)
                tick = [0]
                state = StateSample.blank()

                def on_timer():
                    # The time this call was due: the next one's less a period (rcl keeps the timer's phase).
                    due = now() + (timer.time_until_next_call() or 0) - period_ns
                    if serialized:
                        timeutil.set_stamp(state.header.stamp, due)
                        state.tick = tick[0]
                        pub.publish(encode_state(state))
                    else:
                        msg = AttitudeState()
                        msg.header.stamp = timeutil.to_msg(due)
                        msg.tick = tick[0]
                        pub.publish(msg)
                    tick[0] += 1
                period_ns = timeutil.period_ns(args.rate)
                timer = self.create_timer(period, on_timer)
            elif role == 'floor_noise':
                pub = self.create_publisher(AttitudeState, 'measured_state', PUBLISH_QOS)
                self.create_subscription(AttitudeState, 'true_state', pub.publish, STREAM_QOS, raw=serialized)
            elif role == 'floor_reference':
                pub = self.create_publisher(AttitudeReference, 'reference', PUBLISH_QOS)

                def on_timer():
                    if serialized:
                        pub.publish(reference_bytes('', now(), (0.0,) * 9))
                    else:
                        msg = AttitudeReference()
                        msg.header.stamp = timeutil.to_msg(now())
                        pub.publish(msg)
                self.create_timer(period, on_timer)
            elif role == 'floor_controller':
                pub = self.create_publisher(ServoCommand, 'servo_command', PUBLISH_QOS)
                self.create_subscription(AttitudeReference, 'reference', lambda m: None, STREAM_QOS, raw=serialized)
                command = CommandSample.blank()

                def on_measurement(m):
                    if serialized:
                        m = decode_state(m)
                        timeutil.set_stamp(command.header.stamp, now())
                        command.measurement_stamp = m.header.stamp
                        command.measurement_tick = m.tick
                        pub.publish(encode_command(command))
                        return
                    cmd = ServoCommand()
                    cmd.header.stamp = timeutil.to_msg(now())
                    cmd.measurement_stamp = m.header.stamp
                    cmd.measurement_tick = m.tick
                    pub.publish(cmd)
                self.create_subscription(AttitudeState, 'measured_state', on_measurement, STREAM_QOS, raw=serialized)

    class Probe(Floor):
        """Records receive times (steady clock, ns) and stamps of every stream for `duration` seconds
        from the first servo command, then writes them to `out` and stops its process."""

        def __init__(self):
            super().__init__()
            self.rx = {s: [] for s in STREAMS}
            self.stamps = {s: [] for s in STREAMS}
            self.source = []
            self.t_end = None
            self.cpu_begin = None
            types = {'true_state': AttitudeState, 'measured_state': AttitudeState,
                     'reference': AttitudeReference, 'servo_command': ServoCommand}
            for stream in STREAMS:
                self.create_subscription(types[stream], stream, self._taker(stream), STREAM_QOS)

        def _taker(self, stream):
            rx, stamps, mono = self.rx[stream], self.stamps[stream], time.monotonic_ns

            def take(msg):
                t = mono()
                if self.t_end is None:
                    if stream != 'true_state' or msg.tick < 1:
                        # The stack is still starting: the plant holds its initial state (tick 0) until the
                        # controller answers it promptly (its start gate); the window starts once it integrates.
                        return
                    self.t_end = t + int((args.warmup + args.duration) * 1e9)
                    self.t_begin = t + int(args.warmup * 1e9)
                if stream == 'servo_command':
                    if self.cpu_begin is None and t >= self.t_begin:
                        self.cpu_begin = time.process_time()
                    if t >= self.t_end:
                        self.finish()
                    self.source.append(timeutil.from_msg(msg.measurement_stamp))
                rx.append(t)
                stamps.append(timeutil.from_msg(msg.header.stamp))
            return take

        def finish(self):
            if self.t_end == 0:
                return
            out = {}
            for s in STREAMS:
                rx, st = np.array(self.rx[s], dtype=np.int64), np.array(self.stamps[s], dtype=np.int64)
                keep = rx >= self.t_begin
                out[f'{s}_rx'], out[f'{s}_stamp'] = rx[keep], st[keep]
                if s == 'servo_command':
                    out['servo_command_source'] = np.array(self.source, dtype=np.int64)[keep]
            cpu = (time.process_time() - self.cpu_begin) / ((time.monotonic_ns() - self.t_begin) / 1e9)
            np.savez(args.out, window=np.array([self.t_begin, self.t_end]), probe_cpu=cpu, **out)
            self.t_end = 0
            os.kill(os.getpid(), signal.SIGINT)

    cls = Probe if role == 'probe' else Floor
    from heli_runtime.node_main import run_node
    return run_node(cls, role, args=None)


# ----- the benchmark -----

def _claim_domain():
    from heli_testing.domains import claim_domain
    return claim_domain()


def _rt_args(args):
    out = []
    if args.rt_priority:
        out += ['--rt-priority', str(args.rt_priority)]
    if args.cpu_affinity:
        out += ['--cpu-affinity', args.cpu_affinity]
    if args.lock_memory:
        out += ['--lock-memory']
    if args.gc_mode != 'auto':
        out += ['--gc-mode', args.gc_mode]
    return out


def _ros_params(args):
    return ['--ros-args', '-p', f'rt_priority:={args.rt_priority}', '-p', f"cpu_affinity:='{args.cpu_affinity}'",
            '-p', f'lock_memory:={str(args.lock_memory).lower()}', '-p', f'gc_mode:={args.gc_mode}']


def _cpu_seconds(procs):
    import psutil
    out = {}
    for name, proc in procs.items():
        try:
            t = psutil.Process(proc).cpu_times()
            out[name] = t.user + t.system
        except psutil.Error:
            out[name] = float('nan')
    return out


class PlantCrashed(RuntimeError):
    pass


def run_phase_retrying(phase, args, tmp, attempts=3):
    """run_phase again when the plant crashed (on this loaded machine the separate-process stack can
    diverge during its start-up; the figures of a crashed run say nothing of the steady rates)."""
    for attempt in range(1, attempts + 1):
        try:
            return run_phase(phase, args, tmp)
        except PlantCrashed as exc:
            print(f'{exc}; attempt {attempt} of {attempts}', file=sys.stderr)
    raise RuntimeError(f'{phase}: the plant crashed in each of {attempts} attempts')


def run_phase(phase, args, tmp):
    """Start the phase's processes and the probe in a domain of its own; {'streams', 'latency', 'cpu'}."""
    import psutil
    domain, lock = _claim_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    if args.executor:
        env['HELI_EXECUTOR'] = args.executor
    out = Path(tmp) / f'{phase}.npz'
    out.unlink(missing_ok=True)
    shutil.rmtree(Path(tmp) / 'nodes', ignore_errors=True)
    me = [sys.executable, str(Path(__file__).resolve())]
    common = ['--rate', str(args.rate), '--duration', str(args.duration), '--warmup', str(args.warmup),
              '--floor-transport', args.floor_transport]
    children, probe, nodes = [], None, []
    log = open(Path(tmp) / f'{phase}.log', 'w')
    try:
        # The probe first: its discovery by the publishers is over before the stack flies (a reader
        # joining at the start of a run stalled the stack's streams for over 0.25 s here).
        probe = subprocess.Popen(me + ['--role', 'probe', '--out', str(out), *common, *_ros_params(args)], env=env,
                                 stdout=log, stderr=subprocess.STDOUT)
        time.sleep(args.probe_lead)
        if phase == 'stack':
            launcher = subprocess.Popen(
                [str(ROOT / 'ros2_ws/install/heli_bringup/lib/heli_bringup/heli_launch'), args.scenario,
                 *_rt_args(args), '--log-dir', str(Path(tmp) / 'nodes')]
                + (['--executor', args.executor] if args.executor else []),
                env=env, stdout=log, stderr=subprocess.STDOUT)
            children.append(launcher)
        else:
            for role in FLOOR_ROLES:
                children.append(subprocess.Popen(me + ['--role', role, *common, *_ros_params(args)], env=env,
                                                 stdout=log, stderr=subprocess.STDOUT))
        # The node processes: the launcher's children, or the floor processes themselves.
        deadline = time.monotonic() + 30
        while phase == 'stack' and time.monotonic() < deadline and len(psutil.Process(launcher.pid).children()) < 4:
            time.sleep(0.1)
        if phase == 'stack':
            pids = {next((a for a in p.cmdline() if '/lib/heli_' in a), p.cmdline()[0]).rsplit('/', 1)[-1]: p.pid
                    for p in psutil.Process(launcher.pid).children()}
        else:
            pids = {role: c.pid for role, c in zip(FLOOR_ROLES, children)}
        nodes = [psutil.Process(pid) for pid in pids.values()]
        cpu0, t0 = _cpu_seconds(pids), time.monotonic()
        try:
            probe.wait(timeout=STARTUP_TIMEOUT + args.warmup + args.duration)
        except subprocess.TimeoutExpired:
            raise PlantCrashed(f'{phase}: no integrated state (tick 1) reached the probe within '
                               f'{STARTUP_TIMEOUT + args.warmup + args.duration:.0f} s') from None
        elapsed = time.monotonic() - t0
        cpu1 = _cpu_seconds(pids)
        load = os.getloadavg()
    finally:
        for c in children + [probe] if probe is not None else children:
            if c.poll() is None:
                c.send_signal(signal.SIGINT)
        for c in children:
            try:
                c.wait(timeout=10)
            except subprocess.TimeoutExpired:
                c.kill()
        # A node whose clean-up hangs ignores SIGINT and SIGTERM by then (heli_runtime.node_main); killed
        # with its launcher, it would be left spinning as an orphan (seen here: a plant, 25 minutes).
        for proc in psutil.wait_procs(nodes, timeout=5)[1]:
            try:
                proc.kill()
            except psutil.Error:
                pass
        log.close()
        lock.close()
    if not out.exists():
        raise RuntimeError(f'{phase}: the probe recorded nothing (log: {Path(tmp) / (phase + ".log")})')
    data = np.load(out)
    logs = Path(tmp) / 'nodes'
    crashed = [line[line.index('crash at'):] for f in sorted(logs.glob('*.log')) for line in f.read_text().splitlines()
               if 'crash at' in line] if logs.exists() else []
    if crashed:
        raise PlantCrashed(f'{phase}: the plant crashed during the run: {crashed[0][:150]}')
    cpu = {n: (cpu1[n] - cpu0[n]) / elapsed * 100 for n in pids}
    cpu['probe'] = float(data['probe_cpu']) * 100
    return analyse(data, args.rate, cpu, load)


def analyse(data, rate, cpu, load):
    from heli_testing.rt_stats import latency_stats, period_stats
    streams = {s: period_stats(data[f'{s}_rx'], 1.0 / rate) for s in STREAMS}
    lat = latency_stats(data['servo_command_stamp'], data['servo_command_source'])
    return {'streams': streams, 'latency': lat, 'cpu_percent': cpu, 'load_average': list(load),
            'gaps_ms': {s: (np.diff(data[f'{s}_rx']) / 1e6).tolist() for s in STREAMS},
            'latency_ms': ((data['servo_command_stamp'] - data['servo_command_source']) / 1e6).tolist()}


def report(results, args):
    print(f'real time, {args.rate:g} Hz, {args.duration:g} s per phase; settings: '
          f'{" ".join(_rt_args(args)) or "none"} executor {args.executor or os.environ.get("HELI_EXECUTOR", "events")}')
    phases = list(results)
    print(f'{"stream":<16}' + ''.join(f'{p + " >1.5x":>13}{p + " >2x":>12}{p + " max":>12}' for p in phases))
    for s in STREAMS:
        row = f'{s:<16}'
        for p in phases:
            st = results[p]['streams'][s]
            row += f'{st["over_1_5x"] * 100:>12.2f}%{st["over_2x"] * 100:>11.2f}%{st["max_gap_ms"]:>9.1f} ms'
        print(row)
    for p in phases:
        lat = results[p]['latency']
        print(f'{p}: state->command latency p50 {lat["p50_ms"]:.3f} ms  p99 {lat["p99_ms"]:.3f} ms  '
              f'max {lat["max_ms"]:.2f} ms  (n={lat["count"]}); load average {results[p]["load_average"][0]:.1f}')
        print(f'{p}: CPU % of one core: ' + ', '.join(f'{n} {c:.0f}' for n, c in results[p]['cpu_percent'].items()))
    if len(phases) == 2:
        a, b = (results[p] for p in phases)
        print('stack / floor: latency p99 '
              f'{a["latency"]["p99_ms"] / b["latency"]["p99_ms"]:.2f}x; periods >2x ' + ', '.join(
                  f'{s} {a["streams"][s]["over_2x"] * 100:.2f}% vs {b["streams"][s]["over_2x"] * 100:.2f}%'
                  for s in STREAMS))


def plot(results, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for phase, r in results.items():
        for s in ('measured_state', 'servo_command'):
            axes[0].hist(r['gaps_ms'][s], bins=np.linspace(0, 20, 201), histtype='step', log=True,
                         label=f'{phase} {s}')
        axes[1].hist(r['latency_ms'], bins=np.linspace(0, 10, 201), histtype='step', log=True, label=phase)
    axes[0].set(xlabel='receive period, ms', ylabel='count', title='periods at the probe')
    axes[1].set(xlabel='servo_command stamp - measurement stamp, ms', title='state -> command latency')
    for ax in axes:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli bench realtime', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--role', choices=('probe',) + FLOOR_ROLES, help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    parser.add_argument('--duration', type=float, default=60.0, help='recorded seconds per phase (default 60)')
    parser.add_argument('--warmup', type=float, default=2.0, help='seconds after the first command not recorded')
    parser.add_argument('--probe-lead', type=float, default=4.0,
                        help='seconds between the probe\'s start and the nodes\' (default %(default)s)')
    parser.add_argument('--scenario', default='paper', help='the stack\'s scenario, name or YAML path (default paper)')
    parser.add_argument('--rate', type=float,
                        help='the floor\'s rate, Hz (default: the scenario\'s control_rate, the stack\'s rate)')
    parser.add_argument('--rt-priority', type=int, default=0)
    parser.add_argument('--cpu-affinity', default='')
    parser.add_argument('--lock-memory', action='store_true')
    parser.add_argument('--gc-mode', choices=('auto', 'freeze'), default='auto')
    parser.add_argument('--executor', choices=('events', 'single'))
    parser.add_argument('--only', choices=('stack', 'floor'))
    parser.add_argument('--floor-transport', choices=('serialized', 'typed'), default='serialized',
                        help="the floor's transport: serialized, the stack's (bytes, raw subscriptions; the "
                        "default), or typed (rclpy's message objects)")
    parser.add_argument('--json', help='write the figures (without the raw samples) to this file')
    parser.add_argument('--png', default='out/bench_realtime.png', help='the histograms (default %(default)s)')
    args, ros_args = parser.parse_known_args(argv)
    if args.role:
        sys.argv = [sys.argv[0]] + ros_args
        return _ros_node(args.role, args)
    sys.path.insert(0, str(ROOT / 'ros2_ws/src/heli_bringup'))
    if args.rate is None:
        from heli_offline.scenario import load_scenario
        args.rate = load_scenario(args.scenario).control_rate
    phases = [args.only] if args.only else ['stack', 'floor']
    with tempfile.TemporaryDirectory(prefix='bench_realtime_') as tmp:
        results = {p: run_phase_retrying(p, args, tmp) for p in phases}
    report(results, args)
    Path(args.png).parent.mkdir(parents=True, exist_ok=True)
    plot(results, args.png)
    print(f'histograms: {args.png}')
    if args.json:
        slim = {p: {k: v for k, v in r.items() if k not in ('gaps_ms', 'latency_ms')} for p, r in results.items()}
        Path(args.json).write_text(json.dumps({'settings': vars(args), 'results': slim}, indent=1))
        print(f'figures: {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
