"""The Foxglove layout shipped as config/foxglove_layout.json: written from here, a test keeps it current.

    python -m heli_viz.layout                                  # rewrite config/foxglove_layout.json
    python -m heli_viz.layout --check                          # exit status 1 if the file differs
    python -m heli_viz.layout --namespace veh1 -o veh1.json    # the layout of a vehicle under a namespace
    python -m heli_viz.layout --verify FILE --bag BAG          # does a layout read only topics the bag holds?
    python -m heli_viz.layout --verify FILE --url ws://127.0.0.1:8765   # ... that the live server serves?

The format is the one Foxglove exports and imports as a layout file (panels by id in `configById`, their
arrangement in `layout`). Every topic it names is one of a bag's (`./heli run` records them) and a channel
of the live server (heli_viz.channels), so the layout works on both; the only exception is
`/tracking_error` (e1 from the true state), which the live server adds. Left: the helicopter and its
reference in 3D, diagnostics, the last parameter change. Right: attitude against reference per axis, e1
per axis, the servo inputs, the controller's gains. Values in SI units (rad), as the messages carry them.
A vehicle under a namespace (docs/vehicles.md) has its stack's topics and the live server's channels under
it (`/veh1/true_state`); `/diagnostics` and `/parameter_events` stay global, as ROS has them. No ROS import.
"""

import argparse
import json
import sys
from pathlib import Path

from heli_runtime.namespaces import check_namespace

LAYOUT_FILE = Path(__file__).resolve().parent.parent / 'config' / 'foxglove_layout.json'
AXES = ('roll', 'pitch', 'yaw')
SYMBOLS = ('phi', 'theta', 'psi')
LIVE_ONLY = ('/tracking_error',)
COLOURS = ('#e6194b', '#3cb44b', '#4363d8')


def _series(value, label, colour=None, dashed=False):
    entry = {'value': value, 'enabled': True, 'timestampMethod': 'receiveTime', 'label': label}
    if colour:
        entry['color'] = colour
    if dashed:
        entry['lineStyle'] = 'dashed'
    return entry


def _plot(title, series):
    # The legend beside the plot: floating, it covers the curves of panels this short.
    return {'paths': series, 'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
            'legendDisplay': 'left', 'isSynced': True, 'xAxisVal': 'timestamp', 'foxglovePanelTitle': title}


def _split(direction, first, second, percentage):
    return {'direction': direction, 'first': first, 'second': second, 'splitPercentage': percentage}


def _column(ids):
    """Panels one above the other, equal heights."""
    if len(ids) == 1:
        return ids[0]
    return _split('column', ids[0], _column(ids[1:]), 100.0 / len(ids))


GLOBAL_TOPICS = ('/diagnostics', '/parameter_events')


