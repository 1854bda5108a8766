"""Cost of the live Foxglove server: the one-process run with and without --live, as ratios.

The run of `./heli run` (the paper's scenario, recorded into a bag in the same process), `--seconds` simulated
(20 by default), in three variants alternated run by run, `--repeat` times each (3): without the server;
with it (`--live`) and no client; with it and a WebSocket client subscribed to every channel (the
protocol's subscribe, every messageData frame read), in a process of its own as a Foxglove app would be.
The order of the variants turns round every other round (ABC CBA ...), so that a drift of the machine's
speed weighs on each alike.

`--timing lockstep` (the default): per variant, medians, the run's wall time, its steady ticks per wall
second and per CPU second of the process (heli_bringup.harness.SteadyRate: the per-tick cost, steadier
than the wall rate on a shared machine), each against the run without the server; and the median of the
ratios of each round (each run against the run without the server of its own round). Goal: at most 10 %
slower (wall time ratio <= 1.10).

`--timing realtime`: the same run in real time, `--seconds` of wall time each, and per variant the
state-to-command latency (the servo command's stamp less its measurement's, as `./heli bench realtime`
counts it; taken in process from the controller, the first second left out): p50 and p99 over the runs'
commands, and each against the run without the server. Goal: p99 within 1.1x.

    ./heli bench live [--timing lockstep|realtime] [--seconds 20] [--repeat 3] [--rate 25] [--domain-id N]
"""

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

VARIANTS = ('without --live', '--live, no client', '--live, a client on every channel')


def _free_port():
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


class Client:
    """Subscribes to every channel the server advertises and reads every frame until it closes."""

    def __init__(self, url):
        self.url, self.frames = url, 0

    def run(self):
        asyncio.run(self._session())

    async def _session(self):
        import websockets
        for _ in range(600):
            try:
                ws = await websockets.connect(self.url, subprotocols=['foxglove.websocket.v1', 'foxglove.sdk.v1'],
                                              max_size=None)
                break
            except OSError:
                await asyncio.sleep(0.05)
        else:
            return
        async with ws:
            try:
                async for frame in ws:
                    if isinstance(frame, str):
                        message = json.loads(frame)
                        if message['op'] == 'advertise':
                            await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                                {'id': c['id'], 'channelId': c['id']} for c in message['channels']]}))
                    else:
                        self.frames += 1
            except websockets.ConnectionClosed:
                pass


class LatencyProbe:
    """An extra node of the harness that keeps the controller's state-to-command latency of each step
    after `skip_s` of the run (heli_bringup.harness.Stack calls attach_stack)."""

    def __init__(self, skip_s=1.0):
        self.skip_ns, self.latencies_ns, self._first = int(skip_s * 1e9), [], None

    def make(self, context):
        from rclpy.node import Node
        node = Node('bench_live_latency', context=context)
        node.attach_stack = lambda stack: stack.controller.loop.command_listeners.append(self._on_command)
        return node

    def _on_command(self, command, meas, ref):
        stamp = command.header.stamp.sec * 1_000_000_000 + command.header.stamp.nanosec
        if self._first is None:
            self._first = stamp
        if stamp - self._first >= self.skip_ns:
            measured = command.measurement_stamp
            self.latencies_ns.append(stamp - (measured.sec * 1_000_000_000 + measured.nanosec))


def one_run(variant, scenario, domain, workdir, rate, timing='lockstep'):
    """(wall s, steady ticks/s, steady ticks/CPU s, frames to the client, latencies ns) of one run."""
    from heli_bags.recorder import BagRecording
    from heli_bringup.harness import run_stack
    from heli_viz.live import LiveServer
    recording = BagRecording(Path(workdir) / 'bag', scenario, timing)
    extra, client = [], None
    if variant == VARIANTS[1]:
        extra = LiveServer(port=0, rate=rate).extra_nodes()
    elif variant == VARIANTS[2]:
        port = _free_port()
        client = subprocess.Popen([sys.executable, __file__, '--client', f'ws://127.0.0.1:{port}'],
                                  stdout=subprocess.PIPE, text=True)
        extra = LiveServer(port=port, rate=rate, wait_for_client=30.0).extra_nodes()
    probe = LatencyProbe()
    traj = run_stack(scenario, timing=timing, domain_id=domain,
                     extra_nodes=[*extra, *recording.extra_nodes(), probe.make])
    recording.close()
    frames = int(client.communicate(timeout=60)[0].strip() or 0) if client is not None else 0
    m = traj.meta
    return m['wall_time_s'], m['steady_ticks_per_s'], m['steady_ticks_per_cpu_s'], frames, probe.latencies_ns


