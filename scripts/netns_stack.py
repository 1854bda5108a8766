#!/usr/bin/env python3
"""The stack across simulated hosts: plant, noise, reference, controller and recorder each in its own
network namespace, joined by veth pairs to a bridge, talking real DDS over the kernel's UDP/IP.

    sudo: source scripts/env.sh; python scripts/netns_stack.py [--duration 10] [--discovery subnet|static]
                                                              [--same-host] [--out DIR]
                                                              [--stream-reliability best_effort]
                                                              [--rt-priority N] [--drop-percent P]

What it makes (names carry this process's id or --tag, so two runs do not collide):
- a namespace `h<pid>sw` holding the bridge `br0` (the "switch"; nothing of it is in the host's namespace),
- one namespace per node, `h<pid>plant`, `h<pid>noise`, `h<pid>ref`, `h<pid>ctrl`, `h<pid>rec`, each
  with one veth pair to the bridge and an address of the private subnet 10.213.0.0/24 (.1 to .5) on its
  end, and a multicast route on it (DDS discovery multicasts to 239.255.0.1);
- DDS configured as across hosts: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (or, with --discovery static,
  ROS_STATIC_PEERS with the five addresses), and Fast DDS restricted to UDPv4
  (FASTDDS_BUILTIN_TRANSPORTS=UDPv4): the namespaces share /dev/shm, so the default shared-memory
  transport would otherwise bypass the network.

The four nodes run in realtime mode with the scenario's parameters (heli_bringup.stack_parameters), the
recorder writes a bag; the processes are heli_launch's process group (heli_bringup.launcher.ProcessGroup,
each command behind `ip netns exec NAME`); after --duration wall seconds every process gets SIGINT (then
SIGTERM, SIGKILL) and every namespace is deleted (with its veths and bridge), on a normal exit, on an
error, on Ctrl-C and on SIGTERM alike. The figures are then read from the bag: the rate of every stream
at the recorder, the latency from a measurement's stamp to the stamp of the servo command computed from
it (p50, p99; all namespaces share one kernel clock), and RMS |e1| per axis of the true state against the reference,
from skip_s (0.5 s) after the plant's first integrated tick: the plant holds its initial state until the
controller answers it promptly (heli_sim.closed_loop.StartGate), while the reference already moves. The
run's --duration starts when the plant logs that its integration started. Beside the figures,
`starved` names what shows that the host starved the processes during the run (run-queue wait of their
main threads, CPU steal: heli_testing.host_starvation), empty when nothing did.
--same-host runs the same processes without namespaces (loopback, default transports) for comparison.
Exit status: 0 if every stream arrived and the loop tracked (RMS |e1| over the second half < 1 deg per
axis), 1 otherwise,
2 if the namespaces cannot be made here (the reason is printed).
"""

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

SUBNET = '10.213.0'
ROLES = ('plant', 'noise', 'ref', 'ctrl', 'rec')
STREAMS = ('true_state', 'measured_state', 'reference', 'servo_command', 'rise_state')   # heli_runtime.topics
TRACK_LIMIT_DEG = 1.0


def sh(*argv):
    """Run a command; its stderr in the error if it fails."""
    done = subprocess.run(argv, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f'{" ".join(argv)}: {done.stderr.strip() or done.returncode}')
    return done.stdout


