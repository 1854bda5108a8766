"""heli_viz.subprotocol_bridge against a stand-in live server (the `websockets` package, accepting only the
newer subprotocol name): frames pass both ways unchanged, text and binary; a port in use, a URL that is not
ws:// and an upstream that does not answer each give one line naming what. The bridge in front of the real
live server is test_live_server.py's."""

import asyncio
import socket

import pytest
import websockets

from heli_testing.foxglove_client import free_port

from heli_viz.subprotocol_bridge import (
    LEGACY_SUBPROTOCOL,
    UPSTREAM_SUBPROTOCOL,
    UPSTREAM_UNREACHABLE,
    BridgeError,
    SubprotocolBridge,
    main,
)


async def _upstream(received):
    """A stand-in for the live server: says hello in text, echoes each frame back reversed, records all."""
    async def handle(ws):
        await ws.send('{"op": "serverInfo"}')
        async for frame in ws:
            received.append(frame)
            await ws.send(frame[::-1])
    return await websockets.serve(handle, '127.0.0.1', 0, subprotocols=[UPSTREAM_SUBPROTOCOL])


def test_frames_pass_both_ways_unchanged_under_the_older_name():
    async def flight():
        received = []
        upstream = await _upstream(received)
        up_port = upstream.sockets[0].getsockname()[1]
        bridge = SubprotocolBridge(f'ws://127.0.0.1:{up_port}', port=0)
        await bridge.start()
        async with websockets.connect(f'ws://127.0.0.1:{bridge.port}', subprotocols=[LEGACY_SUBPROTOCOL]) as ws:
            hello = await ws.recv()
            await ws.send(b'\x01\x02\x03binary')
            back_binary = await ws.recv()
            await ws.send('{"op": "subscribe"}')
            back_text = await ws.recv()
            subprotocol = ws.subprotocol
        await bridge.close()
        upstream.close()
        await upstream.wait_closed()
        return subprotocol, hello, back_binary, back_text, received, bridge.clients

    subprotocol, hello, back_binary, back_text, received, clients = asyncio.run(flight())
    assert subprotocol == LEGACY_SUBPROTOCOL and clients == 1
    assert hello == '{"op": "serverInfo"}'
    assert received == [b'\x01\x02\x03binary', '{"op": "subscribe"}']
    assert back_binary == b'yranib\x03\x02\x01' and back_text == '}"ebircsbus" :"po"{'


def test_an_upstream_that_does_not_answer_closes_the_client_with_one_line():
    lines = []

    async def flight():
        bridge = SubprotocolBridge(f'ws://127.0.0.1:{free_port()}', port=0, log=lines.append)
        await bridge.start()
        async with websockets.connect(f'ws://127.0.0.1:{bridge.port}', subprotocols=[LEGACY_SUBPROTOCOL]) as ws:
            with pytest.raises(websockets.ConnectionClosed):
                await ws.recv()
            code = ws.close_code
        await bridge.close()
        return code, bridge.clients

    code, clients = asyncio.run(flight())
    assert code == UPSTREAM_UNREACHABLE and clients == 0
    assert len(lines) == 1 and lines[0].startswith('client 127.0.0.1: live server ws://127.0.0.1:') \
        and ' not reachable (' in lines[0], lines


def test_bad_input_is_one_line_naming_it(capsys):
    with pytest.raises(BridgeError, match=r"^upstream: expected a ws:// or wss:// URL, got 'http://x:1'$"):
        SubprotocolBridge('http://x:1')
    with pytest.raises(BridgeError, match=r'^port: expected an integer 0-65535, got 70000$'):
        SubprotocolBridge(port=70000)
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(['--port', str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f'heli_foxglove_bridge: cannot listen on ws://127.0.0.1:{port}: the port is in use'], err
