"""The live Foxglove server in a lockstep run, seen by a client speaking Foxglove's WebSocket protocol.

One short run (3 simulated s of the paper's scenario, recorded as `./heli run` records it) with the server
on a free port, and a client (the `websockets` package) that subscribes to every channel the server
advertises and decodes the binary messageData frames (opcode 1, subscription id, log time, payload):
- the streams and the poses are the bag's own bytes at the same stamps, and e1 is the bag's reference less
  its true state;
- the shipped layout reads only topics the server serves and, but for the live-only e1, the bag holds;
- a port in use is one line naming host and port, from the node's executable and from `heli_run --live`;
- all of it again for a client that offers only the older subprotocol name (Foxglove Studio 1.x), through
  heli_viz.subprotocol_bridge; the server alone refuses that client.
"""

import json
import os
import socket
import subprocess
from pathlib import Path

import pytest

from heli_bags import LAW_STATE_TOPIC_TYPES, open_bag
from heli_bags.recorder import BagRecording
from heli_bringup.harness import run_stack
from heli_offline.scenario import load_scenario
from heli_runtime.wire import decode_controller_state, decode_reference, decode_state, serialized_stamp_ns
from heli_testing.domains import claim_domain
from heli_testing.foxglove_client import SUBPROTOCOLS, Client, free_port

from heli_viz import channels as ch
from heli_viz import layout
from heli_viz.live import LiveServer
from heli_viz.subprotocol_bridge import LEGACY_SUBPROTOCOL, BridgeThread

DURATION = 3.0
EXECUTABLE = Path(__file__).resolve().parents[3] / 'install' / 'heli_viz' / 'lib' / 'heli_viz' / 'heli_foxglove'


@pytest.fixture(scope='module', params=['sdk client', 'Foxglove 1.x client via the bridge'])
def live_run(request, tmp_path_factory):
    """One run with one client: one that offers the server's subprotocol names, or one that offers only the
    older name (Foxglove Studio 1.x) and reaches the server through heli_viz.subprotocol_bridge."""
    domain, handle = claim_domain()
    bridge = None
    try:
        port = free_port()
        if request.param == 'sdk client':
            client = Client(f'ws://127.0.0.1:{port}')
        else:
            bridge = BridgeThread(f'ws://127.0.0.1:{port}', port=0, log=lambda text: None)
            bridge.start()
            client = Client(f'ws://127.0.0.1:{bridge.started()}', subprotocols=[LEGACY_SUBPROTOCOL])
        client.start()
        scenario = load_scenario('paper')
        recording = BagRecording(tmp_path_factory.mktemp('live') / 'bag', scenario, 'lockstep')
        # No wall-time limit: every 25 Hz period of the run, whatever the machine's speed.
        server = LiveServer(port=port, wait_for_client=30.0, max_wall_rate=0.0)
        traj = run_stack(scenario, duration=DURATION, domain_id=domain,
                         extra_nodes=[*server.extra_nodes(), *recording.extra_nodes()])
        recording.close()
        client.join(30.0)
    finally:
        handle.close()
        if bridge is not None:
            bridge.stop()
    if bridge is not None:
        assert client.subprotocol == LEGACY_SUBPROTOCOL and bridge.bridge.clients >= 1
    assert client.error is None, repr(client.error)
    with open_bag(recording.path) as bag:
        topics = {t.name if hasattr(t, 'name') else t for t in bag.topics}
        recorded = {}
        for topic, _, data in bag.messages(['/true_state', '/reference', '/pose', '/reference_pose',
                                            '/servo_command']):
            recorded.setdefault(topic, {})[serialized_stamp_ns(data)] = data
    return client, traj, topics, recorded


def _stamp(header):
    return header['stamp']['sec'] * 1_000_000_000 + header['stamp']['nanosec']