class Namespaces:
    """The switch namespace and one namespace per role (`roles`, each with the address `subnet`.i, i from 1
    in their order); delete() removes whatever was made."""

    def __init__(self, tag, roles=ROLES, subnet=SUBNET):
        self.tag = tag
        self.roles = tuple(roles)
        self.subnet = subnet
        self.made = []

    def address(self, role):
        return f'{self.subnet}.{self.roles.index(role) + 1}'

    def name(self, role):
        return f'h{self.tag}{role}'

    def add(self, role):
        sh('ip', 'netns', 'add', self.name(role))
        self.made.append(self.name(role))

    def run(self, role, *argv):
        return sh('ip', 'netns', 'exec', self.name(role), *argv)

    def drop_udp(self, percent):
        """nftables in every node's namespace: drop each received UDP datagram with probability
        percent/100 (DDS data, heartbeats and discovery alike). The rules go with the namespaces."""
        for role in self.roles:
            self.run(role, 'nft', 'add', 'table', 'inet', 'helidrop')
            self.run(role, 'nft', 'add', 'chain', 'inet', 'helidrop', 'in',
                     '{ type filter hook input priority 0 ; policy accept ; }')
            self.run(role, 'nft', 'add', 'rule', 'inet', 'helidrop', 'in', 'meta', 'l4proto', 'udp',
                     'numgen', 'random', 'mod', '100', '<', str(int(percent)), 'drop')

    def build(self):
        self.add('sw')
        self.run('sw', 'ip', 'link', 'add', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
        self.run('sw', 'ip', 'link', 'set', 'br0', 'up')
        for i, role in enumerate(self.roles, start=1):
            self.add(role)
            inner, outer = f'h{self.tag}v{i}', f'h{self.tag}s{i}'
            # Both ends are created inside the node's namespace, then one is moved to the switch.
            self.run(role, 'ip', 'link', 'add', inner, 'type', 'veth', 'peer', 'name', outer)
            self.run(role, 'ip', 'link', 'set', outer, 'netns', self.name('sw'))
            self.run('sw', 'ip', 'link', 'set', outer, 'master', 'br0', 'up')
            self.run(role, 'ip', 'addr', 'add', f'{self.subnet}.{i}/24', 'dev', inner)
            self.run(role, 'ip', 'link', 'set', inner, 'up')
            self.run(role, 'ip', 'link', 'set', 'lo', 'up')
            self.run(role, 'ip', 'route', 'add', '224.0.0.0/4', 'dev', inner)

    def delete(self):
        for ns in reversed(self.made):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)
        self.made.clear()


def namespaces_unavailable():
    """The reason network namespaces cannot be made here, or None."""
    probe = f'hprobe{os.getpid()}'
    done = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if done.returncode != 0:
        return f'ip netns add failed: {done.stderr.strip() or done.returncode}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True)
    return None


# The role (namespace and log name) of each node of heli_bringup.launcher.EXECUTABLES.
ROLE_OF_NODE = {'sensor_noise': 'noise', 'reference_generator': 'ref', 'rise_controller': 'ctrl',
                'plant_simulator': 'plant'}


def node_commands(parameter_file, bag_dir, timing='realtime', stream_reliability='reliable'):
    """(role, argv) of the five processes: the recorder, then the four nodes in heli_launch's order, the
    plant last (it holds its state until commanded)."""
    from heli_bringup.launcher import EXECUTABLES, executable_path
    params = ['--ros-args', '--params-file', str(parameter_file)]
    return [
        ('rec', [str(executable_path('heli_bags', 'heli_record')), '--ros-args', '-p', f'output:={bag_dir}',
                 '-p', f'stream_reliability:={stream_reliability}',
                 '-p', f'timing:={timing}', '-p', 'stamp_source:=' + ('clock' if timing == 'lockstep' else 'system')]),
        *[(ROLE_OF_NODE[name], [str(executable_path(package, executable)), *params])
          for package, executable, name in EXECUTABLES],
    ]


def dds_environment(discovery, domain_id, across):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('ROS_STATIC_PEERS', None)
    if across:
        env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
        if discovery == 'static':
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'   # OFF would ignore the static peers too
            env['ROS_STATIC_PEERS'] = ';'.join(f'{SUBNET}.{i}' for i in range(1, len(ROLES) + 1))
        else:
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    return env


class StopSignals:
    """The script's SIGINT / SIGTERM handler: SystemExit(128 + signal), which unwinds through run()'s finally
    (processes and namespaces go). Inside `deferred()` the exit waits for the block's end: a signal that came
    while subprocess.Popen was starting a child would otherwise lose the Popen object, and with it the
    child, which then ran on, orphaned, after the namespaces were gone."""

    def __init__(self):
        self._deferring = False
        self._pending = None

    def __call__(self, signum, _frame):
        if self._deferring:
            self._pending = signum
            return
        raise SystemExit(128 + signum)

    @contextlib.contextmanager
    def deferred(self):
        self._deferring = True
        try:
            yield
        finally:
            self._deferring = False
            if self._pending is not None:
                signum, self._pending = self._pending, None
                raise SystemExit(128 + signum)


STOP_SIGNALS = StopSignals()


def percentile(values, q):
    return float(np.percentile(values, q)) if len(values) else float('nan')


