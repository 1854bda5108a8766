"""rosbag2 bags (MCAP storage, format version 9: Jazzy's) of the heli stack, through PyPI `rosbags`.
No rclpy node or context here; one module per job:

- `msgtypes`: the message type names, the typestore (Jazzy's types plus heli_msgs from their .msg text)
  and the RIHS01 type hashes;
- `metadata`: offered QoS, metadata.yaml, custom_data (scenario, seeds, git revision) and the scenario
  read back from it;
- `writer`: `BagWriter`, chunked and flushed so that a recorder killed with SIGKILL leaves a readable bag;
- `reader`: `open_bag` -> `Bag`, and the recovery of a bag that was never closed;
- `stack`: a bag of the stack read back as control ticks and as the `Trajectory` of the run;
- `errors`: `BagError`, the one error all of them raise.

The names below are the package's public interface, for callers that use several jobs at once.
"""

from heli_bags.errors import BagError
from heli_bags.metadata import (
    BagScenario,
    bag_scenario,
    qos_from_rclpy,
    qos_reliable_volatile,
    scenario_custom_data,
)
from heli_bags.msgtypes import (
    CLOCK_TYPE,
    COMMAND_TYPE,
    CONTROLLER_STATE_TYPE,
    DIAGNOSTICS,
    DIAGNOSTICS_TYPE,
    KNOWN_TOPIC_TYPES,
    LAW_STATE_TOPIC_TYPES,
    PARAMETER_EVENT_TYPE,
    PARAMETER_EVENTS,
    REFERENCE_TYPE,
    STACK_TOPIC_TYPES,
    STATE_TYPE,
    clock_stamp_ns,
    ensure_type,
    register_package,
    type_hash,
    typestore,
)
from heli_bags.reader import MCAP_MAGIC, Bag, TopicInfo, open_bag
from heli_bags.stack import (
    bag_timing,
    control_ticks,
    find_namespace,
    read_stack_messages,
    read_trajectory,
    stack_topic,
    stamp_ns,
)
from heli_bags.writer import (
    BAG_VERSION,
    DEFAULT_CHUNK_SIZE,
    DEFAULT_MAX_CHUNK_AGE,
    RESERVE_NAME,
    BagWriteFailed,
    BagWriter,
)

__all__ = [
    'BAG_VERSION', 'CLOCK_TYPE', 'COMMAND_TYPE', 'CONTROLLER_STATE_TYPE', 'DEFAULT_CHUNK_SIZE',
    'DEFAULT_MAX_CHUNK_AGE', 'DIAGNOSTICS', 'DIAGNOSTICS_TYPE', 'KNOWN_TOPIC_TYPES', 'LAW_STATE_TOPIC_TYPES',
    'MCAP_MAGIC', 'PARAMETER_EVENTS', 'PARAMETER_EVENT_TYPE', 'REFERENCE_TYPE', 'RESERVE_NAME', 'STACK_TOPIC_TYPES',
    'STATE_TYPE', 'Bag',
    'BagError', 'BagScenario', 'BagWriteFailed', 'BagWriter', 'TopicInfo', 'bag_scenario', 'bag_timing',
    'clock_stamp_ns', 'control_ticks', 'ensure_type', 'find_namespace', 'open_bag', 'qos_from_rclpy',
    'qos_reliable_volatile', 'read_stack_messages', 'read_trajectory', 'register_package',
    'scenario_custom_data', 'stack_topic', 'stamp_ns', 'type_hash', 'typestore',
]
