"""The live Foxglove server as an extra node of the one-process harness (heli_run --live): its streams are
taken from the stack's publications in the same process (heli_viz.in_process), not subscribed to."""

from rclpy.parameter import Parameter

from heli_viz.foxglove_node import PARAMETERS, FoxgloveServerNode


class LiveServer:
    """heli_foxglove in the run's context, with the given parameters (None: the declared default)."""

    def __init__(self, host=None, port=None, rate=None, wait_for_client=None, stream_reliability=None,
                 max_wall_rate=None):
        given = {'host': host, 'port': port, 'rate': rate, 'wait_for_client': wait_for_client,
                 'stream_reliability': stream_reliability, 'max_wall_rate': max_wall_rate}
        self.parameters = {name: PARAMETERS[name].default if value is None else value
                           for name, value in given.items()}
        self.node = None

    def extra_nodes(self):
        return [self._make]

    def _make(self, context):
        overrides = [Parameter(name, value=value) for name, value in self.parameters.items()]
        self.node = FoxgloveServerNode(in_process=True, context=context, parameter_overrides=overrides)
        return self.node

    @property
    def url(self):
        return self.node.url if self.node is not None else None

    def summary(self):
        """One line: where it served and what it sent."""
        if self.node is None:
            return 'live: not started'
        sent = self.node.streams.sent
        return f'live: served {self.node.url}, {sum(sent.values())} messages sent to clients'
