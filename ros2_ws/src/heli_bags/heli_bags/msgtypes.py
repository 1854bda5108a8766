"""Message types of the heli bags: their names, the rosbags typestore that (de)serialises them, and their
RIHS01 type description hashes.

The typestore is ROS 2 Jazzy's (from rosbags) plus heli_msgs, registered from the package's .msg text
found through the ament index (or this source tree), so the hashes equal the ones rosidl generates.
"""

from functools import lru_cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from heli_control.laws.registry import LAWS
from heli_runtime.pose_publisher import POSE, REFERENCE_POSE
from heli_runtime.topics import CLOCK, MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE
from heli_runtime.wire import CONTROLLER_STATE_TYPE, serialized_stamp_ns  # noqa: F401  (re-exported)

from heli_bags.errors import BagError

STATE_TYPE = 'heli_msgs/msg/AttitudeState'
REFERENCE_TYPE = 'heli_msgs/msg/AttitudeReference'
COMMAND_TYPE = 'heli_msgs/msg/ServoCommand'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'   # in Jazzy's typestore: hash and definition as rosidl's
PARAMETER_EVENTS = '/parameter_events'
PARAMETER_EVENT_TYPE = 'rcl_interfaces/msg/ParameterEvent'
DIAGNOSTICS = '/diagnostics'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'

# Each registered law's internals message on its topic (the controller publishes its own law's).
LAW_STATE_TOPIC_TYPES = {law.state_topic: law.state_type for law in LAWS.values()}
# Stack topic (relative name, from heli_runtime.topics) -> type. The recorder's defaults, the reader's needs.
STACK_TOPIC_TYPES = {
    TRUE_STATE: STATE_TYPE,
    MEASURED_STATE: STATE_TYPE,
    REFERENCE: REFERENCE_TYPE,
    SERVO_COMMAND: COMMAND_TYPE,
    **LAW_STATE_TOPIC_TYPES,
}
# The visualisation streams (heli_runtime.pose_publisher): recorded by default, not read back as the loop.
POSE_TOPIC_TYPES = {POSE: POSE_TYPE, REFERENCE_POSE: POSE_TYPE}
KNOWN_TOPIC_TYPES = {**STACK_TOPIC_TYPES, **POSE_TOPIC_TYPES, CLOCK: CLOCK_TYPE,
                     PARAMETER_EVENTS: PARAMETER_EVENT_TYPE, DIAGNOSTICS: DIAGNOSTICS_TYPE}


def msg_dirs(package):
    """Directories holding <package>'s .msg files: the ament index first, then this source tree."""
    dirs = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            dirs.append(Path(get_package_share_directory(package)) / 'msg')
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    dirs.append(Path(__file__).resolve().parents[3] / package / 'msg')   # ros2_ws/src/<package>/msg
    return [d for d in dirs if d.is_dir()]


@lru_cache(maxsize=None)
def typestore():
    """rosbags typestore: ROS 2 Jazzy's types plus heli_msgs, registered from their .msg text."""
    store = get_typestore(Stores.ROS2_JAZZY)
    register_package(store, 'heli_msgs')
    return store


def register_package(store, package):
    """Register every .msg of `package` (found through the ament index) that `store` does not know."""
    dirs = msg_dirs(package)
    if not dirs:
        raise BagError(f'{package}: no msg directory found through the ament index (is the workspace built '
                       f'and sourced?)')
    types = {}
    for path in sorted(dirs[0].glob('*.msg')):
        name = f'{package}/msg/{path.stem}'
        if name not in store.types:
            types.update(get_types_from_msg(path.read_text(encoding='utf-8'), name))
    store.register(types)
    return sorted(types)


def ensure_type(msgtype):
    """The typestore, knowing `msgtype` (its package's .msg files registered if needed)."""
    store = typestore()
    if msgtype not in store.types:
        package = msgtype.split('/', 1)[0]
        try:
            register_package(store, package)
        except Exception as exc:   # a .msg the parser refuses, a missing dependency
            raise BagError(f'message type {msgtype}: cannot register its definition: {exc}') from None
        if msgtype not in store.types:
            raise BagError(f'message type {msgtype}: unknown (no .msg of that name in package {package})')
    return store


def type_hash(msgtype):
    """RIHS01 type description hash (equal to the one rosidl generates)."""
    return ensure_type(msgtype).hash_rihs01(msgtype)


def clock_stamp_ns(cdr):
    """Time of a serialized rosgraph_msgs/Clock, integer ns (its one field, a builtin_interfaces/Time, read by
    heli_runtime.wire: either byte order, XCDR1 or 2; WireFormatError if `cdr` is none)."""
    return serialized_stamp_ns(cdr, CLOCK_TYPE)
