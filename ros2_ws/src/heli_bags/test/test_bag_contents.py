"""What a recorded lockstep run holds besides the stack's streams: /parameter_events (the parameter
declarations of the four nodes: the recorder joins before them), channel metadata with topic_type_hash
as rosbag2_storage_mcap writes it, and /diagnostics stamped with each node's ROS clock (simulated time
in lockstep, the plant's included)."""

import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterEvent
from rclpy.serialization import deserialize_message
from rosbags.rosbag2.storage_mcap import McapReader

from heli_bringup.harness import Stack
from heli_offline.scenario import load_scenario

from heli_bags.metadata import channel_metadata
from heli_bags.msgtypes import type_hash
from heli_bags.reader import open_bag
from heli_bags.recorder import BagRecording

DURATION = 2.2   # simulated s, run at about real time: two diagnostics reports of the sim-time nodes


def test_lockstep_bag_holds_parameter_events_type_hashes_and_sim_time_diagnostics(ros_domain_id, tmp_path):
    scenario = load_scenario('paper')
    recording = BagRecording(tmp_path / 'bag', scenario, 'lockstep')
    with Stack(scenario, 'lockstep', 'events', ros_domain_id, DURATION, extra_nodes=recording.extra_nodes()) as stack:
        # Paced to about real time: the nodes' diagnostics timers run on the wall clock at 1 Hz, and an
        # unpaced lockstep run of DURATION simulated s can end before the controller's first report.
        stack.controller.loop.command_listeners.append(lambda *_: time.sleep(stack.scenario.control_period))
        completed = stack.spin_until_done(60.0)
    recording.close()
    assert completed and recording.failure is None

    with open_bag(tmp_path / 'bag') as bag:
        assert '/parameter_events' in bag.topics
        events = [deserialize_message(data, ParameterEvent)
                  for _, _, data in bag.messages(['/parameter_events'])]
        declared = {}
        for event in events:
            declared.setdefault(event.node, set()).update(p.name for p in event.new_parameters)
        for node, parameter in (('/plant_simulator', 'command_key_file'), ('/rise_controller', 'neutral_mode'),
                                ('/sensor_noise', 'seed'), ('/reference_generator', 'shape')):
            assert parameter in declared.get(node, ()), (node, sorted(declared))
        reports = [deserialize_message(data, DiagnosticArray) for _, _, data in bag.messages(['/diagnostics'])]
        mcap = bag.mcap_path
    by_node = {}
    for array in reports:
        for status in array.status:
            by_node.setdefault(status.name, []).append(array.header.stamp.sec + array.header.stamp.nanosec * 1e-9)
    assert 'plant_simulator' in by_node and 'rise_controller' in by_node, sorted(by_node)
    # Simulated time (a run of DURATION s), not the wall clock (about 1.8e9 s since 1970), for the plant,
    # the controller and the reference generator; the sensor-noise node, which has no timing mode, stamps
    # with its clock (system time: the lockstep peers run with use_sim_time false).
    # The controller stamps with the newest measurement's time; a report before its first measurement (when
    # start-up takes over a second) carries its own clock, system time, and comes before every other.
    controller = by_node['rise_controller']
    while len(controller) > 1 and controller[0] > 1e9:
        controller.pop(0)
    for name, stamps in by_node.items():
        if name == 'sensor_noise':
            continue
        assert all(0.0 <= s <= DURATION + 1e-9 for s in stamps), (name, stamps)

    reader = McapReader(mcap)
    reader.open()
    try:
        channels = list(reader.channels.values())
    finally:
        reader.close()
    assert channels
    for channel in channels:
        metadata = channel_metadata(channel.metadata)
        assert metadata.get('topic_type_hash') == type_hash(channel.schema), channel.topic
