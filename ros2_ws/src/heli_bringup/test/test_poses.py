"""The visualisation streams of the lockstep stack, in one process: pose (the plant's true attitude) and
reference_pose (the reference generator's), each the stream's every n-th tick at pose_rate, stamped as the
sample it comes from, its quaternion heli_runtime.attitude_pose's of that sample's angles; body_marker
with the plant's poses; none at pose_rate 0; the poses in the default bag.

Three runs of 0.4 s (200 control ticks: ticks 0..200 are published), each with a listener node in the
stack's process. Node parameters beyond the scenario's are added to the harness's mapping.
"""

from contextlib import contextmanager

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker

from heli_msgs.msg import AttitudeReference
from heli_offline.scenario import load_scenario
from heli_runtime.attitude_pose import euler_to_quaternion, rotate
from heli_runtime.pose_publisher import BODY_MARKER, POSE, REFERENCE_POSE, ROTOR_OFFSET
from heli_runtime.timeutil import from_msg
from heli_runtime.topics import REFERENCE

from heli_bringup import harness

DURATION = 0.4
TICKS = 200                         # control ticks of the run: the states of ticks 0..TICKS are published
TOL = 1e-12
LISTEN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


class Listener(Node):
    """Keeps every message of the poses, the marker and the reference, in arrival order."""

    def __init__(self, context):
        super().__init__('pose_listener', context=context)
        self.received = {POSE: [], REFERENCE_POSE: [], BODY_MARKER: [], REFERENCE: []}
        for topic, kind in ((POSE, PoseStamped), (REFERENCE_POSE, PoseStamped), (BODY_MARKER, Marker),
                            (REFERENCE, AttitudeReference)):
            self.create_subscription(kind, topic, self.received[topic].append, LISTEN_QOS)


@contextmanager
def _run(monkeypatch, domain_id, extra_parameters, recording=None):
    """A lockstep run with `extra_parameters` ({node: {parameter: value}}) added to the stack's, done; gives
    (stack, listener's messages, {stamp ns: (tick, eta)} of the true states) before the stack closes."""
    stack_parameters = harness.stack_parameters

    def with_extras(*args, **kwargs):
        params = stack_parameters(*args, **kwargs)
        for node, values in extra_parameters.items():
            params[node].update(values)
        return params
    monkeypatch.setattr(harness, 'stack_parameters', with_extras)
    listeners = []
    factories = [lambda context: listeners.append(Listener(context)) or listeners[-1]]
    if recording is not None:
        factories += recording.extra_nodes()
    scenario = load_scenario('paper', {'duration': DURATION})
    states = {}
    with harness.Stack(scenario, 'lockstep', 'events', domain_id, DURATION, extra_nodes=factories) as stack:
        stack.plant.state_listeners.append(
            lambda msg: states.setdefault(from_msg(msg.header.stamp), (msg.tick, tuple(msg.eta))))
        assert stack.spin_until_done(60.0)
        # What was published with the final tick and the /clock of it may still be queued: deliver it.
        for _ in range(20):
            stack.executor.spin_once(timeout_sec=0.01)
        if recording is not None:
            recording.close()
        assert stack.plant.loop.control_tick == TICKS
        yield stack, listeners[0].received, states


@pytest.fixture
def run(monkeypatch, ros_domain_id):
    def start(extra_parameters, recording=None):
        return _run(monkeypatch, ros_domain_id, extra_parameters, recording)
    return start


def _quaternion(pose):
    o = pose.orientation
    return (o.x, o.y, o.z, o.w)


def _assert_poses_of(poses, samples, ticks, frame_id='world'):
    """`poses` are those of `samples` ({stamp ns: (tick, eta)}) at `ticks`, in order: stamp, frame,
    position zero, quaternion of the sample's eta."""
    by_tick = {tick: (stamp, eta) for stamp, (tick, eta) in samples.items()}
    assert [from_msg(p.header.stamp) for p in poses] == [by_tick[k][0] for k in ticks]
    for pose, k in zip(poses, ticks):
        assert pose.header.frame_id == frame_id
        assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == (0.0, 0.0, 0.0)
        expected = euler_to_quaternion(by_tick[k][1])
        assert max(abs(a - b) for a, b in zip(_quaternion(pose.pose), expected)) <= TOL, k


