"""heli_review: the flight-review page of a lockstep bag (with a gain change in flight), of a real-time bag
and of a lockstep bag whose recorder was killed in flight (read with --recover); its one-line refusals of
a path that is no bag and of the killed bag without --recover.

The data the page embeds are checked against the bag, read here with rclpy's deserializer: the figures'
plotly traces (time axis, reference, true attitude, e1, servo commands, every float as the page holds it,
and the decimation of a flight longer than MAX_POINTS), the stream table (message counts against the
bag's own, statistics to the page's 3 decimals) and the refused-command counters against the last
/diagnostics reports. Edited copies of the real-time bag check what the page must follow where a nearby
choice is wrong: the reference a command names, the time of a crash, the last report of a node.

Each bag is made once, by the first test needing it, on that test's own DDS domain (2 s runs; the
real-time one is conftest.py's, shared with test_bag_realtime.py).
"""

import base64
import html as html_lib
import json
import math
import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from heli_offline.metrics import AXES, SERVOS
from heli_testing.recorded_flights import recorded_lockstep_stack

from heli_bags import report as bag_report
from heli_bags import review
from heli_bags.reader import open_bag

DURATION = 2.0
CHANGE_TICK = 500
_CACHE = {}


@pytest.fixture
def gain_change_bag(ros_domain_id, tmp_path_factory):
    """A 2 s lockstep flight recorded in the harness; K becomes 1.5 K at tick 500. Returns (bag, K)."""
    if 'lockstep' not in _CACHE:
        from rclpy.parameter import Parameter
        path = tmp_path_factory.mktemp('review_lockstep') / 'bag'
        with recorded_lockstep_stack(path, ros_domain_id, DURATION) as (stack, recording):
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


# ----- the page's data against the bag ------------------------------------------------------------------

DEG = 180.0 / math.pi     # the page's degrees, by the same expression as review.figures
KILL_TICK = 700


def _plots(html):
    """Each figure of the page as (data, layout): the JSON arguments of its Plotly.newPlot(id, data, layout,
    config) call, in page order."""
    decoder = json.JSONDecoder()
    comma = re.compile(r'\s*,\s*')
    plots = []
    for call in re.finditer(r'Plotly\.newPlot\(\s*', html):
        pos, args = call.end(), []
        for _ in range(3):
            value, pos = decoder.raw_decode(html, pos)
            args.append(value)
            pos = comma.match(html, pos).end()
        plots.append((args[1], args[2]))
    return plots


def _array(value):
    """A plotly array as numpy: a typed array ({'dtype': 'f8', 'bdata': base64 of the little-endian numbers},
    how plotly writes numpy arrays: every float exactly) or a plain JSON list."""
    if isinstance(value, dict):
        a = np.frombuffer(base64.b64decode(value['bdata']), dtype=np.dtype(value['dtype']).newbyteorder('<'))
        return a.reshape([int(n) for n in str(value['shape']).split(',')]) if 'shape' in value else a
    return np.asarray(value, dtype=float)


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _decoded(bag, topic):
    """(log time ns, message) of every message on `topic`, decoded by rclpy (not by heli_bags' typestore)."""
    from rclpy.serialization import deserialize_message
    from rosidl_runtime_py.utilities import get_message
    cls = get_message(bag.topics[topic].msgtype)
    return [(log_ns, deserialize_message(data, cls)) for _, log_ns, data in bag.messages(topics=[topic])]


