"""The foxglove-sdk side of the live server, without ROS: starting the WebSocket server, the channels of
heli_viz.channels' specs, and the sink heli_viz.streams logs into.

The sink hands messages to the SDK in bursts (`flush`, from the node's timer): one wake-up of the
server's sender per burst rather than per message, which on a 2-core machine costs more than the message
itself. Whether a channel has a subscriber is read from the SDK (`has_sinks`), so a channel nobody
subscribes to costs no payload at all.
"""

import threading

import foxglove
from foxglove.websocket import ServerListener

from heli_bags.msgtypes import ensure_type

from heli_viz import channels as ch


class ServerStartError(ValueError):
    """The server could not start; the text is one line naming the address."""


def start_server(host, port, context, listener=None):
    """A foxglove-sdk WebSocket server on host:port for `context`, or ServerStartError in one line."""
    try:
        return foxglove.start_server(name='heli', host=host, port=port, context=context, server_listener=listener)
    except RuntimeError as exc:
        reason = 'the port is in use (choose another with the port parameter, or 0 for any free one)' \
            if 'in use' in str(exc) else str(exc).removeprefix('FoxgloveError: ')
        raise ServerStartError(f'cannot serve Foxglove on ws://{host}:{port}: {reason}') from None


class Subscribed(ServerListener):
    """`first` is set at the first subscription of any client to any channel."""

    def __init__(self):
        self.first = threading.Event()

    def on_subscribe(self, client, channel):
        self.first.set()


def schema(spec):
    """The foxglove.Schema of a ChannelSpec: its JSON schema, or the ROS 2 message definition."""
    if spec.schema_encoding == 'jsonschema':
        data = ch._dumps(spec.schema)
    else:
        data = ensure_type(spec.schema_name).generate_msgdef(spec.schema_name, ros_version=2)[0].encode()
    return foxglove.Schema(name=spec.schema_name, encoding=spec.schema_encoding, data=data)


def make_channels(specs, context, resolve):
    """{relative topic: foxglove.Channel} of `specs` in `context`, each named `resolve(topic)`."""
    return {spec.topic: foxglove.Channel(resolve(spec.topic), schema=schema(spec), message_encoding=spec.encoding,
                                         context=context)
            for spec in specs}


class Sink:
    """heli_viz.streams' sink: the SDK channel of each relative topic, messages held until `flush`."""

    def __init__(self, channels):
        self.channels = channels
        self.pending = []

    def wants(self, topic):
        return self.channels[topic].has_sinks()

    def log(self, topic, payload, log_time_ns):
        self.pending.append((self.channels[topic], payload, log_time_ns))

    def flush(self):
        """Hand what is held to the SDK; how many messages."""
        pending, self.pending = self.pending, []
        for channel, payload, log_time_ns in pending:
            channel.log(payload, log_time=log_time_ns)
        return len(pending)