def figures(bag_dir, skip_s=0.5):
    """Rates, latency and tracking from the recorded bag, from skip_s after the first true state the plant
    integrated (tick 1; before it the plant holds its initial state)."""
    from heli_bags.reader import open_bag
    from heli_bags.stack import read_stack_messages, stamp_ns
    from heli_offline.metrics import AXES
    bag = open_bag(bag_dir, recover=True)
    times = {}
    for topic, t, _ in bag.messages():
        times.setdefault(topic.rsplit('/', 1)[-1], []).append(t)
    if not times.get('servo_command'):
        raise RuntimeError(f'{bag_dir}: no servo command reached the recorder')
    msgs = read_stack_messages(bag)
    integrated = [stamp_ns(s.header.stamp) for s in msgs['true_state'] if s.tick >= 1]
    if not integrated:
        raise RuntimeError(f'{bag_dir}: the plant never integrated (it held its initial state throughout)')
    start = integrated[0] + int(skip_s * 1e9)
    rates = {}
    for stream in STREAMS:
        t = np.array([x for x in times.get(stream, []) if x >= start])
        rates[stream] = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9) if len(t) > 1 else 0.0
    commands = [c for c in msgs['servo_command'] if stamp_ns(c.header.stamp) >= start and c.mode == 0]
    latency_ms = np.array([(stamp_ns(c.header.stamp) - stamp_ns(c.measurement_stamp)) * 1e-6 for c in commands])
    # Tracking: each true state against the reference sample nearest in stamp (both on the 500 Hz grid).
    ref_t = np.array([stamp_ns(r.header.stamp) for r in msgs['reference']])
    ref_v = np.array([r.eta_r for r in msgs['reference']], dtype=float)
    states = [s for s in msgs['true_state'] if stamp_ns(s.header.stamp) >= start]
    crashed = any(s.status == 1 for s in msgs['true_state'])   # AttitudeState.STATUS_CRASHED
    if states:
        st_t = np.array([stamp_ns(s.header.stamp) for s in states])
        idx = np.clip(np.searchsorted(ref_t, st_t), 0, len(ref_t) - 1)
        e1 = np.degrees(ref_v[idx] - np.array([s.eta for s in states], dtype=float))
        rms = {a: float(np.sqrt(np.mean(e1[:, i] ** 2))) for i, a in enumerate(AXES)}
        # The second half alone: the start transient (the reference moves while the plant waits for the
        # start gate) is over by then in a run of 20 s or more.
        late = e1[st_t >= st_t[0] + (st_t[-1] - st_t[0]) // 2]
        rms_late = {a: float(np.sqrt(np.mean(late[:, i] ** 2))) for i, a in enumerate(AXES)}
        analysed = float((st_t[-1] - st_t[0]) * 1e-9)
    else:   # the plant crashed (and stopped publishing) before the analysed window
        rms, rms_late, analysed = {a: float('inf') for a in AXES}, {a: float('inf') for a in AXES}, 0.0
    # Rate from the publishers' header stamps as well: a recorder held off the CPU receives in bursts,
    # which its receive times show and the stamps do not.
    stamp_rates = {}
    for stream, items in msgs.items():
        t = np.array([x for x in (stamp_ns(m.header.stamp) for m in items) if x >= start])
        stamp_rates[stream] = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9) if len(t) > 1 else 0.0
    return {'rates_hz': rates, 'rates_hz_by_stamp': stamp_rates,
            'latency_ms': {'p50': percentile(latency_ms, 50), 'p99': percentile(latency_ms, 99),
                           'samples': int(len(latency_ms))},
            'rms_e1_deg': rms, 'rms_e1_deg_second_half': rms_late, 'plant_crashed': crashed,
            'seconds_analysed': analysed}


# A line each process logs once it is up (the controller: on its first command from fresh inputs).
READY = {'rec': 'recording', 'noise': 'noise ', 'ref': ': ', 'ctrl': 'configured:', 'plant': ': model'}


def _wait_for(role, marker, children, out, end, timeout):
    while marker not in (out / f'{role}.log').read_text():
        if time.monotonic() > end:
            raise RuntimeError(f'{role} did not log {marker!r} within {timeout:g} s of start (logs: {out})')
        _check_alive(children, out)
        time.sleep(0.1)