def _bag_loop(path, recover=False):
    """The flight's control ticks read from the bag's messages here, by the rules the page documents: one
    tick per distinct command (retransmissions dropped), in stamp order, with the true state (status 0) of
    the tick its measurement names, that measurement and the reference its reference_stamp names; in
    lockstep only the commands the plant applied (the state of the next tick exists: none of these flights
    crashes). t: the command's stamp in s (realtime: since the first tick's, `start`). Arrays, one row per
    tick."""
    with open_bag(path, recover=recover) as bag:
        timing = bag.custom_data['timing']
        msgs = {topic: [m for _, m in _decoded(bag, topic)]
                for topic in ('/true_state', '/measured_state', '/reference', '/servo_command')}
    if timing == 'lockstep':
        assert all(m.status == 0 for m in msgs['/true_state']), 'a crashed lockstep flight: another rule'
    true, meas, refs = {}, {}, {}
    for m in msgs['/true_state']:
        if m.status == 0:
            true.setdefault(m.tick, m)
    for m in msgs['/measured_state']:
        meas.setdefault((m.tick, _ns(m.header.stamp)), m)
    for r in msgs['/reference']:
        refs.setdefault(_ns(r.header.stamp), r)
    rows, seen = [], set()
    for c in sorted(msgs['/servo_command'], key=lambda c: (_ns(c.header.stamp), c.measurement_tick)):
        key = (_ns(c.header.stamp), c.measurement_tick, _ns(c.measurement_stamp))
        if key in seen:
            continue
        seen.add(key)
        tick = c.measurement_tick
        if timing == 'lockstep':
            assert _ns(c.header.stamp) == _ns(c.measurement_stamp) == _ns(c.reference_stamp)
            if tick + 1 not in true:
                continue
        state, m, r = true.get(tick), meas.get((tick, _ns(c.measurement_stamp))), refs.get(_ns(c.reference_stamp))
        if state is None or m is None or r is None:
            continue
        rows.append((c.header.stamp.sec + c.header.stamp.nanosec * 1e-9, state.eta[:3], m.eta[:3], r.eta_r,
                     (c.delta_lon, c.delta_lat, c.delta_ped)))
    t = np.array([row[0] for row in rows])
    loop = {'t': t - t[0] if timing == 'realtime' else t, 'start': t[0] if timing == 'realtime' else 0.0}
    for i, name in enumerate(('eta', 'eta_measured', 'eta_r', 'delta'), start=1):
        loop[name] = np.array([row[i] for row in rows], dtype=float)
    return loop


def _check_figures(html, loop, stride=1):
    """Figures 1-3 of the page hold exactly the bag's ticks (every `stride`-th, from the first): the time
    axis, the reference and true attitude, e1 = reference - true attitude (both in degrees) and the servo
    commands, each axis in its own subplot; and they are not the measured attitude."""
    plots = _plots(html)
    t = loop['t'][::stride]
    expected = [('Fig. 1: attitude and reference', [('reference', loop['eta_r'] * DEG), ('actual', loop['eta'] * DEG)],
                 AXES, 'deg'),
                ('Fig. 2: tracking error e1', [('e1', (loop['eta_r'] - loop['eta']) * DEG)], AXES, 'deg'),
                ('Fig. 3: servo inputs', [('delta', loop['delta'])], SERVOS, 'servo units')]
    assert len(plots) == len(expected)
    for (data, layout), (title, series, labels, unit) in zip(plots, expected):
        assert layout['title']['text'].startswith(title), layout['title']
        assert len(data) == len(labels) * len(series)
        traces = iter(data)
        for i, label in enumerate(labels):
            suffix = '' if i == 0 else str(i + 1)
            assert layout[f'yaxis{suffix}']['title']['text'] == f'{label} [{unit}]'
            for name, values in series:
                trace = next(traces)
                assert (trace['name'], trace['xaxis'], trace['yaxis']) == (name, f'x{suffix}', f'y{suffix}')
                x, y = _array(trace['x']), _array(trace['y'])
                assert x.dtype == y.dtype == np.float64
                assert np.array_equal(x, t), (title, label, name)
                assert np.array_equal(y, values[::stride, i]), (title, label, name)
    # The attitude drawn is the true one: the measured attitude (noisy) is another, in every axis.
    actual = plots[0][0][1::2]
    e1 = plots[1][0]
    for i in range(len(AXES)):
        assert not np.array_equal(_array(actual[i]['y']), loop['eta_measured'][::stride, i] * DEG), AXES[i]
        assert not np.array_equal(_array(e1[i]['y']), (loop['eta_r'] - loop['eta_measured'])[::stride, i] * DEG)
    return plots