def layout(namespace=''):
    """The layout (a dict in the file's format) of the stack under `namespace` ('': the root namespace)."""
    ns = check_namespace(namespace)

    def t(path):
        """A path of a stack topic ('/true_state.eta[0]') under the namespace."""
        return ns + path
    panels = {}
    for i, (axis, symbol) in enumerate(zip(AXES, SYMBOLS)):
        panels[f'Plot!{axis}'] = _plot(f'{axis}: attitude against reference (rad)', [
            _series(t(f'/true_state.eta[{i}]'), f'{symbol} (true)', COLOURS[i]),
            _series(t(f'/reference.eta_r[{i}]'), f'{symbol}_r (reference)', '#808080', dashed=True)])
    panels['Plot!e1'] = _plot('e1 = eta_r - eta per axis (rad)', [
        *(_series(t(f'/tracking_error.e1[{i}]'), f'e1 {axis} (true state, live)', COLOURS[i])
          for i, axis in enumerate(AXES)),
        *(_series(t(f'/rise_state.e1[{i}]'), f'e1 {axis} (controller, measured)', COLOURS[i], dashed=True)
          for i, axis in enumerate(AXES))])
    panels['Plot!servo'] = _plot('servo inputs', [
        _series(t(f'/servo_command.{name}'), name, COLOURS[i])
        for i, name in enumerate(('delta_lon', 'delta_lat', 'delta_ped'))])
    panels['Plot!gains'] = _plot('controller gains K and beta', [
        *(_series(t(f'/rise_state.k[{i}]'), f'K {axis}', COLOURS[i]) for i, axis in enumerate(AXES)),
        *(_series(t(f'/rise_state.beta[{i}]'), f'beta {axis}', COLOURS[i], dashed=True)
          for i, axis in enumerate(AXES))])
    panels['3D!heli'] = {
        'foxglovePanelTitle': 'attitude (axes) and reference (arrow)',
        'followTf': 'world', 'followMode': 'follow-pose',
        'cameraState': {'perspective': True, 'distance': 4.0, 'phi': 60.0, 'thetaOffset': 45.0,
                        'target': [0, 0, 0], 'targetOffset': [0, 0, 0], 'targetOrientation': [0, 0, 0, 1],
                        'fovy': 45, 'near': 0.01, 'far': 5000},
        'scene': {'enableStats': False},
        'topics': {t('/pose'): {'visible': True, 'type': 'axis', 'axisScale': 1.0},
                   t('/reference_pose'): {'visible': True, 'type': 'arrow', 'arrowScale': [1.0, 0.15, 0.15],
                                          'color': '#ffa500ff'}}}
    panels['DiagnosticSummary!heli'] = {'foxglovePanelTitle': 'diagnostics', 'topicToRender': '/diagnostics',
                                        'minLevel': 0, 'pinnedIds': [], 'hardwareIdFilter': '',
                                        'sortByLevel': True}
    panels['RawMessages!parameters'] = {'foxglovePanelTitle': 'parameter changes (last event)',
                                        'topicPath': '/parameter_events', 'diffEnabled': False,
                                        'diffMethod': 'custom', 'diffTopicPath': '', 'showFullMessageForDiff': False}
    left = _split('column', '3D!heli', _split('column', 'DiagnosticSummary!heli', 'RawMessages!parameters', 50.0), 50.0)
    right = _column([f'Plot!{axis}' for axis in AXES] + ['Plot!e1', 'Plot!servo', 'Plot!gains'])
    return {'configById': panels, 'globalVariables': {}, 'userNodes': {}, 'playbackConfig': {'speed': 1},
            'layout': _split('row', left, right, 40.0)}


def layout_text(namespace=''):
    return json.dumps(layout(namespace), indent=2) + '\n'


def readers(data):
    """{topic: sorted ids of the panels that read it} of a layout (a dict in the file's format)."""
    found = {}
    for panel, config in data['configById'].items():
        named = [series['value'].split('.', 1)[0] for series in config.get('paths', [])]
        named += list(config.get('topics', {}))
        named += [config[key].split('.', 1)[0] for key in ('topicToRender', 'topicPath') if key in config]
        for topic in named:
            found.setdefault(topic, set()).add(panel)
    return {topic: sorted(panels) for topic, panels in found.items()}


def topics(data):
    """The topics a layout (a dict in the file's format) reads, sorted."""
    return sorted(readers(data))


class LayoutError(ValueError):
    """A layout that cannot be used as it is: the message names the file and what is wrong, in one line."""


def read_layout(path):
    """The layout file at `path` as a dict; LayoutError if it is not one."""
    try:
        data = json.loads(Path(path).read_text(encoding='utf-8'))
    except OSError as exc:
        raise LayoutError(f'{path}: {exc.strerror or exc}') from None
    except ValueError as exc:
        raise LayoutError(f'{path}: not JSON ({exc})') from None
    if not (isinstance(data, dict) and isinstance(data.get('configById'), dict)):
        raise LayoutError(f'{path}: not a Foxglove layout (no configById object)')
    return data


