"""The Foxglove layout shipped as config/foxglove_layout.json: written from here, a test keeps it current.

    python -m heli_viz.layout                                  # rewrite config/foxglove_layout.json
    python -m heli_viz.layout --check                          # exit status 1 if the file differs
    python -m heli_viz.layout --namespace veh1 -o veh1.json    # the layout of a vehicle under a namespace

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


def topics(data):
    """The topics a layout (a dict in the file's format) reads, sorted."""
    found = set()
    for config in data['configById'].values():
        for series in config.get('paths', []):
            found.add(series['value'].split('.', 1)[0])
        found.update(config.get('topics', {}))
        for key in ('topicToRender', 'topicPath'):
            if key in config:
                found.add(config[key].split('.', 1)[0])
    return sorted(found)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m heli_viz.layout', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--check', action='store_true', help='only compare; exit 1 if the file differs')
    parser.add_argument('--namespace', help="the vehicle's namespace (e.g. veh1): write its layout to --output")
    parser.add_argument('-o', '--output', help="with --namespace: the file to write ('-' or none: standard output)")
    opts = parser.parse_args(argv)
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
