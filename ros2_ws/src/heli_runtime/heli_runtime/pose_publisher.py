"""The stack's visualisation streams: an attitude as geometry_msgs/PoseStamped, and a helicopter body as
visualization_msgs/Marker, published by the plant (true attitude) and the reference generator (reference).

Which samples carry a pose is decided without ROS (heli_runtime.attitude_pose.TickDecimator, in the
plant's loop and the reference generator); this module only publishes. The pose goes out serialized
(heli_runtime.attitude_pose.PoseEncoder), as the loop's own streams do; the marker, off by default, as
message objects.

QoS: reliable, volatile, keep last 10. A keep-last writer does not wait for its readers (DDS blocks a
reliable writer only with keep-all history), so a slow or remote viewer cannot hold up the loop; reliable
means both a reliable reader (RViz's default, the recorder) and a best-effort one (Foxglove's bridge, when
it chooses so) match; 10 samples are 0.2 s at 50 Hz. The streams do not follow `stream_reliability`:
nothing of the loop depends on them.
"""

from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker

from heli_runtime.attitude_pose import PoseEncoder, euler_to_quaternion, rotate
from heli_runtime.timeutil import set_stamp

POSE = 'pose'                        # geometry_msgs/PoseStamped, plant: the true attitude
REFERENCE_POSE = 'reference_pose'    # geometry_msgs/PoseStamped, reference generator: the reference attitude
BODY_MARKER = 'body_marker'          # visualization_msgs/Marker, plant: the body (box) and rotor (disc)

POSE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

# The marker's shapes in body axes, m: a fuselage box centred on the origin, and the main rotor's disc
# (a flat cylinder, whose axis is its z) above it, on body +z (drawn up in a z-up viewer at level attitude).
BODY_SIZE = (0.8, 0.25, 0.3)
ROTOR_DIAMETER = 1.6
ROTOR_THICKNESS = 0.02
ROTOR_OFFSET = (0.0, 0.0, 0.3)
MARKER_NAMESPACE = 'heli_body'


class BodyMarker:
    """The two markers of the body (id 0, a CUBE) and rotor (id 1, a CYLINDER), refilled per publish."""

    def __init__(self, node, frame_id):
        self._pub = node.create_publisher(Marker, BODY_MARKER, POSE_QOS)
        self.markers = []
        for marker_id, shape, scale, rgba in ((0, Marker.CUBE, BODY_SIZE, (0.85, 0.2, 0.15, 1.0)),
                                              (1, Marker.CYLINDER, (ROTOR_DIAMETER, ROTOR_DIAMETER,
                                                                    ROTOR_THICKNESS), (0.3, 0.3, 0.35, 0.6))):
            m = Marker()
            m.header.frame_id = frame_id
            m.ns, m.id, m.type, m.action = MARKER_NAMESPACE, marker_id, shape, Marker.ADD
            m.scale.x, m.scale.y, m.scale.z = scale
            m.color.r, m.color.g, m.color.b, m.color.a = rgba
            self.markers.append(m)

    def publish(self, stamp_ns, eta):
        q = euler_to_quaternion(eta)
        rotor = rotate(q, ROTOR_OFFSET)
        for m in self.markers:
            set_stamp(m.header.stamp, stamp_ns)
            o = m.pose.orientation
            o.x, o.y, o.z, o.w = q
        p = self.markers[1].pose.position
        p.x, p.y, p.z = rotor
        for m in self.markers:
            self._pub.publish(m)


class PosePublisher:
    """`node`'s PoseStamped stream on `topic` in frame `frame_id` (position zero), and with `body_marker`
    the body marker in the same frame; `publish(stamp_ns, eta)` sends one sample of each."""

    def __init__(self, node, topic, frame_id, body_marker=False):
        self._encode = PoseEncoder(frame_id).encode
        self._pub = node.create_publisher(PoseStamped, topic, POSE_QOS)
        self.marker = BodyMarker(node, frame_id) if body_marker else None

    def publish(self, stamp_ns, eta):
        self._pub.publish(self._encode(stamp_ns, eta))
        if self.marker is not None:
            self.marker.publish(stamp_ns, eta)