def test_a_client_gets_every_channel_and_the_bag_s_values(live_run):
    client, traj, _, bag = live_run
    assert traj.meta['completed'] and client.subprotocol in SUBPROTOCOLS and client.server_info['name'] == 'heli'
    advertised = {c['topic'] for c in client.channels.values()}
    assert advertised == {'/' + s.topic.lstrip('/') for s in ch.channel_specs(LAW_STATE_TOPIC_TYPES)}
    # The stack's streams and poses: the bag's own bytes at the same stamps, thinned from 500 (poses 50) to
    # 25 Hz; the log time is the stamp.
    for topic in ('/true_state', '/reference', '/servo_command', '/pose', '/reference_pose'):
        received = client.messages.get(topic, [])
        assert abs(len(received) - DURATION * 25) <= 2, (topic, len(received))
        for log_time, payload in received:
            assert serialized_stamp_ns(payload) == log_time and payload == bag[topic][log_time], topic
    states = client.messages['/true_state']
    errors = client.json('/tracking_error')
    # Each state's, but perhaps the last one's: the run can end before that state's reference is delivered.
    assert [t for t, _ in errors] == [t for t, _ in states][:len(errors)] and len(errors) >= len(states) - 1
    for _, payload in errors:
        stamp = _stamp(payload['header'])
        eta, eta_r = decode_state(bag['/true_state'][stamp]).eta, decode_reference(bag['/reference'][stamp]).eta_r
        assert payload['e1'] == [float(r - a) for r, a in zip(eta_r, eta)]
    assert client.messages.get('/parameter_events')
    assert list(decode_controller_state(client.messages['/rise_state'][-1][1]).k) == [2.8, 1.3, 4.75]


def test_the_layout_reads_what_the_server_serves_and_the_bag_holds(live_run):
    client, _, bag_topics, _ = live_run
    assert layout.LAYOUT_FILE.read_text(encoding='utf-8') == layout.layout_text(), \
        'stale layout: run python -m heli_viz.layout'
    wanted = layout.topics(json.loads(layout.LAYOUT_FILE.read_text(encoding='utf-8')))
    assert {'/true_state', '/reference', '/pose', '/reference_pose', '/servo_command', '/rise_state',
            '/tracking_error', '/diagnostics', '/parameter_events'} == set(wanted)
    assert set(wanted) <= {c['topic'] for c in client.channels.values()}
    # A flight of a few simulated seconds may end before the nodes' first diagnostics (docs/bags.md).
    assert set(wanted) - set(layout.LIVE_ONLY) - {'/diagnostics'} <= bag_topics, bag_topics
    assert not [t for t in set(wanted) - {'/diagnostics'} if not client.messages.get(t)]


def test_the_server_alone_refuses_a_foxglove_1_x_client():
    """The reason for the bridge: the live server (foxglove-sdk) answers HTTP 400 to a client that offers
    only the older subprotocol name."""
    import asyncio

    import foxglove
    import websockets

    from heli_viz.server import start_server
    port = free_port()
    server = start_server('127.0.0.1', port, foxglove.Context())

    async def offer_the_older_name():
        with pytest.raises(websockets.InvalidStatus) as refusal:
            await websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[LEGACY_SUBPROTOCOL])
        return refusal.value.response.status_code

    try:
        assert asyncio.run(offer_the_older_name()) == 400
    finally:
        server.stop()


def _listening(port):
    sock = socket.socket()
    sock.bind(('127.0.0.1', port))
    sock.listen()
    return sock


def test_a_port_in_use_is_one_line_naming_host_and_port(ros_domain_id):
    port = free_port()
    with _listening(port):
        proc = subprocess.run([str(EXECUTABLE), '--ros-args', '-p', f'port:={port}'], capture_output=True,
                              text=True, timeout=60, env=dict(os.environ))
    assert proc.returncode == 2 and 'Traceback' not in proc.stdout + proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines[-1] == (f'heli_foxglove: cannot serve Foxglove on ws://127.0.0.1:{port}: the port is in use '
                         '(choose another with the port parameter, or 0 for any free one)'), lines


def test_heli_run_live_on_a_port_in_use_stops_with_one_line(ros_domain_id, tmp_path, capsys):
    from heli_bringup.run import main
    port = free_port()
    with _listening(port), pytest.raises(SystemExit) as stop:
        main(['--duration', '0.1', '--live', '--live-port', str(port), '--out', str(tmp_path / 'out'),
              '--no-figures', '--quiet'])
    assert stop.value.code == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err[-1].startswith(f'error: cannot serve Foxglove on ws://127.0.0.1:{port}: the port is in use'), err
    assert not (tmp_path / 'out').exists()
