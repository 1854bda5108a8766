"""`python -m heli_viz.layout --verify FILE --bag BAG | --url URL`: whether a layout reads only topics that a
bag holds or a live server serves. A bag written here with chosen topics (heli_bags.writer), a stand-in
live server (the `websockets` package) advertising chosen channels: the shipped layout passes both, one
line saying so; a topic either lacks is named with the panels that read it, in one line, status 2; a file
that is no layout, and a URL where no server answers, are one line each."""

import asyncio
import json
import threading

import pytest
import websockets

from heli_bags.writer import BagWriter
from heli_testing.foxglove_client import free_port

from heli_viz import layout

SHIPPED = layout.LAYOUT_FILE
WANTED = layout.topics(json.loads(SHIPPED.read_text(encoding='utf-8')))


def _bag(path, topics):
    writer = BagWriter(path)
    for topic in topics:
        writer.add_connection(topic, 'std_msgs/msg/String')
    writer.close()
    return path


def _run(argv, capsys):
    status = layout.main(argv)
    out, err = capsys.readouterr()
    return status, out.splitlines(), err.splitlines()


def test_a_bag_with_every_topic_but_the_live_only_one_passes(tmp_path, capsys):
    bag = _bag(tmp_path / 'bag', [t for t in WANTED if t not in layout.LIVE_ONLY] + ['/clock'])
    status, out, err = _run(['--verify', str(SHIPPED), '--bag', str(bag)], capsys)
    assert (status, out, err) == (0, [f'{SHIPPED}: {bag} has every topic the layout reads ({len(WANTED)})'], [])


def test_a_topic_the_bag_lacks_is_named_with_its_panels(tmp_path, capsys):
    bag = _bag(tmp_path / 'bag', [t for t in WANTED if t not in ('/servo_command', '/reference')])
    status, out, err = _run(['--verify', str(SHIPPED), '--bag', str(bag)], capsys)
    assert (status, out) == (2, [])
    assert err == [f'error: {SHIPPED}: {bag} has no topic /reference (read by Plot!pitch, Plot!roll, Plot!yaw), '
                   '/servo_command (read by Plot!servo)'], err


def test_a_vehicle_s_layout_against_a_bag_of_the_root_stack_names_every_moved_topic(tmp_path, capsys):
    vehicle = tmp_path / 'veh1.json'
    vehicle.write_text(layout.layout_text('veh1'), encoding='utf-8')
    bag = _bag(tmp_path / 'bag', WANTED)
    status, _, err = _run(['--verify', str(vehicle), '--bag', str(bag)], capsys)
    assert status == 2 and len(err) == 1 and '/veh1/true_state (read by Plot!pitch, Plot!roll, Plot!yaw)' in err[0]
    assert '/diagnostics' not in err[0] and '/veh1/tracking_error' not in err[0], err


def test_files_that_are_no_layout_are_one_line(tmp_path, capsys):
    bag = _bag(tmp_path / 'bag', WANTED)
    not_json, not_layout = tmp_path / 'a.json', tmp_path / 'b.json'
    not_json.write_text('{"configById": ', encoding='utf-8')
    not_layout.write_text('[1, 2]', encoding='utf-8')
    for path, problem in ((tmp_path / 'missing.json', 'No such file or directory'),
                          (not_json, 'not JSON (Expecting value: line 1 column 16 (char 15))'),
                          (not_layout, 'not a Foxglove layout (no configById object)')):
        status, out, err = _run(['--verify', str(path), '--bag', str(bag)], capsys)
        assert (status, out, err) == (2, [], [f'error: {path}: {problem}']), err
    status, _, err = _run(['--verify', str(SHIPPED), '--bag', str(tmp_path / 'nobag')], capsys)
    assert (status, err) == (2, [f'error: {tmp_path / "nobag"}: no such file or directory'])


@pytest.fixture
def server(request):
    """A stand-in live server on a free port advertising the channels of `request.param`; its URL."""
    topics = request.param
    ready, stop = threading.Event(), threading.Event()
    holder = {}

    async def handle(ws):
        await ws.send(json.dumps({'op': 'serverInfo', 'name': 'stand-in'}))
        await ws.send(json.dumps({'op': 'advertise', 'channels': [
            {'id': i, 'topic': t, 'encoding': 'json', 'schemaName': 'x', 'schema': ''} for i, t in enumerate(topics)]}))
        await ws.wait_closed()

    async def main():
        async with websockets.serve(handle, '127.0.0.1', 0, subprotocols=['foxglove.sdk.v1']) as srv:
            holder['url'] = f'ws://127.0.0.1:{srv.sockets[0].getsockname()[1]}'
            ready.set()
            while not stop.is_set():
                await asyncio.sleep(0.05)

    thread = threading.Thread(target=lambda: asyncio.run(main()), daemon=True)
    thread.start()
    assert ready.wait(10)
    yield holder['url']
    stop.set()
    thread.join(10)


@pytest.mark.parametrize('server', [WANTED], indirect=True)
def test_a_live_server_with_every_channel_passes(server, capsys):
    status, out, err = _run(['--verify', str(SHIPPED), '--url', server], capsys)
    assert (status, out, err) == (0, [f'{SHIPPED}: {server} has every topic the layout reads ({len(WANTED)})'], [])


@pytest.mark.parametrize('server', [[t for t in WANTED if t not in layout.LIVE_ONLY]], indirect=True)
def test_live_the_live_only_topic_is_required(server, capsys):
    status, _, err = _run(['--verify', str(SHIPPED), '--url', server], capsys)
    assert (status, err) == (2, [f'error: {SHIPPED}: {server} has no topic /tracking_error (read by Plot!e1)'])


def test_no_server_and_bad_arguments(capsys):
    port = free_port()
    status, _, err = _run(['--verify', str(SHIPPED), '--url', f'ws://127.0.0.1:{port}'], capsys)
    assert status == 2 and len(err) == 1 and err[0].startswith(f'error: ws://127.0.0.1:{port}: no live Foxglove '
                                                               'server ('), err
    with pytest.raises(SystemExit) as stop:
        layout.main(['--verify', str(SHIPPED)])
    assert stop.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1].endswith(
        'error: --verify FILE goes with one of --bag and --url, and with nothing else')
