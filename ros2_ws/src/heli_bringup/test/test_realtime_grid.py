"""The realtime reference generator's tick grid sits on its timer's phase: every timer call publishes
exactly the tick of its own scheduled time, whatever the lateness of the first call (heli_runtime.schedule
TickSchedule.start_on_timer). The node is driven call by call with a fake clock and timer, no spinning."""

import random

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from heli_control.reference_node import ReferenceGeneratorNode
from heli_offline.scenario import load_scenario

from heli_bringup.stack_parameters import stack_parameters


class _Clock:
    now = 0

    def now_ns(self):
        return self.now


class _Timer:
    def __init__(self, next_call_ns, clock):
        self.next_call_ns, self.clock = next_call_ns, clock

    def time_until_next_call(self):
        return self.next_call_ns - self.clock.now


@pytest.fixture
def reference_node(ros_domain_id):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    values = stack_parameters(load_scenario('paper'), 'realtime', 0.0)['reference_generator']
    node = ReferenceGeneratorNode(parameter_overrides=[Parameter(n, value=v) for n, v in values.items()],
                                  context=context)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_each_timer_call_publishes_the_tick_of_its_scheduled_time(reference_node):
    node = reference_node
    period = node.period_ns
    c0 = 10**12                     # the first call is due here and comes 0.1 period late
    rng = random.Random(5)
    # Later calls come up to half a period late: some less, some more than the first one.
    calls = [(c0, c0 + period // 10)] + [(c0 + k * period, c0 + k * period + rng.randrange(period // 2))
                                         for k in range(1, 400)]
    clock = _Clock()
    node._node_clock = clock
    node._timer = _Timer(c0 + period, clock)
    published = []
    node._publish = lambda stamp_ns, t, tick: published.append(stamp_ns)
    per_call = []
    for scheduled, now in calls:
        clock.now = now
        before = len(published)
        node._on_timer()
        per_call.append(published[before:])
    assert per_call[0] == []        # the grid starts at the next call
    assert per_call[1:] == [[scheduled] for scheduled, _ in calls[1:]]
