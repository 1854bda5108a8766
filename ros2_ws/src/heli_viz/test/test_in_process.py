"""The one-process live server's in-process streams (heli_viz.in_process), on stand-ins of the stack's
nodes and publishers, and the controller's internals handed to a tap while no subscription is matched."""

from types import SimpleNamespace

import numpy as np

from heli_control.controller_state import ControllerStatePublisher
from heli_control.laws.registry import LAWS
from heli_runtime.timeutil import set_stamp
from heli_runtime.wire import decode_controller_state

from heli_viz import in_process


class Publisher:
    def __init__(self, topic, subscribers=0):
        self.topic_name = topic
        self.subscribers = subscribers
        self.sent = []

    def publish(self, data):
        self.sent.append(data)

    def get_subscription_count(self):
        return self.subscribers


def _stack(internals):
    plant = SimpleNamespace(publishers=[Publisher('/true_state'), Publisher('/pose'), Publisher('/clock')])
    controller = SimpleNamespace(publishers=[Publisher('/servo_command'), internals.publisher], internals=internals)
    return SimpleNamespace(nodes=[plant, controller], controller=controller)


def test_each_publication_goes_out_and_then_to_its_topic_s_handler():
    internals = SimpleNamespace(publisher=Publisher('/rise_state'), taps=[])
    stack = _stack(internals)
    seen = []
    handlers = {topic: (lambda data, t=topic: seen.append((t, data)))
                for topic in ('/true_state', '/pose', '/servo_command', '/rise_state', '/other_law_state')}
    assert in_process.attach(stack, handlers) == ['/pose', '/rise_state', '/servo_command', '/true_state']
    plant, controller = stack.nodes
    plant.publishers[0].publish(b'state')
    plant.publishers[2].publish(b'clock')
    controller.publishers[0].publish(b'command')
    assert seen == [('/true_state', b'state'), ('/servo_command', b'command')]
    assert [p.sent for p in plant.publishers] == [[b'state'], [], [b'clock']]
    # The internals: from the publisher's taps (it publishes only while subscribed), not its publish.
    assert len(internals.taps) == 1 and internals.publisher.publish.__name__ == 'publish'


class Law:
    tick, t0 = 5, 0.25

    def __init__(self):
        self.gains = SimpleNamespace(describe=lambda: {name: [float(i)] * 3 for i, name in enumerate(
            ('d', 'k', 'beta', 'alpha', 'windup_limit'))})

    def internals(self):
        return {name: np.full(3, 0.5 * i) for i, name in enumerate(LAWS['rise'].internals)}


def test_the_internals_reach_a_tap_with_no_subscription_matched_and_are_not_published():
    publisher = Publisher('/rise_state', subscribers=0)
    internals = ControllerStatePublisher(publisher, 'body', LAWS['rise'])
    command = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0)))
    set_stamp(command.header.stamp, 1_500_000_000)
    internals.publish(command, Law(), None)                # nobody: nothing built
    tapped = []
    internals.taps.append(tapped.append)
    internals.publish(command, Law(), None)
    assert publisher.sent == [] and len(tapped) == 1
    msg = decode_controller_state(tapped[0])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.tick) == (1, 500_000_000, 4)
    assert list(msg.k) == [1.0] * 3 and list(msg.delta) == [2.5] * 3
    publisher.subscribers = 1
    internals.publish(command, Law(), None)
    assert publisher.sent == [tapped[1]] and len(tapped) == 2


def test_what_comes_before_the_command_is_handled_after_it_in_the_order_it_came():
    after = in_process.AfterTheCommand()
    seen = []
    handlers = after.arrange({topic: (lambda data, t=topic: seen.append((t, data)))
                              for topic in ('/true_state', '/reference', '/pose', '/servo_command', '/rise_state')},
                             '/servo_command', {'/rise_state'})
    for topic in ('/reference', '/true_state', '/pose'):
        handlers[topic](1)
    assert seen == [] and len(after.held) == 3
    handlers['/servo_command'](1)
    handlers['/rise_state'](1)
    assert seen == [('/reference', 1), ('/true_state', 1), ('/pose', 1), ('/servo_command', 1), ('/rise_state', 1)]
    handlers['/true_state'](2)
    flushed = after.first_drained(lambda: seen.append('flush'))
    flushed()
    assert seen[-2:] == [('/true_state', 2), 'flush'] and not after.held
    # Work after the command (the server's flush) runs once its handler has.
    handlers = after.arrange({'/servo_command': lambda data: seen.append(('/servo_command', data))},
                             '/servo_command', after_command=lambda: seen.append('after'))
    handlers['/servo_command'](3)
    assert seen[-2:] == [('/servo_command', 3), 'after']


def test_in_process_the_flush_follows_a_command_once_its_period_has_passed(monkeypatch):
    """The server node's flush policy in process: after a command, a flush when FLUSH_PERIOD_S has passed
    since the last one; from its timer, only when two periods passed (no command came)."""
    from heli_viz import foxglove_node
    node_class = foxglove_node.FoxgloveServerNode
    clock = [0.0]
    monkeypatch.setattr(foxglove_node.time, 'monotonic', lambda: clock[0])
    flushes = []
    node = SimpleNamespace(_flushed_at=0.0, _sink=SimpleNamespace(flush=lambda: flushes.append(clock[0])))
    node._flush_if_due = lambda period=foxglove_node.FLUSH_PERIOD_S: node_class._flush_if_due(node, period)
    assert foxglove_node.FLUSH_PERIOD_S == 0.05
    for step in range(1, 9):                    # a command every 0.02 s: a flush every third one
        clock[0] = step * 0.02
        node_class._flush_if_due(node)
        if step == 4:
            node_class._flush_if_stale(node)    # the timer finds a flush 0.02 s old: nothing
    assert flushes == [3 * 0.02, 6 * 0.02]
    clock[0] = 6 * 0.02 + 0.075                 # no command since: the timer waits for two periods
    node_class._flush_if_stale(node)
    assert len(flushes) == 2
    clock[0] = 6 * 0.02 + 0.1
    node_class._flush_if_stale(node)
    assert flushes[-1] == clock[0]