def _order(round_):
    return VARIANTS if round_ % 2 == 0 else VARIANTS[::-1]


def report_lockstep(results, args):
    print(f'lockstep run of {args.seconds:g} simulated s with its bag, server rate {args.rate:g} Hz, '
          f'{args.repeat} runs each; median (best), and the median of the rounds\' own ratios [paired]:')
    base = results[VARIANTS[0]]
    for variant in VARIANTS:
        rows = results[variant]
        cells = []
        for i, (unit, better) in enumerate((('s wall', min), ('ticks/s', max), ('ticks/CPU s', max))):
            med, best = statistics.median(r[i] for r in rows), better(r[i] for r in rows)
            med0, best0 = statistics.median(r[i] for r in base), better(r[i] for r in base)
            ratio = (med / med0, best / best0) if i == 0 else (med0 / med, best0 / best)
            paired = statistics.median((r[i] / r0[i]) if i == 0 else (r0[i] / r[i]) for r, r0 in zip(rows, base))
            cells.append(f'{med:.{2 if i == 0 else 0}f} ({best:.{2 if i == 0 else 0}f}) {unit} '
                         f'x{ratio[0]:.3f} (x{ratio[1]:.3f}) [x{paired:.3f}]')
        print(f'  {variant:34s} ' + '   '.join(cells))
    print('  (x: wall time, and time per tick, against the run without the server)')


def report_realtime(results, args):
    import numpy as np
    print(f'real-time run of {args.seconds:g} s with its bag, server rate {args.rate:g} Hz, {args.repeat} runs '
          'each; state-to-command latency over the runs\' commands (the first second of each left out), ms:')
    pooled = {v: np.concatenate([np.asarray(r[4], dtype=float) for r in results[v]]) / 1e6 for v in VARIANTS}
    base = pooled[VARIANTS[0]]
    for variant in VARIANTS:
        lat = pooled[variant]
        if not len(lat):
            print(f'  {variant:34s} no commands')
            continue
        p50, p99 = np.percentile(lat, 50), np.percentile(lat, 99)
        runs = [np.percentile(r[4], 99) / 1e6 if len(r[4]) else float('nan') for r in results[variant]]
        paired = statistics.median(v / np.percentile(r0[4], 99) * 1e6 if len(r0[4]) else float('nan')
                                   for v, r0 in zip(runs, results[VARIANTS[0]]))
        print(f'  {variant:34s} p50 {p50:.3f}  p99 {p99:.3f}  max {lat.max():.2f}  (n={len(lat)})   '
              f'p50 x{p50 / np.percentile(base, 50):.3f}  p99 x{p99 / np.percentile(base, 99):.3f} [x{paired:.3f}]   '
              f'p99 per run: ' + ' '.join(f'{v:.2f}' for v in runs))
    print('  (x: against the run without the server, over all runs [the median of the rounds\' own p99 ratios]; '
          'goal p99 within x1.10)')


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli bench live', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='simulated seconds per run (lockstep), wall seconds (realtime)')
    parser.add_argument('--repeat', type=int, default=3, help='runs per variant, alternated')
    parser.add_argument('--rate', type=float, default=25.0, help="the server's rate parameter, Hz (its default: 25)")
    parser.add_argument('--domain-id', type=int, default=180 + os.getpid() % 40)
    parser.add_argument('--client', metavar='URL', help=argparse.SUPPRESS)   # the client process
    args = parser.parse_args(argv)
    if args.client:
        client = Client(args.client)
        client.run()
        print(client.frames)
        return 0
    from heli_offline.scenario import load_scenario
    scenario = load_scenario('paper', {'duration': args.seconds})
    results = {v: [] for v in VARIANTS}
    with tempfile.TemporaryDirectory(prefix='bench_live_') as workdir:
        for round_ in range(args.repeat):
            for variant in _order(round_):
                row = one_run(variant, scenario, args.domain_id, workdir, args.rate, args.timing)
                results[variant].append(row)
                wall, rate, cpu_rate, frames, latencies = row
                note = f', {frames} frames to the client' if frames else ''
                if args.timing == 'realtime' and latencies:
                    note += f', latency p99 {sorted(latencies)[int(0.99 * (len(latencies) - 1))] / 1e6:.3f} ms'
                print(f'  round {round_ + 1}, {variant}: {wall:.2f} s wall, {rate:.0f} ticks/s, '
                      f'{cpu_rate:.0f} ticks/CPU s{note}', flush=True)
    print(f'load average {" ".join(f"{v:.1f}" for v in os.getloadavg())}')
    (report_lockstep if args.timing == 'lockstep' else report_realtime)(results, args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
