"""Foxglove's WebSocket protocol under its older subprotocol name, for clients that offer only that one.

The live server (foxglove-sdk 0.30) accepts the protocol under the name `foxglove.sdk.v1`. Foxglove
Studio 1.x, the open-source app that can be installed from npm and run offline (1.48.0 tried here,
docs/visualization.md), offers only `foxglove.websocket.v1`, the same protocol under its earlier name, and
the server refuses it (HTTP 400). The bridge listens on a port of its own under the older name, opens one
connection to the live server per client under the newer one, and passes every frame both ways unchanged.

    python -m heli_viz.subprotocol_bridge [--upstream ws://127.0.0.1:8765] [--host 127.0.0.1] [--port 8766]

(or `./heli exec heli_viz heli_foxglove_bridge ...`). It binds 127.0.0.1 unless told otherwise, as the
live server does. No ROS import.
"""

import argparse
import asyncio
import errno
import sys
import threading

LEGACY_SUBPROTOCOL = 'foxglove.websocket.v1'
UPSTREAM_SUBPROTOCOL = 'foxglove.sdk.v1'
DEFAULT_UPSTREAM = 'ws://127.0.0.1:8765'
DEFAULT_PORT = 8766
# Close code for a client whose upstream could not be reached (RFC 6455: the server met a condition that
# prevented it from fulfilling the request).
UPSTREAM_UNREACHABLE = 1011


class BridgeError(Exception):
    """A bridge that cannot start: the text names what and why, in one line."""


class SubprotocolBridge:
    """Relays each client of `LEGACY_SUBPROTOCOL` on host:port to `upstream` under `UPSTREAM_SUBPROTOCOL`.
    `port` 0 takes any free port (`port` holds the bound one once `start` returned). `log(text)` hears one
    line per client that could not be relayed."""

    def __init__(self, upstream=DEFAULT_UPSTREAM, host='127.0.0.1', port=DEFAULT_PORT, log=None):
        if not upstream.startswith(('ws://', 'wss://')):
            raise BridgeError(f'upstream: expected a ws:// or wss:// URL, got {upstream!r}')
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise BridgeError(f'port: expected an integer 0-65535, got {port!r}')
        self.upstream, self.host, self.port = upstream, host, port
        self.log = log or (lambda text: print(f'heli_foxglove_bridge: {text}', file=sys.stderr, flush=True))
        self.clients = 0                 # clients relayed so far
        self._server = None

    async def start(self):
        import websockets
        try:
            self._server = await websockets.serve(self._relay, self.host, self.port,
                                                  subprotocols=[LEGACY_SUBPROTOCOL], max_size=None)
        except OSError as exc:
            reason = 'the port is in use' if exc.errno == errno.EADDRINUSE else exc.strerror or str(exc)
            raise BridgeError(f'cannot listen on ws://{self.host}:{self.port}: {reason}') from None
        self.port = self._server.sockets[0].getsockname()[1]

    async def close(self):
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()

    async def _relay(self, client):
        import websockets
        try:
            upstream = await websockets.connect(self.upstream, subprotocols=[UPSTREAM_SUBPROTOCOL], max_size=None)
        except (OSError, websockets.InvalidHandshake) as exc:
            self.log(f'client {client.remote_address[0]}: live server {self.upstream} not reachable ({exc})')
            await client.close(UPSTREAM_UNREACHABLE, 'live server not reachable')
            return
        self.clients += 1

        async def pump(source, sink):
            try:
                async for frame in source:
                    await sink.send(frame)
            except websockets.ConnectionClosed:
                pass
            finally:
                await sink.close()

        async with upstream:
            await asyncio.gather(pump(client, upstream), pump(upstream, client))


class BridgeThread(threading.Thread):
    """A SubprotocolBridge on an event loop of its own thread (for a script or a test beside a flight):
    `started()` waits for it to listen (and raises its BridgeError), `stop()` ends it."""

    def __init__(self, upstream=DEFAULT_UPSTREAM, host='127.0.0.1', port=0, log=None):
        super().__init__(daemon=True, name='foxglove-bridge')
        self.bridge = SubprotocolBridge(upstream, host, port, log)
        self._ready = threading.Event()
        self._error = None
        self._loop = None
        self._stop_event = None

    def run(self):
        asyncio.run(self._main())

    async def _main(self):
        self._loop = asyncio.get_running_loop()
        self._stop_event = asyncio.Event()
        try:
            await self.bridge.start()
        except BridgeError as exc:
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        await self._stop_event.wait()
        await self.bridge.close()

    def started(self, timeout=10.0):
        if not self._ready.wait(timeout):
            raise BridgeError(f'not listening within {timeout:g} s')
        if self._error is not None:
            raise self._error
        return self.bridge.port

    def stop(self, timeout=10.0):
        if self._loop is not None and self._stop_event is not None and self.is_alive():
            self._loop.call_soon_threadsafe(self._stop_event.set)
        self.join(timeout)


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog='heli_foxglove_bridge',
        description=f'Serve the live Foxglove server to clients that offer only the subprotocol '
                    f'{LEGACY_SUBPROTOCOL} (Foxglove Studio 1.x).')
    parser.add_argument('--upstream', default=DEFAULT_UPSTREAM, help=f'the live server (default {DEFAULT_UPSTREAM})')
    parser.add_argument('--host', default='127.0.0.1', help='address to bind (default 127.0.0.1: this machine only)')
    parser.add_argument('--port', type=int, default=DEFAULT_PORT, help=f'TCP port (default {DEFAULT_PORT}; 0: any)')
    args = parser.parse_args(argv)

    async def serve():
        bridge = SubprotocolBridge(args.upstream, args.host, args.port)
        await bridge.start()
        print(f'heli_foxglove_bridge: ws://{args.host}:{bridge.port} ({LEGACY_SUBPROTOCOL}) -> {args.upstream} '
              f'({UPSTREAM_SUBPROTOCOL}); Ctrl-C stops', flush=True)
        try:
            await asyncio.Future()
        finally:
            await bridge.close()

    try:
        asyncio.run(serve())
    except BridgeError as exc:
        print(f'heli_foxglove_bridge: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    return 0


if __name__ == '__main__':
    sys.exit(main())