def _streams(html):
    """The stream table as {topic: {'count': n, what: [mean, p50, p99, max] or ['one message only']}}."""
    streams, topic = {}, None
    for row in _table(html, 'streams')[1:]:
        if row[0].startswith('/'):
            topic = row[0]
            streams[topic] = {'count': int(row[1])}
            row = row[2:]
        streams[topic][row[0]] = row[1:]
    return streams


def _stats_text(values_ns):
    """mean, p50, p99, max in ms as the page writes them (3 decimals), by the same arithmetic."""
    if len(values_ns) == 0:
        return ['one message only']
    a = np.asarray(values_ns, dtype=float) * 1e-6
    return [f'{x:.3f}' for x in (a.mean(), np.percentile(a, 50), np.percentile(a, 99), a.max())]


def _check_streams(html, path, counts, recover=False):
    """The stream table: every stamped topic of the bag but /diagnostics, each with `counts[topic]`
    messages (the bag's own count, read by the caller), and its statistics from the header stamps and
    log times decoded here."""
    streams = _streams(html)
    unstamped = {'/clock', '/parameter_events', '/diagnostics'}
    with open_bag(path, recover=recover) as bag:
        assert set(streams) == set(bag.topics) - unstamped, sorted(streams)
        for topic, row in streams.items():
            msgs = _decoded(bag, topic)
            assert row['count'] == counts[topic] == len(msgs), (topic, row['count'], counts[topic])
            stamps = np.array([_ns(m.header.stamp) for _, m in msgs], dtype=np.int64)
            logs = np.array([log_ns for log_ns, _ in msgs], dtype=np.int64)
            assert row['stamp period'] == _stats_text(np.diff(stamps)), topic
            assert row['log period'] == _stats_text(np.diff(logs)), topic
            assert row['log lag'] == _stats_text(logs - stamps), topic
            if topic == '/servo_command':
                delays = [_ns(m.header.stamp) - _ns(m.measurement_stamp) for _, m in msgs]
                assert row['measurement to command'] == _stats_text(delays)
    return streams


