#!/usr/bin/env python3
"""A screenshot of the shipped Foxglove layout rendered by a real Foxglove app, live or on a bag.

    source scripts/env.sh; python scripts/foxglove_screenshot.py [--bag BAG.mcap] [--seconds 25]
                                                                 [--out docs/images/foxglove_live.png]

Needs npm and Chromium on the machine (Debian: apt-get install -y npm chromium); neither is part of the
project's set-up, and nothing of what they fetch goes into the repository.

What it does:
- fetches, once, into out/foxglove-web/ (npm pack from the npm registry): Foxglove Studio's web bundle
  @foxglove/studio-base (the last open-source release on npm, MPL-2.0) and the React it was built against
  (its UMD bundle expects `react` and `react-dom` from the page);
- writes a page that mounts Foxglove's `App` with the layout of heli_viz/config/foxglove_layout.json (or
  --layout) as the only, selected layout, and opens the data source of the URL's query: the live server
  (through heli_viz.subprotocol_bridge: this Foxglove offers only the older subprotocol name, which the
  live server refuses) or, with --bag, the bag served over HTTP (Foxglove's remote-file source);
- live: flies `heli_run --timing realtime --live` (the paper's scenario, no bag; its output in
  out/foxglove-web/flight.log), which waits for the viewer's subscription before it starts, so the
  picture shows the flight from its start;
- serves the page on 127.0.0.1 only, drives headless Chromium over its DevTools protocol (WebGL by
  SwiftShader, the window 1600 x 1000), waits --seconds and captures the page.
"""

import argparse
import asyncio
import base64
import functools
import http.server
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tarfile
import threading
import time
import urllib.parse
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The versions fetched (studio-base 1.48.0 was built against React 17.0.2: its package.json).
PACKAGES = {'studio-base': '@foxglove/studio-base@1.48.0', 'react': 'react@17.0.2', 'react-dom': 'react-dom@17.0.2'}
WINDOW = (1600, 1000)

PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>heli in Foxglove</title>
<style>html, body, #root {{ height: 100%; margin: 0; }}</style></head>
<body><div id="root"></div>
<script src="react/umd/react.production.min.js"></script>
<script src="react-dom/umd/react-dom.production.min.js"></script>
<script>window.react = window.React; window["react-dom"] = window.ReactDOM;</script>
<script src="studio-base/assets/index.js"></script>
<script>
// The layout as Foxglove's layout storage holds one: the only one, selected in the user profile.
const layout = {{id: "heli", name: "heli", permission: "CREATOR_WRITE",
  baseline: {{data: {layout}, savedAt: undefined}}, working: undefined, syncInfo: undefined}};
const layoutStorage = {{
  list: async () => [layout],
  get: async (namespace, id) => (id === layout.id ? layout : undefined),
  put: async (namespace, saved) => saved,
  delete: async () => {{}},
  importLayouts: async () => {{}},
}};
const appConfiguration = {{get: () => undefined, set: async () => {{}}, addChangeListener() {{}},
  removeChangeListener() {{}}}};
// The 3D panel's first-use tip would cover the top of the next panel: marked as seen.
localStorage.setItem("studio.profile-data", JSON.stringify({{currentLayoutId: layout.id,
  onboarding: {{settingsTooltipShownForPanelTypes: ["3D"]}}}}));