def lockstep_check(bag_dir, scenario, out, tol=1e-9, extra=None):
    """Lockstep across the namespaces must equal the offline simulation: compare the recorded ticks."""
    from heli_bags.reader import open_bag
    from heli_bags.stack import read_trajectory
    from heli_offline.simulation import run_offline
    traj = read_trajectory(open_bag(bag_dir, recover=True))
    offline = run_offline(scenario)
    # Each recorded tick against the offline tick of the same time (the recorder may miss a tick).
    k = np.rint(traj.t * scenario.control_rate).astype(int)
    k = k[k < len(offline.t)]
    diff = {name: float(np.max(np.abs(getattr(traj, name)[:len(k)] - getattr(offline, name)[k])))
            for name in ('eta', 'eta_dot', 'eta_r', 'delta')}
    result = {'mode': 'lockstep', 'ticks_recorded': int(len(traj.t)), 'ticks_offline': int(len(offline.t)),
              'first_tick_recorded': int(k[0]) if len(k) else None,
              'ticks_contiguous': bool(len(k) and np.array_equal(k, np.arange(k[0], k[0] + len(k)))),
              'max_abs_difference': diff, 'tolerance': tol, **(extra or {})}
    (out / 'figures.json').write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    # The recorder may join a few ticks after the plant starts (its subscriptions are matched by discovery):
    # every tick from its first one to the end must be there and equal offline.
    complete = bool(len(k)) and result['ticks_contiguous'] and int(k[0]) + len(k) == len(offline.t)
    return 0 if complete and max(diff.values()) <= tol else 1


def _check_alive(children, out):
    failed = [(r, p.returncode) for r, p, _ in children if p.poll() is not None]
    if failed:
        raise RuntimeError(f'{failed[0][0]} exited early with status {failed[0][1]} '
                           f'(log: {out / (failed[0][0] + ".log")})')