def _references(received):
    """{stamp ns: (tick, eta_r)} of the references received (first of each stamp)."""
    out = {}
    for r in received[REFERENCE]:
        ns = from_msg(r.header.stamp)
        out.setdefault(ns, (ns // 2_000_000, tuple(r.eta_r)))
    return out


def test_default_poses_every_tenth_tick_and_in_the_bag(run, tmp_path):
    """pose_rate 50 Hz of 500: the states and references of ticks 0, 10, ..., 200; the recorder keeps
    them, decodable, equal to what was published."""
    from heli_bags.reader import open_bag
    from heli_bags.recorder import BagRecording
    recording = BagRecording(tmp_path / 'bag', load_scenario('paper', {'duration': DURATION}), 'lockstep')
    with run({}, recording) as (stack, received, states):
        ticks = list(range(0, TICKS + 1, 10))
        assert len(received[POSE]) == (TICKS + 1 + 9) // 10 == len(ticks) == 21
        _assert_poses_of(received[POSE], states, ticks)
        references = _references(received)
        reference_ticks = [k for k in ticks if k * 2_000_000 in references]
        assert reference_ticks[:-1] == ticks[:-1]    # the final tick's reference may not be out yet
        _assert_poses_of(received[REFERENCE_POSE], references, reference_ticks)
        assert received[BODY_MARKER] == []
        assert stack.plant.poses.marker is None      # body_marker is off by default
        qos = stack.plant.poses._pub.qos_profile
        assert (qos.reliability, qos.history, qos.depth) == (ReliabilityPolicy.RELIABLE, HistoryPolicy.KEEP_LAST, 10)
        published = {POSE: received[POSE], REFERENCE_POSE: received[REFERENCE_POSE]}
    with open_bag(tmp_path / 'bag') as bag:
        for topic, messages in published.items():
            info = bag.topics['/' + topic]
            assert (info.msgtype, info.count) == ('geometry_msgs/msg/PoseStamped', len(messages))
            decoded = [bag.decode(info.name, data) for _, _, data in bag.messages(topics=[info.name])]
            assert [from_msg(d.header.stamp) for d in decoded] == [from_msg(m.header.stamp) for m in messages]
            assert [_quaternion(d.pose) for d in decoded] == [_quaternion(m.pose) for m in messages]


def test_pose_rate_and_body_marker(run):
    """Plant at 100 Hz with the body marker (every 5th tick: a box and a rotor disc per pose, turned by
    the pose's quaternion); reference_pose at 0: none, and no publisher."""
    with run({'plant_simulator': {'pose_rate': 100.0, 'body_marker': True},
              'reference_generator': {'pose_rate': 0.0}}) as (stack, received, states):
        ticks = list(range(0, TICKS + 1, 5))
        _assert_poses_of(received[POSE], states, ticks)
        assert received[REFERENCE_POSE] == [] and stack.reference.poses is None
        assert stack.reference.count_publishers(REFERENCE_POSE) == 0
        markers = received[BODY_MARKER]
        assert len(markers) == 2 * len(ticks)
        for pose, (body, rotor) in zip(received[POSE], zip(markers[0::2], markers[1::2])):
            q = _quaternion(pose.pose)
            assert (body.id, body.type, rotor.id, rotor.type) == (0, Marker.CUBE, 1, Marker.CYLINDER)
            for m in (body, rotor):
                assert m.header.stamp == pose.header.stamp and m.header.frame_id == 'world'
                assert _quaternion(m.pose) == q
            assert (body.pose.position.x, body.pose.position.y, body.pose.position.z) == (0.0, 0.0, 0.0)
            np.testing.assert_allclose([rotor.pose.position.x, rotor.pose.position.y, rotor.pose.position.z],
                                       rotate(q, ROTOR_OFFSET), rtol=0, atol=TOL)


def test_pose_rate_0_publishes_no_pose(run):
    """The plant at pose_rate 0 (body_marker on: it goes with the poses, so none either); the reference
    generator at 25 Hz (every 20th tick)."""
    with run({'plant_simulator': {'pose_rate': 0.0, 'body_marker': True},
              'reference_generator': {'pose_rate': 25.0}}) as (stack, received, states):
        assert received[POSE] == [] and received[BODY_MARKER] == []
        assert stack.plant.poses is None
        assert stack.plant.count_publishers(POSE) == 0 and stack.plant.count_publishers(BODY_MARKER) == 0
        assert not stack.plant.loop.pose_ticks.factor
        references = _references(received)
        ticks = [k for k in range(0, TICKS + 1, 20) if k * 2_000_000 in references]
        assert ticks[:-1] == list(range(0, TICKS, 20))
        _assert_poses_of(received[REFERENCE_POSE], references, ticks)
