"""heli_review: the flight-review page of a lockstep bag (with a gain change in flight) and of a real-time
bag, and its one-line refusal of a path that is no bag.

Each bag is made once, by the first test needing it, on that test's own DDS domain (2 s runs; the
real-time one is conftest.py's, shared with test_bag_realtime.py).
"""

import json
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from heli_offline.metrics import AXES
from heli_offline.scenario import load_scenario

from heli_bags import report as bag_report
from heli_bags import review

DURATION = 2.0
CHANGE_TICK = 500
_CACHE = {}


@pytest.fixture
def gain_change_bag(ros_domain_id, tmp_path_factory):
    """A 2 s lockstep flight recorded in the harness; K becomes 1.5 K at tick 500. Returns (bag, K)."""
    if 'lockstep' not in _CACHE:
        from rclpy.parameter import Parameter

        from heli_bringup.harness import Stack

        from heli_bags.recorder import BagRecording
        scenario = load_scenario('paper', {'duration': DURATION})
        path = tmp_path_factory.mktemp('review_lockstep') / 'bag'
        recording = BagRecording(path, scenario, 'lockstep')
        with Stack(scenario, 'lockstep', 'events', ros_domain_id, DURATION,
                   extra_nodes=recording.extra_nodes()) as stack:
            k = stack.controller.loop.law.gains.k.tolist()

            def change_gains(command, state, meas, ref):
                if state.tick == CHANGE_TICK:
                    stack.controller.set_parameters([Parameter('k', value=[1.5 * x for x in k])])
            stack.controller.step_listeners.append(change_gains)
            assert stack.spin_until_done(wall_timeout=120.0)
            recording.close()
        _CACHE['lockstep'] = (path, k)
    return _CACHE['lockstep']


def _review(bag, tmp_path):
    out = tmp_path / 'page' / 'review.html'
    assert review.main([str(bag), '--out', str(out)]) == 0
    return out.read_text(encoding='utf-8')


def _reported_metrics(bag, tmp_path):
    assert bag_report.main([str(bag), '--out', str(tmp_path / 'report'), '--no-figures']) == 0
    return json.loads((tmp_path / 'report' / 'metrics.json').read_text())['metrics']


def _table(html, table_id):
    """The rows of the table with that id, each a list of its cells' text."""
    body = re.search(rf'<table id="{table_id}">(.*?)</table>', html, re.S).group(1)
    return [[re.sub(r'<[^>]+>', '', cell).strip() for cell in re.findall(r'<t[dh][^>]*>(.*?)</t[dh]>', row, re.S)]
            for row in re.findall(r'<tr[^>]*>(.*?)</tr>', body, re.S)]


def _check_self_contained(html):
    import plotly.offline
    assert not re.search(r'<script[^>]*\bsrc\s*=', html, re.I), 'a script loaded from outside the page'
    assert not re.search(r'<link[^>]*\bhref\s*=\s*["\']https?://', html, re.I)
    assert plotly.offline.get_plotlyjs() in html, 'the plotly library is not inlined'
    assert html.count('Plotly.newPlot') == 3


def _check_summary_metrics(html, metrics):
    rows = {r[0]: r[1:] for r in _table(html, 'metrics')[1:]}
    for axis in AXES:
        a = metrics['axes'][axis]
        assert rows[axis] == [f"{a['rms_e1_deg']:.5f}", f"{a['max_abs_e1_deg']:.5f}"], (axis, rows[axis])


def test_lockstep_page(gain_change_bag, tmp_path):
    bag, k = gain_change_bag
    html = _review(bag, tmp_path)
    _check_self_contained(html)
    _check_summary_metrics(html, _reported_metrics(bag, tmp_path))
    sections = [html.index(f'<h2 id="{name}">') for name in
                ('summary', 'figures', 'timing', 'diagnostics', 'parameters', 'refused')]
    assert sections == sorted(sections)
    assert f'<code id="replay">./heli regression {shlex.quote(str(bag))}</code>' in html
    assert '<th>timing mode</th><td>lockstep</td>' in html
    assert '<th>seeds</th><td>noise 1, disturbance 7</td>' in html
    # The gain change, with its old and new values, about when it was made (tick 500 of 2 ms).
    changes = [r for r in _table(html, 'parameter-changes')[1:] if r[1:3] == ['/rise_controller', 'k']]
    text = lambda values: '[' + ', '.join(f'{x:.6g}' for x in values) + ']'  # noqa: E731
    assert len(changes) == 1 and changes[0][3:] == [text(k), text([1.5 * x for x in k])], changes
    assert abs(float(changes[0][0]) - CHANGE_TICK * 0.002) < 0.01, changes
    # Lockstep: every command stamped with its measurement's time.
    streams = _table(html, 'streams')
    delay = next(r for r in streams if r[0] == 'measurement to command')
    assert delay[1:] == ['0.000'] * 4, streams


def test_realtime_page(realtime_bag, tmp_path):
    html = _review(realtime_bag, tmp_path)
    _check_self_contained(html)
    _check_summary_metrics(html, _reported_metrics(realtime_bag, tmp_path))
    assert f'<code id="replay">./heli regression {shlex.quote(str(realtime_bag))}</code>' in html
    assert '<th>timing mode</th><td>realtime</td>' in html
    # Every stamped stream of the loop has its statistics; the plant reports its refused commands by reason.
    topics = {r[0] for r in _table(html, 'streams') if len(r) == 7}
    assert {'/true_state', '/measured_state', '/reference', '/servo_command', '/rise_state'} <= topics
    refused = {(r[0], r[1]): r[2] for r in _table(html, 'refused-commands')[1:]}
    assert refused[('plant_simulator', 'unsigned')] == '0', refused
    timeline = _table(html, 'timeline')[1:]
    assert {'plant_simulator', 'rise_controller'} <= {r[1] for r in timeline}, timeline


def test_bad_bags_are_refused_in_one_line(tmp_path, capsys):
    folder = tmp_path / 'not_a_bag'
    folder.mkdir()
    (folder / 'notes.txt').write_text('no bag here\n')
    for path, problem in ((tmp_path / 'missing', 'no such file or directory'),
                          (folder, 'not a bag (no metadata.yaml, no .mcap file)')):
        out = tmp_path / 'out' / 'review.html'
        with pytest.raises(SystemExit) as exit_:
            review.main([str(path), '--out', str(out)])
        assert exit_.value.code == 2
        assert capsys.readouterr().err == f'error: {path}: {problem}\n'
        assert not (tmp_path / 'out').exists()
    assert not list(tmp_path.glob('*_review.html'))


def test_bad_bag_from_the_executable(tmp_path):
    from ament_index_python.packages import get_package_prefix
    exe = Path(get_package_prefix('heli_bags')) / 'lib' / 'heli_bags' / 'heli_review'
    missing = tmp_path / 'missing'
    proc = subprocess.run([str(exe), str(missing)], capture_output=True, text=True, timeout=60)
    assert (proc.returncode, proc.stderr) == (2, f'error: {missing}: no such file or directory\n')
    assert not list(tmp_path.iterdir())
