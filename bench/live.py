"""Cost of the live Foxglove server: the one-process lockstep run with and without --live, as ratios.

The run of `./heli run` (the paper's scenario, recorded into a bag in the same process), `--seconds` simulated
(20 by default), in three variants alternated run by run, `--repeat` times each (3): without the server;
with it (`--live`) and no client; with it and a WebSocket client subscribed to every channel (the
protocol's subscribe, every messageData frame read), in a process of its own as a Foxglove app would be.
Figures per variant, medians: the run's wall time, its steady ticks per wall second and per CPU second of
the process (heli_bringup.harness.SteadyRate: the per-tick cost, steadier than the wall rate on a shared
machine), and each against the run without the server. Goal: at most 10 % slower (wall time ratio <= 1.10).

    ./heli bench live [--seconds 20] [--repeat 3] [--rate 25] [--domain-id N]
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


def one_run(variant, scenario, domain, workdir, rate):
    from heli_bags.recorder import BagRecording
    from heli_bringup.harness import run_stack
    from heli_viz.live import LiveServer
    recording = BagRecording(Path(workdir) / 'bag', scenario, 'lockstep')
    extra, client = [], None
    if variant == VARIANTS[1]:
        extra = LiveServer(port=0, rate=rate).extra_nodes()
    elif variant == VARIANTS[2]:
        port = _free_port()
        client = subprocess.Popen([sys.executable, __file__, '--client', f'ws://127.0.0.1:{port}'],
                                  stdout=subprocess.PIPE, text=True)
        extra = LiveServer(port=port, rate=rate, wait_for_client=30.0).extra_nodes()
    traj = run_stack(scenario, domain_id=domain, extra_nodes=[*extra, *recording.extra_nodes()])
    recording.close()
    frames = int(client.communicate(timeout=60)[0].strip() or 0) if client is not None else 0
    m = traj.meta
    return m['wall_time_s'], m['steady_ticks_per_s'], m['steady_ticks_per_cpu_s'], frames


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli bench live', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seconds', type=float, default=20.0, help='simulated seconds per run')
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
            for variant in VARIANTS:
                wall, rate, cpu_rate, frames = one_run(variant, scenario, args.domain_id, workdir, args.rate)
                results[variant].append((wall, rate, cpu_rate))
                note = f', {frames} frames to the client' if frames else ''
                print(f'  round {round_ + 1}, {variant}: {wall:.2f} s wall, {rate:.0f} ticks/s, '
                      f'{cpu_rate:.0f} ticks/CPU s{note}', flush=True)
    print(f'lockstep run of {args.seconds:g} simulated s with its bag, server rate {args.rate:g} Hz, '
          f'{args.repeat} runs each; median (best):')
    for variant in VARIANTS:
        rows = results[variant]
        base = results[VARIANTS[0]]
        cells = []
        for i, (unit, better) in enumerate((('s wall', min), ('ticks/s', max), ('ticks/CPU s', max))):
            med, best = statistics.median(r[i] for r in rows), better(r[i] for r in rows)
            med0, best0 = statistics.median(r[i] for r in base), better(r[i] for r in base)
            ratio = (med / med0, best / best0) if i == 0 else (med0 / med, best0 / best)
            cells.append(f'{med:.{2 if i == 0 else 0}f} ({best:.{2 if i == 0 else 0}f}) {unit} '
                         f'x{ratio[0]:.3f} (x{ratio[1]:.3f})')
        print(f'  {variant:34s} ' + '   '.join(cells))
    print('  (x: wall time, and time per tick, against the run without the server)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
