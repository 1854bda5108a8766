"""Record, read, report, regression-replay and replay bags of short lockstep runs of the stack.

Two recordings are shared by the tests of this module (each made once, by the first test needing it,
on that test's own DDS domain): `heli_run`'s default bag of a 3 s run, and a 3 s run recorded through
the harness with publish counters and a gain change in flight.
"""

import array
import json
import math
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from heli_bringup import run
from heli_offline.metrics import compute_metrics
from heli_offline.run_outputs import git_revision
from heli_offline.scenario import load_scenario
from heli_offline.trajectory import Trajectory
from heli_testing.bag_copies import copy_without
from heli_testing.recorded_flights import recorded_lockstep_stack

from heli_bags import regression
from heli_bags import report as bag_report
from heli_bags.msgtypes import STATE_TYPE, msg_dirs, type_hash
from heli_bags.reader import open_bag
from heli_bags.stack import read_stack_messages, read_trajectory

DURATION = 3.0
STACK_TOPICS = ['/true_state', '/measured_state', '/reference', '/servo_command', '/rise_state', '/clock']
_CACHE = {}
# The replay at rate 2 (test_replay_rate_start_selection_and_clock): |span of the publications - recorded span / 2|,
# s, a real-time figure (the player and the listener share this process). 2026-12-24, `./heli bench
# realtime_spread --runs 10` (10 runs, load average 2.1-5.8, host steal 0.0-0.1 %; docs/benchmarks/realtime_spread.md):
# 0.4-128.8 ms of the 0.999 s expected (22.3 and 128.8 ms in two runs, at most 4.4 ms in the others), the player at
# most 2.4-234.9 ms late. The lateness widens the check that follows from the player's schedule; this bound, 3x the
# largest, rounded down, caps it.
REPLAY_SPAN_ERROR_BOUND_S = 0.38


@pytest.fixture
def run_dir(ros_domain_id, tmp_path_factory):
    """Outputs of `heli_run --duration 3` (lockstep, one process): metrics.json, trajectory.npz, bag/."""
    if 'run' not in _CACHE:
        out = tmp_path_factory.mktemp('heli_run')
        assert run.main(['--duration', str(DURATION), '--out', str(out), '--domain-id', str(ros_domain_id),
                         '--no-figures']) == 0
        _CACHE['run'] = out
    return _CACHE['run']


@pytest.fixture
def counted_run(ros_domain_id, tmp_path_factory):
    """A 3 s lockstep run recorded in the harness, every publication of the stack counted; K changes
    to 1.5 K at tick 600 (a parameter set in flight, as a user would)."""
    if 'counted' not in _CACHE:
        from rclpy.parameter import Parameter
        path = tmp_path_factory.mktemp('counted') / 'bag'
        published = {}
        with recorded_lockstep_stack(path, ros_domain_id, DURATION) as (stack, recording):
            for node in stack.nodes:
                for pub in node.publishers:
                    def counting(msg, _publish=pub.publish, _topic=pub.topic_name):
                        published[_topic] = published.get(_topic, 0) + 1
                        _publish(msg)
                    pub.publish = counting
            k = stack.controller.loop.law.gains.k

            def change_gains(command, state, meas, ref):
                if state.tick == 600:
                    stack.controller.set_parameters([Parameter('k', value=(1.5 * k).tolist())])
            stack.controller.step_listeners.append(change_gains)
            assert stack.spin_until_done(wall_timeout=120.0)
            recording.close()
            info = {'plant_ticks': stack.plant.loop.control_tick, 'controller_ticks': stack.controller.loop.ticks,
                    'recorded': recording.counts(), 'published': published, 'k': k.tolist()}
        _CACHE['counted'] = (path, info)
    return _CACHE['counted']


def _metadata(bag):
    return yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


# ----- record --------------------------------------------------------------------------------------

