"""A client of the live Foxglove server (heli_viz) for tests: Foxglove's WebSocket protocol spoken with the
`websockets` package (serverInfo and advertise JSON, subscribe, binary messageData frames: opcode 1,
subscription id, log time, payload).
"""

import asyncio
import json
import socket
import struct
import threading

# The server's protocol, under the subprotocol names it accepts: foxglove-sdk 0.30 answers only the
# newer name of the same protocol; the older one is offered first, as older clients do.
SUBPROTOCOLS = ['foxglove.websocket.v1', 'foxglove.sdk.v1']
MESSAGE_DATA = 1
# Close code of a bridge whose upstream live server could not be reached (heli_viz.subprotocol_bridge).
UPSTREAM_NOT_READY = 1011


def free_port():
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


class Client(threading.Thread):
    """Connects (retrying while the server starts), subscribes to every advertised channel and keeps
    every message until the server closes the connection, or `limit` s."""

    def __init__(self, url, limit=90.0, subprotocols=SUBPROTOCOLS):
        super().__init__(daemon=True)
        self.url, self.limit, self.subprotocols = url, limit, list(subprotocols)
        self.subprotocol, self.server_info, self.channels, self.messages = None, None, {}, {}
        self.advertisements = []     # the topics of each advertise message, in the order they came
        self.error = None

    def run(self):
        try:
            asyncio.run(asyncio.wait_for(self._session(), self.limit))
        except Exception as exc:     # noqa: BLE001  (reported by the test)
            self.error = exc

    async def _session(self):
        import websockets
        for _ in range(300):
            try:
                ws = await websockets.connect(self.url, subprotocols=self.subprotocols, max_size=None)
            except OSError:
                await asyncio.sleep(0.1)
                continue
            if await self._serve(ws) or ws.close_code != UPSTREAM_NOT_READY:
                return
            # A bridge (heli_viz.subprotocol_bridge) whose live server is not listening yet: try again.
            await asyncio.sleep(0.1)
        raise ConnectionError(f'{self.url}: no server')

    async def _serve(self, ws):
        """Keep every message until `ws` closes; True if the server introduced itself (serverInfo)."""
        import websockets
        self.subprotocol = ws.subprotocol
        async with ws:
            try:
                async for frame in ws:
                    if isinstance(frame, str):
                        await self._control(ws, json.loads(frame))
                    elif frame[0] == MESSAGE_DATA:
                        subscription, log_time = struct.unpack_from('<IQ', frame, 1)
                        topic = self.channels[subscription]['topic']
                        self.messages.setdefault(topic, []).append((log_time, bytes(frame[13:])))
            except websockets.ConnectionClosed:
                pass
        return self.server_info is not None

    async def _control(self, ws, message):
        if message['op'] == 'serverInfo':
            self.server_info = message
        elif message['op'] == 'advertise':
            self.advertisements.append([channel['topic'] for channel in message['channels']])
            for channel in message['channels']:
                self.channels[channel['id']] = channel     # subscription id = channel id
            await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': c['id'], 'channelId': c['id']} for c in message['channels']]}))

    def json(self, topic):
        return [(t, json.loads(payload)) for t, payload in self.messages.get(topic, [])]