def _metadata_counts(path):
    """Messages per topic as the closed bag's metadata.yaml counts them."""
    info = yaml.safe_load((Path(path) / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {e['topic_metadata']['name']: e['message_count'] for e in info['topics_with_message_count']}


def _last_diagnostics(path):
    """{node: {key: value}} of each node's last status on /diagnostics, decoded here ({} without any)."""
    with open_bag(path) as bag:
        last = {}
        for _, array in _decoded(bag, '/diagnostics') if '/diagnostics' in bag.topics else ():
            for status in array.status:
                last[status.name] = {kv.key: kv.value for kv in status.values}
    return last


def _check_refusals(html, last):
    """The refused-command table is each node's 'refused commands' counters at its last report, reason by
    reason; the last-values tables hold every node's last report, its other refusal counters included.
    `last`: {} for a bag without /diagnostics. Returns the table's rows."""
    expected = [[node, key[len('refused commands'):].strip(' :()'), value] for node, values in sorted(last.items())
                for key, value in values.items() if key.startswith('refused commands')]
    if not expected:
        assert "No refused-command counter in the bag's diagnostics" in html and 'refused-commands' not in html
        assert bool(last) == ('<details>' in html)
        if not last:
            assert '(no /diagnostics recorded).' in html
            return []
    else:
        assert _table(html, 'refused-commands')[1:] == expected
    details = re.search(r'<details>(.*?)</details>', html, re.S).group(1)
    shown = {}
    for table in re.findall(r'<table>(.*?)</table>', details, re.S):
        rows = [[html_lib.unescape(re.sub(r'<[^>]+>', '', cell).strip())
                 for cell in re.findall(r'<t[dh][^>]*>(.*?)</t[dh]>', row, re.S)]
                for row in re.findall(r'<tr[^>]*>(.*?)</tr>', table, re.S)]
        shown[rows[0][0]] = dict(rows[1:])
    assert shown == last
    return expected


def test_lockstep_page_data_are_the_bag(gain_change_bag, tmp_path):
    bag, _ = gain_change_bag
    html = _review(bag, tmp_path)
    loop = _bag_loop(bag)
    assert len(loop['t']) == DURATION * 500       # ticks 0 .. 999 of 2 ms, each applied
    assert np.allclose(loop['t'], np.arange(1000) * 0.002, rtol=0, atol=1e-12)
    _check_figures(html, loop)
    assert 'id="decimation"' not in html
    assert '<tr id="recovery"><th>bag closed</th><td>yes</td></tr>' in html
    _check_streams(html, bag, _metadata_counts(bag))
    # A 2 s lockstep flight is usually over before the nodes' first report (once a wall second).
    _check_refusals(html, _last_diagnostics(bag))


def test_a_flight_longer_than_max_points_is_drawn_every_nth_tick(gain_change_bag, tmp_path, monkeypatch):
    bag, _ = gain_change_bag
    monkeypatch.setattr(review, 'MAX_POINTS', 300)    # 1000 ticks: one in ceil(1000 / 300) = 4, 250 points
    html = _review(bag, tmp_path)
    _check_figures(html, _bag_loop(bag), stride=4)
    assert ('<p class="note" id="decimation">One control tick in 4 is drawn (250 of the flight\'s 1000, from the '
            'first).</p>') in html


def test_realtime_page_data_are_the_bag(realtime_bag, tmp_path):
    html = _review(realtime_bag, tmp_path)
    loop = _bag_loop(realtime_bag)
    assert len(loop['t']) > 500 and loop['t'][0] == 0.0
    _check_figures(html, loop)
    _check_streams(html, realtime_bag, _metadata_counts(realtime_bag))
    assert any(row[0] == 'plant_simulator' for row in _check_refusals(html, _last_diagnostics(realtime_bag)))


# ----- a recording killed in flight -----------------------------------------------------------------------

@pytest.fixture
def killed_bag(ros_domain_id, tmp_path_factory):
    """A 2 s lockstep flight whose recorder dies at tick KILL_TICK as a SIGKILLed process does: from then on
    it writes nothing, neither its pending chunk nor the MCAP summary and footer nor the final metadata.yaml.
    A SIGKILL leaves what the process had written to the file; checked here to be every byte the writer had
    given it (it flushes each chunk as it closes it and writes nothing to the file between chunks), so the
    file is the one a kill at that tick leaves."""
    if 'killed' not in _CACHE:
        path = tmp_path_factory.mktemp('review_killed') / 'bag'
        killed = {}
        with recorded_lockstep_stack(path, ros_domain_id, DURATION) as (stack, recording):
            def kill(command, meas, ref):
                if meas.tick == KILL_TICK and not killed:
                    node = recording.node
                    node.closed = True        # its callbacks, timer and close write nothing more
                    storage = node.writer.storage
                    killed.update(given=storage.bio.tell(), in_file=os.fstat(storage.bio.fileno()).st_size)
                    storage.bio.close()
            stack.controller.loop.command_listeners.append(kill)
            assert stack.spin_until_done(wall_timeout=120.0)
        assert killed and killed['given'] == killed['in_file'], killed
        _CACHE['killed'] = path
    return _CACHE['killed']


def _chunk_counts(mcap):
    """(messages per topic, chunks) of the complete chunks of an MCAP file that ends without its summary,
    read record by record here; the file must end just after its last complete record."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk
    topics, counts, chunks = {}, {}, 0
    with open(mcap, 'rb') as fh:
        with pytest.raises(EndOfFile):
            for record in StreamReader(fh, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    chunks += 1
                    for rec in breakup_chunk(record):
                        if isinstance(rec, Channel):
                            topics[rec.id] = rec.topic
                        elif isinstance(rec, Message):
                            counts[topics[rec.channel_id]] = counts.get(topics[rec.channel_id], 0) + 1
    return counts, chunks


def _recovery_row(messages, chunks, kept_bytes, size):
    return ('<tr id="recovery"><th>bag closed</th><td><span class="diverged">no</span>: the file ends without the '
            'MCAP summary and footer (a recording killed or cut short); read with <code>--recover</code>, keeping '
            f"the {messages} messages of its {chunks} complete chunks ({kept_bytes} of the file's {size} bytes)"
            '</td></tr>')


def test_a_killed_recording_is_refused_without_recover_and_reviewed_with_it(killed_bag, tmp_path, capsys):
    mcap = killed_bag / 'bag.mcap'
    size = mcap.stat().st_size
    counts, chunks = _chunk_counts(mcap)
    assert chunks >= 4
    # The final metadata.yaml was never written: the one of the bag's start (its topics, no counts) is.
    assert set(_metadata_counts(killed_bag).values()) == {0}

    out = tmp_path / 'refused' / 'review.html'
    with pytest.raises(SystemExit) as exit_:
        review.main([str(killed_bag), '--out', str(out)])
    assert exit_.value.code == 2
    assert capsys.readouterr().err == (f'error: {mcap}: truncated or not closed (no MCAP footer at the end); retry '
                                       'with --recover to read its complete chunks\n')
    assert not out.parent.exists()

    out = tmp_path / 'page' / 'review.html'
    assert review.main([str(killed_bag), '--recover', '--out', str(out)]) == 0
    with open_bag(killed_bag, recover=True) as bag:
        note = bag.note
    assert capsys.readouterr().err == f'warning: {note}\n'
    html = out.read_text(encoding='utf-8')
    assert _recovery_row(sum(counts.values()), chunks, size, size) in html
    loop = _bag_loop(killed_bag, recover=True)
    # The flight up to the last complete chunk before the kill.
    assert 100 < len(loop['t']) < KILL_TICK and loop['t'][-1] < KILL_TICK * 0.002
    _check_figures(html, loop)
    _check_streams(html, killed_bag, counts, recover=True)

    # Killed while writing a chunk: the partial record after the last complete one is left out, the rest
    # is read as before (the first chunk's first half stands for the interrupted write).
    torn = tmp_path / 'torn'
    shutil.copytree(killed_bag, torn)
    data = mcap.read_bytes()
    first = 8 + 9 + int.from_bytes(data[9:17], 'little')      # past the magic and the Header record
    assert data[first] == 0x06                                  # a Chunk record
    partial = data[first:first + 9 + int.from_bytes(data[first + 1:first + 9], 'little') // 2]
    with open(torn / 'bag.mcap', 'ab') as fh:
        fh.write(partial)
    out = tmp_path / 'torn_page' / 'review.html'
    assert review.main([str(torn), '--recover', '--out', str(out)]) == 0
    torn_html = out.read_text(encoding='utf-8')
    assert _recovery_row(sum(counts.values()), chunks, size, size + len(partial)) in torn_html
    assert [data for data, _ in _plots(torn_html)] == [data for data, _ in _plots(html)]
    assert _streams(torn_html) == _streams(html)


# ----- edited copies of the real-time bag: what the page must follow ------------------------------------

def _edited_copy(src, dst, edit):
    """A copy of bag `src` (custom data, topics, messages in order) in which each message is replaced by the
    (topic, log time ns, CDR bytes) list that edit(topic, log_ns, data) returns."""
    from heli_bags.writer import BagWriter
    with open_bag(src) as bag:
        writer = BagWriter(dst, custom_data=bag.custom_data)
        conns = {topic: writer.add_connection(topic, info.msgtype) for topic, info in bag.topics.items()}
        for topic, log_ns, data in bag.messages():
            for name, t, d in edit(topic, log_ns, data):
                writer.write(conns[name], t, d)
        writer.close()
    return Path(dst)


def test_realtime_page_draws_the_reference_each_command_names_and_the_crash_on_its_time_axis(realtime_bag,
                                                                                            tmp_path):
    """In real time a command's reference is the one its reference_stamp names, the newest the controller
    had accepted; a newer one stamped before the command (received after it) is not it. The copy adds such
    a reference before one command, and marks the last true state crashed: the divergence is drawn and
    written at its time since the start, as the figures' time axis."""
    from rclpy.serialization import deserialize_message, serialize_message

    from heli_msgs.msg import AttitudeReference, AttitudeState
    with open_bag(realtime_bag) as bag:
        commands = _decoded(bag, '/servo_command')
        refs = {_ns(r.header.stamp): r for _, r in _decoded(bag, '/reference')}
        last_state = _decoded(bag, '/true_state')[-1][0]
    target = commands[len(commands) // 2][1]
    cmd_ns, named_ns = _ns(target.header.stamp), _ns(target.reference_stamp)
    assert named_ns in refs and named_ns < cmd_ns - 1
    newer = deserialize_message(serialize_message(refs[named_ns]), AttitudeReference)
    newer.header.stamp.sec, newer.header.stamp.nanosec = divmod(cmd_ns - 1, 1_000_000_000)
    newer.eta_r = [x + 0.01 for x in newer.eta_r]
    crash = {}

    def edit(topic, log_ns, data):
        if topic == '/servo_command' and log_ns == commands[len(commands) // 2][0] and \
                _ns(deserialize_message(data, type(target)).header.stamp) == cmd_ns:
            return [('/reference', log_ns, serialize_message(newer)), (topic, log_ns, data)]
        if topic == '/true_state' and log_ns == last_state:
            state = deserialize_message(data, AttitudeState)
            state.status = 1
            crash['ns'] = _ns(state.header.stamp)
            return [(topic, log_ns, serialize_message(state))]
        return [(topic, log_ns, data)]
    copy = _edited_copy(realtime_bag, tmp_path / 'edited', edit)
    html = _review(copy, tmp_path)
    loop = _bag_loop(copy)
    plots = _check_figures(html, loop)
    # The target command's tick: the named reference is drawn, not the newer one.
    target_t = target.header.stamp.sec + target.header.stamp.nanosec * 1e-9 - loop['start']
    j = int(np.flatnonzero(loop['t'] == target_t)[0])
    drawn = [_array(trace['y'])[j] for trace in plots[0][0][0::2]]
    assert drawn == [x * DEG for x in refs[named_ns].eta_r] != [x * DEG for x in newer.eta_r]
    # The crash: at its stamp's time since the first tick, at the flight's end (its last state).
    assert 'ns' in crash
    crash_t = crash['ns'] / 1e9 - loop['start']
    assert abs(crash_t - loop['t'][-1]) < 0.1, (crash_t, loop['t'][-1])
    assert f'DIVERGED (crash) at t = {crash_t:.3f} s' in html
    for _, layout in plots:
        lines = [(s['x0'], s['x1']) for s in layout['shapes']]
        assert len(lines) == 3 and all(abs(x0 - crash_t) < 1e-6 and x1 == x0 for x0, x1 in lines), lines


def test_realtime_page_refusals_are_the_last_reported(realtime_bag, tmp_path):
    """The plant's refused-command counters as it last reported them, not its first report nor a sum: the
    copy gives each of its reports (each written twice, so that there are several) growing counts."""
    from diagnostic_msgs.msg import DiagnosticArray, KeyValue
    from rclpy.serialization import deserialize_message, serialize_message
    reports = []

    def edit(topic, log_ns, data):
        if topic != '/diagnostics':
            return [(topic, log_ns, data)]
        out = []
        for k in range(2):
            array = deserialize_message(data, DiagnosticArray)
            for status in array.status:
                if status.name == 'plant_simulator':
                    reports.append(log_ns + k)
                    n = len(reports)
                    counts = {'refused commands: unsigned': str(10 * n), 'refused commands (malformed)': str(n)}
                    status.values = [KeyValue(key=kv.key, value=counts.get(kv.key, kv.value)) for kv in status.values]
            out.append((topic, log_ns + k, serialize_message(array)))
        return out
    copy = _edited_copy(realtime_bag, tmp_path / 'edited', edit)
    html = _review(copy, tmp_path)
    last = _last_diagnostics(copy)
    n = len(reports)
    assert n >= 2 and last['plant_simulator']['refused commands: unsigned'] == str(10 * n)
    refused = {(r[0], r[1]): r[2] for r in _check_refusals(html, last)}
    plant = (refused[('plant_simulator', 'unsigned')], refused[('plant_simulator', 'malformed')])
    assert plant == (str(10 * n), str(n)), refused