def test_run_records_a_complete_bag_by_default(run_dir):
    bag = run_dir / 'bag'
    assert (bag / 'metadata.yaml').exists() and (bag / 'bag.mcap').exists()
    info = _metadata(bag)
    assert (info['version'], info['storage_identifier']) == (9, 'mcap')
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(STACK_TOPICS) <= set(topics)
    share = msg_dirs('heli_msgs')[0]
    for name, entry in topics.items():
        tm = entry['topic_metadata']
        assert tm['serialization_format'] == 'cdr' and entry['message_count'] > 0
        assert tm['type_description_hash'] == type_hash(tm['type']), name
        generated = share / (tm['type'].rsplit('/', 1)[-1] + '.json')
        if tm['type'].startswith('heli_msgs/') and generated.exists():
            hashes = json.loads(generated.read_text())['type_hashes']
            assert tm['type_description_hash'] == hashes[0]['hash_string'], 'differs from rosidl'
        offered = tm['offered_qos_profiles']
        assert offered, f'{name}: no offered QoS profile'
        if name in STACK_TOPICS:
            assert {q['reliability'] for q in offered} == {'reliable'}
            assert {q['durability'] for q in offered} == {'volatile'}
    custom = info['custom_data']
    scenario = load_scenario('paper', {'duration': DURATION})
    assert json.loads(custom['scenario']) == json.loads(json.dumps(scenario.describe(), default=list))
    assert json.loads(custom['seeds']) == {'noise': 1, 'disturbance': 7}
    assert custom['git_revision'] == git_revision() and custom['timing'] == 'lockstep'
    # Log times are simulated time: the first /clock is at 0, the span is the run's.
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert abs(info['duration']['nanoseconds'] / 1e9 - DURATION) < 0.01


def test_no_bag_option(ros_domain_id, tmp_path):
    assert run.main(['--duration', '0.1', '--out', str(tmp_path), '--domain-id', str(ros_domain_id),
                     '--no-figures', '--no-bag']) == 0
    assert (tmp_path / 'metrics.json').exists() and not (tmp_path / 'bag').exists()


def test_recorder_keeps_up_with_zero_drops(counted_run):
    """Every message the stack published during the run is in the bag (published vs recorded)."""
    path, info = counted_run
    published, recorded = info['published'], info['recorded']
    for topic in STACK_TOPICS:
        assert recorded.get(topic) == published.get(topic), (topic, published, recorded)
    for topic, n in published.items():
        if topic == '/diagnostics':
            assert recorded.get(topic, 0) == n, topic
    # /parameter_events: every event published during the run, and besides the declarations of the four
    # nodes' parameters at their construction (the recorder joins before them; not counted here).
    assert recorded['/parameter_events'] >= published.get('/parameter_events', 0) + 4
    with open_bag(path) as bag:
        assert {t: i.count for t, i in bag.topics.items()} == recorded
        msgs = read_stack_messages(bag, need_controller_state=True)
    assert len(msgs['rise_state']) == info['controller_ticks']
    assert len({m.tick for m in msgs['true_state']}) == info['plant_ticks'] + 1
    assert recorded['/parameter_events'] >= 1          # the gain change in flight