def missing_topics(data, available, live):
    """The layout's topics that `available` lacks, as (topic, panels), sorted; on a bag (`live` False) the
    live-only topics are not counted missing."""
    wanted = readers(data)
    return [(topic, wanted[topic]) for topic in sorted(wanted)
            if topic not in available and (live or topic.rsplit('/', 1)[-1] not in {t[1:] for t in LIVE_ONLY})]


def bag_topics(path):
    from heli_bags.errors import BagError
    from heli_bags.reader import open_bag
    try:
        with open_bag(path) as bag:
            return set(bag.topics)
    except BagError as exc:
        raise LayoutError(str(exc)) from None


def served_topics(url, timeout=5.0):
    """The topics a live Foxglove server at `url` advertises within `timeout` s of connecting."""
    import asyncio

    import websockets

    async def advertised():
        found = set()
        async with websockets.connect(url, subprotocols=['foxglove.sdk.v1', 'foxglove.websocket.v1'],
                                      max_size=None) as ws:
            deadline = asyncio.get_running_loop().time() + timeout
            while True:
                left = deadline - asyncio.get_running_loop().time()
                if left <= 0:
                    return found
                try:
                    frame = await asyncio.wait_for(ws.recv(), left)
                except asyncio.TimeoutError:
                    return found
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message.get('op') == 'advertise':
                        found.update(channel['topic'] for channel in message['channels'])
                        return found
    try:
        return asyncio.run(advertised())
    except (OSError, websockets.InvalidHandshake, websockets.ConnectionClosed) as exc:
        raise LayoutError(f'{url}: no live Foxglove server ({" ".join(str(exc).split())})') from None


def verify(path, bag=None, url=None):
    """One line on what layout `path` reads and the bag or live server lacks; LayoutError if it lacks any."""
    data = read_layout(path)
    source = str(bag) if bag is not None else url
    available = bag_topics(bag) if bag is not None else served_topics(url)
    missing = missing_topics(data, available, live=bag is None)
    if missing:
        named = ', '.join(f'{topic} (read by {", ".join(panels)})' for topic, panels in missing)
        raise LayoutError(f'{path}: {source} has no topic {named}')
    return f'{path}: {source} has every topic the layout reads ({len(readers(data))})'


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m heli_viz.layout', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--check', action='store_true', help='only compare; exit 1 if the file differs')
    parser.add_argument('--namespace', help="the vehicle's namespace (e.g. veh1): write its layout to --output")
    parser.add_argument('-o', '--output', help="with --namespace: the file to write ('-' or none: standard output)")
    parser.add_argument('--verify', metavar='FILE', help='a layout file to check against --bag or --url')
    parser.add_argument('--bag', help='with --verify: the bag (folder or .mcap file)')
    parser.add_argument('--url', help='with --verify: the live server (ws://host:port)')
    opts = parser.parse_args(argv)
    if opts.verify is not None or opts.bag is not None or opts.url is not None:
        if opts.verify is None or (opts.bag is None) == (opts.url is None) or opts.check or opts.namespace:
            parser.error('--verify FILE goes with one of --bag and --url, and with nothing else')
        try:
            print(verify(opts.verify, bag=opts.bag, url=opts.url))
        except LayoutError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        return 0
    if opts.namespace is not None or opts.output is not None:
        if opts.check or opts.namespace is None:
            parser.error('--output goes with --namespace, and --check with neither')
        try:
            text = layout_text(opts.namespace)
        except ValueError as exc:
            print(f'error: --namespace: {exc}', file=sys.stderr)
            return 2
        if opts.output in (None, '-'):
            sys.stdout.write(text)
        else:
            Path(opts.output).write_text(text, encoding='utf-8')
            print(f'wrote: {opts.output}', file=sys.stderr)
        return 0
    current = LAYOUT_FILE.read_text(encoding='utf-8') if LAYOUT_FILE.exists() else None
    if current == layout_text():
        return 0
    if opts.check:
        print(f'stale: {LAYOUT_FILE}', file=sys.stderr)
        return 1
    LAYOUT_FILE.write_text(layout_text(), encoding='utf-8')
    print(f'wrote: {LAYOUT_FILE}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