initI18n().then(() => ReactDOM.render(React.createElement(App, {{
  deepLinks: [location.href], appConfiguration, layoutStorage, extensionLoaders: [], enableGlobalCss: true,
  dataSources: [new FoxgloveWebSocketDataSourceFactory(), new RemoteDataSourceFactory()],
}}), document.getElementById("root")));
</script></body></html>
"""


def fail(text):
    print(f'foxglove_screenshot: {text}', file=sys.stderr)
    sys.exit(2)


def free_port():
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def fetch(cache):
    """Each package unpacked under cache/<name>/ (npm pack once; a complete unpack is marked)."""
    for name, spec in PACKAGES.items():
        target, mark = cache / name, cache / name / '.complete'
        if mark.exists() and mark.read_text(encoding='utf-8') == spec:
            continue
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir(parents=True)
        print(f'fetching {spec} ...', flush=True)
        packed = subprocess.run(['npm', 'pack', spec, '--silent', '--pack-destination', str(cache)],
                                capture_output=True, text=True)
        if packed.returncode != 0:
            fail(f'npm pack {spec} failed: {packed.stderr.strip().splitlines()[-1:] or packed.returncode}')
        tarball = cache / packed.stdout.strip().splitlines()[-1]
        with tarfile.open(tarball) as archive:
            for member in archive.getmembers():
                if member.name.startswith('package/') and (member.isfile() or member.isdir()):
                    member.name = member.name[len('package/'):]
                    archive.extract(member, target, filter='data')
        tarball.unlink()
        (target / '.complete').write_text(spec, encoding='utf-8')


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass

    def end_headers(self):
        # Foxglove's remote-file source reads a bag by byte ranges from another origin.
        self.send_header('Access-Control-Allow-Origin', '*')
        self.send_header('Access-Control-Expose-Headers', 'Accept-Ranges, Content-Length, Content-Range')
        super().end_headers()


class RangeHandler(QuietHandler):
    """Files with HTTP byte ranges (Range: bytes=a-b), which the remote-file source asks for, saying so in
    every answer (Accept-Ranges: the source checks for it before it reads)."""

    def end_headers(self):
        self.send_header('Accept-Ranges', 'bytes')
        super().end_headers()

    def send_head(self):
        wanted = self.headers.get('Range')
        path = Path(self.translate_path(self.path))
        if not wanted or not path.is_file():
            return super().send_head()
        size = path.stat().st_size
        first, _, last = wanted.removeprefix('bytes=').partition('-')
        start = int(first) if first else max(0, size - int(last))
        end = min(size - 1, int(last)) if first and last else size - 1
        handle = path.open('rb')
        handle.seek(start)
        self.send_response(206)
        self.send_header('Content-Type', 'application/octet-stream')
        self.send_header('Content-Range', f'bytes {start}-{end}/{size}')
        self.send_header('Content-Length', str(end - start + 1))
        self.end_headers()
        self._remaining = end - start + 1
        return handle

    def copyfile(self, source, outputfile):
        remaining = getattr(self, '_remaining', None)
        if remaining is None:
            return super().copyfile(source, outputfile)
        while remaining > 0:
            chunk = source.read(min(1 << 16, remaining))
            if not chunk:
                break
            outputfile.write(chunk)
            remaining -= len(chunk)


def serve(directory, handler):
    server = http.server.ThreadingHTTPServer(('127.0.0.1', 0), functools.partial(handler, directory=str(directory)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


async def capture(debug_port, url, seconds, out):
    import websockets
    for _ in range(200):
        try:
            targets = json.load(urllib.request.urlopen(f'http://127.0.0.1:{debug_port}/json', timeout=1))
            page = next(t for t in targets if t['type'] == 'page')
            break
        except (OSError, StopIteration, ValueError):
            await asyncio.sleep(0.1)
    else:
        fail('Chromium did not open its DevTools port')
    async with websockets.connect(page['webSocketDebuggerUrl'], max_size=None) as ws:
        ids = iter(range(1, 1 << 30))

        async def call(method, **params):
            key = next(ids)
            await ws.send(json.dumps({'id': key, 'method': method, 'params': params}))
            while True:
                answer = json.loads(await ws.recv())
                if answer.get('id') == key:
                    if 'error' in answer:
                        fail(f'{method}: {answer["error"]}')
                    return answer['result']

        await call('Emulation.setDeviceMetricsOverride', width=WINDOW[0], height=WINDOW[1], deviceScaleFactor=1,
                   mobile=False)
        await call('Page.navigate', url=url)
        await asyncio.sleep(seconds)
        shot = await call('Page.captureScreenshot', format='png')
    out.write_bytes(base64.b64decode(shot['data']))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--bag', type=Path, help='an MCAP bag to show instead of a live flight')
    parser.add_argument('--layout', type=Path, default=ROOT / 'ros2_ws/src/heli_viz/config/foxglove_layout.json')
    parser.add_argument('--seconds', type=float, default=25.0, help='wait this long before the capture')
    parser.add_argument('--out', type=Path, default=ROOT / 'docs/images/foxglove_live.png')
    parser.add_argument('--cache', type=Path, default=ROOT / 'out/foxglove-web')
    args = parser.parse_args(argv)
    chromium = shutil.which('chromium') or shutil.which('chromium-browser')
    if chromium is None or shutil.which('npm') is None:
        fail('needs npm and Chromium (Debian: apt-get install -y npm chromium)')
    if args.bag is not None and not args.bag.is_file():
        fail(f'--bag: no such file {args.bag}')
    layout = json.loads(args.layout.read_text(encoding='utf-8'))
    args.cache.mkdir(parents=True, exist_ok=True)
    fetch(args.cache)
    (args.cache / 'index.html').write_text(PAGE.format(layout=json.dumps(layout)), encoding='utf-8')
    page_server = serve(args.cache, QuietHandler)
    page_url = f'http://127.0.0.1:{page_server.server_address[1]}/index.html'

    flight = bridge = bag_server = None
    try:
        if args.bag is not None:
            bag_server = serve(args.bag.resolve().parent, RangeHandler)
            bag_url = f'http://127.0.0.1:{bag_server.server_address[1]}/{urllib.parse.quote(args.bag.name)}'
            query = {'ds': 'remote-file', 'ds.url': bag_url}
        else:
            from heli_viz.subprotocol_bridge import BridgeThread
            live_port = free_port()
            flight_log = (args.cache / 'flight.log').open('w')
            flight = subprocess.Popen(
                [str(ROOT / 'ros2_ws/install/heli_bringup/lib/heli_bringup/heli_run'), '--timing', 'realtime',
                 '--live', '--live-port', str(live_port), '--live-wait', '120',
                 '--duration', str(args.seconds + 10.0), '--no-bag', '--no-figures', '--quiet',
                 '--out', str(args.cache / 'flight')],
                stdout=flight_log, stderr=subprocess.STDOUT, start_new_session=True)
            bridge = BridgeThread(f'ws://127.0.0.1:{live_port}')
            bridge.start()
            query = {'ds': 'foxglove-websocket', 'ds.url': f'ws://127.0.0.1:{bridge.started()}'}
        url = f'{page_url}?{urllib.parse.urlencode(query)}'
        debug_port = free_port()
        browser = subprocess.Popen(
            [chromium, '--headless=new', '--no-sandbox', '--enable-unsafe-swiftshader', '--use-angle=swiftshader',
             f'--window-size={WINDOW[0]},{WINDOW[1]}', f'--remote-debugging-port={debug_port}',
             f'--user-data-dir={args.cache / "chromium-profile"}', 'about:blank'],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            started = time.monotonic()
            asyncio.run(capture(debug_port, url, args.seconds, args.out))
        finally:
            browser.terminate()
            browser.wait(timeout=10)
        print(f'wrote {args.out} ({args.out.stat().st_size} bytes, {time.monotonic() - started:.0f} s after '
              f'opening {url})')
    finally:
        if flight is not None and flight.poll() is None:
            os.killpg(flight.pid, signal.SIGINT)
            try:
                flight.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(flight.pid, signal.SIGKILL)
        if bridge is not None:
            bridge.stop()
        for server in (page_server, bag_server):
            if server is not None:
                server.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