def test_independent_reader_checks_every_message(run_dir):
    """PyPI mcap + mcap-ros2-support decode every message; each equals rclpy's own deserialisation."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message

    from heli_bags.recorder import _message_class
    info = _metadata(run_dir / 'bag')
    expected = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
    types = {t['topic_metadata']['name']: t['topic_metadata']['type'] for t in info['topics_with_message_count']}
    counts = {}
    with open(run_dir / 'bag' / 'bag.mcap', 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == info['message_count']
        assert {s.name for s in summary.schemas.values()} == set(types.values())
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr' and 'offered_qos_profiles' in channel.metadata
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert schema.name == types[channel.topic]
            reference = deserialize_message(message.data, _message_class(schema.name))
            _assert_same(decoded, reference, channel.topic)
    assert counts == expected


def _assert_same(decoded, reference, where):
    fields = getattr(reference, 'get_fields_and_field_types', None)
    if fields is None:
        if isinstance(reference, (list, tuple, np.ndarray, array.array)):
            ref = list(reference)
            assert len(list(decoded)) == len(ref), where
            for i, (a, b) in enumerate(zip(decoded, ref)):
                _assert_same(a, b, f'{where}[{i}]')
        elif isinstance(reference, bytes) and len(reference) == 1 and isinstance(decoded, int):
            assert reference[0] == decoded, (where, decoded, reference)   # rclpy's `byte`: bytes of 1
        else:
            assert decoded == reference or (isinstance(reference, float) and math.isnan(reference)
                                            and math.isnan(decoded)), (where, decoded, reference)
        return
    for name in fields():
        _assert_same(getattr(decoded, name), getattr(reference, name), f'{where}.{name}')


# ----- report --------------------------------------------------------------------------------------

def test_report_equals_the_harness_metrics(run_dir, tmp_path):
    out = tmp_path / 'report'
    assert bag_report.main([str(run_dir / 'bag'), '--out', str(out)]) == 0
    mine = json.loads((out / 'metrics.json').read_text())
    harness = json.loads((run_dir / 'metrics.json').read_text())
    assert mine['metrics'] == harness['metrics']       # exact: every per-axis figure, bit for bit
    assert mine['scenario'] == harness['scenario']
    assert mine['run']['source'] == 'bag' and mine['run']['recorded_git_revision']
    for name in ('fig1_tracking.png', 'fig2_error.png', 'fig3_servo.png'):
        assert (out / name).stat().st_size > 10_000
    ours, theirs = Trajectory.load_npz(out / 'trajectory.npz'), Trajectory.load_npz(run_dir / 'trajectory.npz')
    for name in ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured'):
        assert np.array_equal(getattr(ours, name), getattr(theirs, name)), name


def test_report_window_and_units(run_dir, tmp_path):
    out = tmp_path / 'window'
    assert bag_report.main([str(run_dir / 'bag'), '--out', str(out), '--start', '1', '--end', '2.5',
                            '--units', 'rad']) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    harness = Trajectory.load_npz(run_dir / 'trajectory.npz').window(1.0, 2.5)
    assert doc['metrics'] == json.loads(json.dumps(compute_metrics(harness, 20.0)))
    assert doc['run']['window'] == [1.0, 2.5]
    assert (out / 'fig2_error.png').exists()


# ----- regression replay ---------------------------------------------------------------------------

def test_regression_is_exactly_zero_with_the_recorded_gains(run_dir, ros_domain_id):
    result = regression.run_regression(run_dir / 'bag', domain_id=ros_domain_id)
    assert result['ticks'] == int(DURATION * 500)
    assert result['max_abs_difference'] == {'delta_lon': 0.0, 'delta_lat': 0.0, 'delta_ped': 0.0}
    assert result['identical'] and result['t_first_s'] == 0.0


def test_regression_shows_a_gain_change(run_dir, ros_domain_id, capfd):
    # capfd, not capsys: the events executor enables faulthandler, which needs a real stderr.
    code = regression.main([str(run_dir / 'bag'), '--k', '5.6', '2.6', '9.5', '--domain-id',
                            str(ros_domain_id), '--tolerance', '1e-6'])
    out = capfd.readouterr().out
    assert code == 1
    assert 'gains given: K [5.6, 2.6, 9.5]' in out
    diffs = {line.split()[0]: float(line.split()[1]) for line in out.splitlines()
             if line.strip().startswith('delta_')}
    assert set(diffs) == {'delta_lon', 'delta_lat', 'delta_ped'} and all(d > 1e-3 for d in diffs.values())
    verdict = [line for line in out.splitlines() if line.startswith(('identical:', 'differs from t = '))]
    assert len(verdict) == 1 and verdict[0].startswith('differs from t = '), out


def test_regression_replays_a_gain_change_in_flight(counted_run, ros_domain_id):
    path, info = counted_run
    result = regression.run_regression(path, domain_id=ros_domain_id)
    assert result['gain_changes_replayed'] == 1 and result['identical'], result
    assert result['initial_gains']['k'] == info['k']


def test_regression_replays_the_law_the_bag_flew(ros_domain_id, tmp_path, capfd):
    """A super-twisting flight replays through a super-twisting controller: exactly zero at the recorded
    gains, a difference with another k1, and a gain of another law refused in one line."""
    out = tmp_path / 'st'
    assert run.main(['--duration', '1', '--out', str(out), '--domain-id', str(ros_domain_id), '--no-figures',
                     '--set', 'controller.law=super_twisting']) == 0
    result = regression.run_regression(out / 'bag', domain_id=ros_domain_id)
    assert result['law'] == 'super_twisting' and result['identical'] and result['ticks'] == 500
    assert list(result['initial_gains']) == ['k1', 'k2', 'k3', 'k4', 'windup_limit', 'd']
    assert bag_report.main([str(out / 'bag'), '--out', str(tmp_path / 'report'), '--no-figures']) == 0
    reported = json.loads((tmp_path / 'report' / 'metrics.json').read_text())
    assert reported['scenario']['law'] == 'super_twisting'
    assert reported['metrics'] == json.loads((out / 'metrics.json').read_text())['metrics']
    capfd.readouterr()
    code = regression.main([str(out / 'bag'), '--gain', 'k1', '1.0', '1.0', '1.0', '--domain-id',
                            str(ros_domain_id), '--tolerance', '1e-6'])
    text = capfd.readouterr().out
    assert code == 1 and 'law super_twisting, gains given: k1 [1.0, 1.0, 1.0]' in text, text
    with pytest.raises(SystemExit) as info:
        regression.main([str(out / 'bag'), '--k', '1', '2', '3', '--domain-id', str(ros_domain_id)])
    assert info.value.code == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert err[-1].endswith(f"gain k [1.0, 2.0, 3.0]: a gain of law rise; {out / 'bag'} flew law 'super_twisting' "
                            '(its gains: k1, k2, k3, k4, windup_limit, d)'), err


# ----- replay --------------------------------------------------------------------------------------

def test_replay_rate_start_selection_and_clock(run_dir, ros_domain_id):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from heli_msgs.msg import AttitudeReference, AttitudeState, ServoCommand

    from heli_bags.replay import ReplayNode

    bag = open_bag(run_dir / 'bag')
    start, rate = 1.0, 2.0
    start_ns = bag.start_ns + int(start * 1e9)
    expected = {}
    for topic, t, _ in bag.messages(topics=['/true_state', '/servo_command', '/clock'], start=start_ns):
        expected.setdefault(topic, []).append(t)
    contexts = [Context(), Context()]
    for ctx in contexts:
        rclpy.init(context=ctx, domain_id=ros_domain_id)
    try:
        listener = Node('replay_listener', context=contexts[0])
        got = []
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        def keep(topic):
            def on_message(msg, info):
                # The publication's source timestamp (system clock, ns): the player's timing, not the
                # listener's, which shares the machine (and this process) with the player.
                got.append((topic, info['source_timestamp'] * 1e-9, msg))
            return on_message
        for topic, cls in (('/true_state', AttitudeState), ('/servo_command', ServoCommand), ('/clock', Clock),
                           ('/reference', AttitudeReference)):
            listener.create_subscription(cls, topic, keep(topic), qos)
        executor = SingleThreadedExecutor(context=contexts[0])
        executor.add_node(listener)
        player = ReplayNode(bag, topics=['true_state', '/servo_command'], rate=rate, start=start, clock=True,
                            context=contexts[1])
        ready = threading.Event()

        def play():
            assert player.wait_for_subscribers(10.0)
            ready.set()
            player.play()
        thread = threading.Thread(target=play)
        thread.start()
        ready.wait(15.0)
        began = time.perf_counter()
        total = sum(len(v) for v in expected.values())
        deadline = began + 30.0
        while (thread.is_alive() or len(got) < total) and time.perf_counter() < deadline:
            executor.spin_once(timeout_sec=0.05)
        thread.join()
    finally:
        for ctx in contexts:
            rclpy.try_shutdown(context=ctx)
        bag.close()
    by_topic = {}
    for topic, wall, msg in got:
        by_topic.setdefault(topic, []).append((wall, msg))
    assert '/reference' not in by_topic                          # not selected
    assert {t: len(v) for t, v in by_topic.items()} == {t: len(v) for t, v in expected.items()}
    assert player.published == {t: len(v) for t, v in expected.items()}
    ticks = [m.tick for _, m in by_topic['/true_state']]
    assert ticks == sorted(ticks)                                # recorded order
    clocks = [m.clock.sec * 10 ** 9 + m.clock.nanosec for _, m in by_topic['/clock']]
    assert clocks == expected['/clock']                          # the recorded /clock, as recorded
    span = (expected['/true_state'][-1] - expected['/true_state'][0]) / 1e9 / rate
    walls = [w for w, _ in by_topic['/true_state']]
    # Recorded timing at rate 2: the player publishes no message before its due time and records how late
    # it was at worst (max_lateness), so the span of the publications (their source timestamps) is the
    # recorded span / 2, lengthened by at most that lateness (the last message late) or shortened by at
    # most that lateness (the first message late, the last on time).
    published = walls[-1] - walls[0]
    print(f'replay at rate {rate:g}: {span:.4f} s expected, published over {published:.4f} s (achieved rate '
          f'{rate * span / published:.4f}); player at most {player.max_lateness * 1e3:.1f} ms late')
    assert span - player.max_lateness - 1e-3 <= published <= span + player.max_lateness + 1e-3, (published, span)
    assert abs(published - span) <= REPLAY_SPAN_ERROR_BOUND_S, (published, span)


def test_replay_loops(run_dir, ros_domain_id):
    import rclpy
    from rclpy.context import Context

    from heli_bags.replay import ReplayNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    try:
        with open_bag(run_dir / 'bag') as bag:
            node = ReplayNode(bag, topics=['/reference'], rate=10.0, start=2.8, loop=True, context=ctx)
            per_pass = sum(1 for _ in bag.messages(topics=['/reference'], start=node.start_ns))
            counts = node.play(should_stop=lambda: node.loops >= 3)
    finally:
        rclpy.try_shutdown(context=ctx)
    assert node.loops == 3 and counts == {'/reference': 3 * per_pass}


# ----- bad input -----------------------------------------------------------------------------------

def _bad_bags(run_dir, tmp_path):
    src = run_dir / 'bag'
    truncated = tmp_path / 'truncated'
    shutil.copytree(src, truncated)
    mcap = truncated / 'bag.mcap'
    with open(mcap, 'r+b') as fh:
        fh.truncate(mcap.stat().st_size // 2)
    noise = tmp_path / 'noise'
    shutil.copytree(src, noise)
    (noise / 'bag.mcap').write_bytes(np.random.default_rng(3).bytes(200_000))
    no_command = copy_without(src, tmp_path / 'no_command', drop={'/servo_command'})
    wrong_type = copy_without(src, tmp_path / 'wrong_type', retype=('/servo_command', STATE_TYPE,
                                                                     '/measured_state'))
    return {
        'truncated': (truncated, f'{mcap}: truncated or not closed'),
        'random bytes': (noise, f"{noise / 'bag.mcap'}: not an MCAP file"),
        'no servo_command': (no_command, f'{no_command}: no messages on /servo_command'),
        'wrong type': (wrong_type, f'{wrong_type}: topic /servo_command holds heli_msgs/msg/AttitudeState, '
                                   'expected heli_msgs/msg/ServoCommand'),
    }


def test_bad_bags_give_one_line_errors(run_dir, tmp_path, capsys):
    for what, (path, message) in _bad_bags(run_dir, tmp_path).items():
        with pytest.raises(SystemExit) as exit_:
            bag_report.main([str(path), '--out', str(tmp_path / 'out'), '--no-figures'])
        err = capsys.readouterr().err
        assert exit_.value.code == 2, what
        assert err.startswith(f'error: {message}'), (what, err)
        assert err.count('\n') == 1 and 'Traceback' not in err, (what, err)


def test_bad_bag_from_the_executables(run_dir, tmp_path):
    """The installed executables: one line, status 2, no traceback (truncated bag; missing topic)."""
    from ament_index_python.packages import get_package_prefix
    bags = _bad_bags(run_dir, tmp_path)
    lib = Path(get_package_prefix('heli_bags')) / 'lib' / 'heli_bags'
    for exe, (path, message) in (('heli_report', bags['truncated']), ('heli_regression', bags['wrong type']),
                                 ('heli_replay', bags['random bytes'])):
        proc = subprocess.run([str(lib / exe), str(path)], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, (exe, proc.stderr)
        assert proc.stderr.startswith(f'error: {message}') and proc.stderr.count('\n') == 1, (exe, proc.stderr)


def test_recover_flag_of_the_bag_tools(run_dir, tmp_path, capfd, ros_domain_id):
    """A bag cut in half (a recorder killed, a disk full): heli_report and heli_regression refuse it, naming
    --recover; with --recover they read its complete chunks: the report holds the recovered ticks, a
    prefix of the run, and the regression recomputes every recovered command exactly."""
    path, message = _bad_bags(run_dir, tmp_path)['truncated']
    with open_bag(path, recover=True) as bag:
        assert bag.recovered and bag.recovered_chunks >= 1
        recovered = read_trajectory(bag)
    full = np.load(run_dir / 'trajectory.npz')
    assert 0 < len(recovered.t) < len(full['t'])
    np.testing.assert_array_equal(recovered.delta, full['delta'][:len(recovered.t)])

    for tool in (bag_report, regression):
        with pytest.raises(SystemExit) as exit_:
            tool.main([str(path), '--out', str(tmp_path / 'refused')] if tool is bag_report else [str(path)])
        err = capfd.readouterr().err
        assert exit_.value.code == 2 and err.startswith(f'error: {message}') and '--recover' in err, (tool, err)

    out = tmp_path / 'report'
    assert bag_report.main([str(path), '--recover', '--no-figures', '--out', str(out)]) == 0
    captured = capfd.readouterr()
    assert captured.err.startswith('warning: ') and 'recovered' in captured.err, captured.err
    assert json.loads((out / 'metrics.json').read_text())['metrics']['samples'] == len(recovered.t)

    diff = tmp_path / 'diff.json'
    assert regression.main([str(path), '--recover', '--domain-id', str(ros_domain_id), '--json', str(diff)]) == 0
    result = json.loads(diff.read_text())
    assert result['bag_note'] and 'recovered' in result['bag_note']
    assert all(v == 0.0 for v in result['max_abs_difference'].values()), result['max_abs_difference']

def test_regression_replays_the_anti_windup_limit_the_bag_flew(ros_domain_id, tmp_path, capfd):
    """The internals carry windup_limit: a flight with the anti-windup on replays exactly at its recorded
    limit, and the same flight replayed with the limit off differs (the limit held the integrators)."""
    out = tmp_path / 'aw'
    limit = [0.02, 0.02, 0.05]
    assert run.main(['--duration', '1', '--out', str(out), '--domain-id', str(ros_domain_id), '--no-figures',
                     '--set', f'controller.windup_limit={limit}']) == 0
    result = regression.run_regression(out / 'bag', domain_id=ros_domain_id)
    assert result['identical'] and result['ticks'] == 500, result
    assert result['initial_gains']['windup_limit'] == limit, result['initial_gains']
    capfd.readouterr()
    code = regression.main([str(out / 'bag'), '--gain', 'windup_limit', '0', '0', '0', '--domain-id',
                            str(ros_domain_id), '--tolerance', '1e-9'])
    text = capfd.readouterr().out
    assert code == 1 and 'windup_limit [0.0, 0.0, 0.0]' in text and 'differs from' in text, text