def run(args):
    from heli_bringup.launcher import ProcessGroup, with_command_key
    from heli_bringup.stack_parameters import as_ros_parameter_file, stack_parameters
    from heli_offline.scenario import load_scenario
    from heli_runtime.realtime import set_process_fifo
    from heli_runtime.signing import create_key_file
    from heli_testing.host_starvation import StarvationWatch
    across = not args.same_host
    if across:
        reason = namespaces_unavailable()
        if reason:
            print(f'netns_stack: cannot make network namespaces here: {reason}', file=sys.stderr)
            return 2
    spaces = Namespaces(args.tag or str(os.getpid()))
    group = ProcessGroup('netns_stack')
    children = group.children      # (role, Popen, log) in start order
    out = Path(args.out or tempfile.mkdtemp(prefix='heli_netns_'))
    out.mkdir(parents=True, exist_ok=True)
    bag_dir = out / 'bag'
    try:
        scenario = load_scenario(args.scenario)
        lockstep = args.timing == 'lockstep'
        if lockstep:   # the plant stops at the scenario's duration; the wall duration bounds the run
            scenario = load_scenario(args.scenario, {'duration': args.sim_duration})
        parameters = stack_parameters(scenario, args.timing, None if lockstep else 0.0)
        for node in parameters.values():
            node['stream_reliability'] = args.stream_reliability
            node['rt_priority'] = args.rt_priority
        if lockstep:   # the bag must hold the run from tick 0: the plant waits for the noise node and the recorder
            parameters['plant_simulator']['lockstep_start_subscribers'] = 2
        # Every stream authenticated, as under every launcher: a key for this run, in its output folder,
        # for every node (each signs what it writes and verifies what it reads).
        key_file = out / 'command.key'
        create_key_file(key_file, overwrite=True)
        parameters = with_command_key(parameters, out, str(key_file))
        parameter_file = out / 'parameters.yaml'
        parameter_file.write_text(yaml.safe_dump(as_ros_parameter_file(parameters), sort_keys=False))
        if across:
            spaces.build()
            if args.drop_percent:
                spaces.drop_udp(args.drop_percent)
        env = dds_environment(args.discovery, args.domain_id, across)
        # One process at a time, each waited for until it logs that it is up: the start-up of a
        # Python process (imports) loads the machine, and the loop closes only when the plant starts.
        startup_end = time.monotonic() + args.startup_timeout
        for role, argv in node_commands(parameter_file, bag_dir, args.timing, args.stream_reliability):
            prefix = ('ip', 'netns', 'exec', spaces.name(role)) if across else ()
            # Each inherits the script's scheduling, as the launcher's children do (docs/realtime.md). No
            # preexec_fn: with normal_scheduling as one, a SIGTERM sent to the script during start-up was
            # once left unanswered (cause not traced).
            with STOP_SIGNALS.deferred():     # a child started is a child in `children`, stopped below
                group.start(role, argv, env=env, log_dir=out, prefix=prefix)
            _wait_for(role, READY[role], children, out, startup_end, args.startup_timeout)
            if role == 'rec' and args.rt_priority > 10:
                # The recorder has no real-time parameters of its own: with --rt-priority it runs
                # SCHED_FIFO below the nodes once it records, so that it records rather than the loop waits.
                set_process_fifo(children[-1][1].pid, args.rt_priority - 10)
        # The run's --duration starts once the plant integrates (the controller answers it promptly).
        if not lockstep:
            _wait_for('plant', 'integration starts', children, out, startup_end, args.startup_timeout)
        watch = StarvationWatch(lambda: {role: p.pid for role, p, _ in children if p.poll() is None}, interval=0.5)
        deadline = time.monotonic() + args.duration
        while time.monotonic() < deadline:
            if lockstep and 'run complete' in (out / 'plant.log').read_text():
                time.sleep(1.0)   # the recorder takes the last samples
                break
            _check_alive(children, out)
            time.sleep(0.1)
        watch.stop()
    finally:
        group.stop()
        spaces.delete()
    if lockstep:
        return lockstep_check(bag_dir, scenario, out, extra={'drop_percent': args.drop_percent})
    result = {'mode': 'same host' if not across else f'namespaces, discovery {args.discovery}',
              'drop_percent': args.drop_percent, 'stream_reliability': args.stream_reliability,
              'rt_priority': args.rt_priority,
              'duration_s': args.duration, 'load_average': os.getloadavg(), **figures(bag_dir),
              'run_queue_wait_worst': watch.worst, 'starved': watch.evidence()}
    (out / 'figures.json').write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    ok = not result['plant_crashed'] and all(result['rates_hz'][s] > 0 for s in STREAMS[:4]) and all(
        v < TRACK_LIMIT_DEG for v in result['rms_e1_deg_second_half'].values())
    return 0 if ok else 1


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='paper')
    parser.add_argument('--duration', type=float, default=10.0, help='wall seconds the stack runs')
    parser.add_argument('--startup-timeout', type=float, default=120.0,
                        help='wall seconds allowed for the processes to start and discover each other')
    parser.add_argument('--timing', choices=('realtime', 'lockstep'), default='realtime',
                        help='lockstep: the run is compared with the offline simulation instead')
    parser.add_argument('--sim-duration', type=float, default=2.0, help='lockstep: simulated seconds')
    parser.add_argument('--drop-percent', type=int, default=0,
                        help='namespaces: drop this percentage of received UDP datagrams (nftables)')
    parser.add_argument('--discovery', choices=('subnet', 'static'), default='subnet')
    from heli_runtime.param_schema import declared
    reliability = declared('heli_sim', 'plant_simulator')['stream_reliability']
    parser.add_argument('--stream-reliability', choices=reliability.choices, default=reliability.default,
                        help='QoS reliability of the data streams of every node')
    parser.add_argument('--rt-priority', type=int, default=0,
                        help='SCHED_FIFO priority of the four nodes (1-99; docs/realtime.md), the recorder 10 below; '
                        '0: normal scheduling')
    parser.add_argument('--tag', help='short tag in the names of the namespaces and veths '
                        '(default: the process id; up to 8 characters)')
    parser.add_argument('--same-host', action='store_true', help='no namespaces: the comparison run')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '77')))
    parser.add_argument('--out', help='folder for the bag, logs and figures.json (default: a new temp folder)')
    args = parser.parse_args(argv)
    if args.tag is not None and not (args.tag.isalnum() and 1 <= len(args.tag) <= 8):
        parser.error(f'--tag {args.tag!r}: expected 1 to 8 letters or digits')

    signal.signal(signal.SIGTERM, STOP_SIGNALS)
    signal.signal(signal.SIGINT, STOP_SIGNALS)
    return run(args)


if __name__ == '__main__':
    sys.exit(main())
