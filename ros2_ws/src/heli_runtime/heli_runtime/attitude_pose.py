"""The attitude as a pose: the model's Euler angles as a unit quaternion and back, the decimation of a
stream to a pose rate, and a geometry_msgs/PoseStamped in serialized form. No ROS import.

Convention (docs/model.md, "Coordinates and units"; heli_sim/models/paper/model.py, `s_h_inverse`): eta = (phi,
theta, psi) are roll, pitch and yaw of the roll-pitch-yaw (Z-Y-X Tait-Bryan) sequence, and the rotation
they give takes body axes to world axes:

    R(eta) = Rz(psi) Ry(theta) Rx(phi)        v_world = R(eta) v_body

that is yaw about the world z axis, then pitch about the once-turned y axis, then roll about the body x
axis (intrinsic z-y'-x''; the same as extrinsic x, y, z about the fixed axes). It is the rotation whose
rates the model's eq. (4) describes: the body rates are omega = S_h^-1(eta) eta_dot with
S_h^-1 = [[1, 0, -sin theta], [0, cos phi, sin phi cos theta], [0, -sin phi, cos phi cos theta]]
(heli_sim/test/test_pose_convention.py checks this on R's derivative).

The quaternion is R's as a Hamilton quaternion in ROS order (x, y, z, w), q = qz(psi) qy(theta) qx(phi),
so that as the orientation of a geometry_msgs/Pose it places the body frame in the world frame, which is
how RViz, Foxglove and tf2 read it. It is the smooth function of eta below, not made unique in sign:
q and -q are the same rotation, and wrapping an angle by 2 pi flips the sign.

Lives in heli_runtime, not heli_sim, because both the plant (heli_sim) and the reference generator
(heli_control, which does not depend on heli_sim) publish poses.
"""

import math
import struct

_NS_PER_S = 1_000_000_000


def euler_to_quaternion(eta):
    """The unit quaternion (x, y, z, w) of R(eta) = Rz(psi) Ry(theta) Rx(phi), eta = (phi, theta, psi) in
    rad (body to world)."""
    half_roll, half_pitch, half_yaw = 0.5 * eta[0], 0.5 * eta[1], 0.5 * eta[2]
    cr, sr = math.cos(half_roll), math.sin(half_roll)
    cp, sp = math.cos(half_pitch), math.sin(half_pitch)
    cy, sy = math.cos(half_yaw), math.sin(half_yaw)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def rotation_matrix(q):
    """The 3x3 rotation matrix (rows) of the quaternion q = (x, y, z, w), normalised first."""
    x, y, z, w = q
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0.0:
        raise ValueError(f'quaternion {tuple(q)}: zero or not finite, no rotation')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
            (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
            (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def quaternion_to_euler(q):
    """The angles (phi, theta, psi) of the quaternion q = (x, y, z, w) (any norm but zero), the inverse of
    euler_to_quaternion: theta in [-pi/2, pi/2], phi and psi in [-pi, pi].

    From R = Rz(psi) Ry(theta) Rx(phi): R31 = -sin theta, (R32, R33) = cos theta (sin phi, cos phi), and
    for any phi, sin phi R13 - cos phi R12 = sin psi and cos phi R22 - sin phi R23 = cos psi. Taking psi
    from the latter makes (phi, theta, psi) give R back to rounding even at pitch +-pi/2, where only
    psi - phi (theta = pi/2) or psi + phi (theta = -pi/2) is defined: there phi comes out 0. Near that
    point each angle alone is ill-conditioned (an error of about 1e-16 / cos theta), the rotation is not.
    """
    r = rotation_matrix(q)
    roll_sin, roll_cos = r[2][1], r[2][2]
    cos_pitch = math.hypot(roll_sin, roll_cos)
    theta = math.atan2(-r[2][0], cos_pitch)
    phi = math.atan2(roll_sin, roll_cos) if cos_pitch > 1e-15 else 0.0
    sp, cp = math.sin(phi), math.cos(phi)
    psi = math.atan2(sp * r[0][2] - cp * r[0][1], cp * r[1][1] - sp * r[1][2])
    return phi, theta, psi


def rotate(q, v):
    """The vector v (3 components) turned by the quaternion q = (x, y, z, w): R(q) v."""
    r = rotation_matrix(q)
    return tuple(row[0] * v[0] + row[1] * v[1] + row[2] * v[2] for row in r)


# ----- decimation ----------------------------------------------------------------------------------------

def decimation(stream_rate, pose_rate):
    """The integer factor n by which a stream of `stream_rate` (Hz) is thinned to about `pose_rate`: the
    nearest integer to their ratio (a half rounded up), at least 1, so the pose rate is stream_rate / n;
    0: no poses (pose_rate 0). Rounded rather than refused, so that a visualisation setting never stops a
    stack whose rate it does not divide."""
    if pose_rate <= 0.0:
        return 0
    return max(1, math.floor(stream_rate / pose_rate + 0.5))


class TickDecimator:
    """Which samples of a ticked stream carry a pose: the first of each block of `factor` ticks
    [k factor, (k + 1) factor). With consecutive ticks (lockstep) that is every tick that is a multiple of
    `factor`, so the choice is deterministic; a tick that comes again (a retransmit, a repeated reference
    window, the plant's crash sample) or an earlier one gets none, and after skipped ticks (a realtime
    overrun) the first tick of the next block has it. factor 0: never."""

    __slots__ = ('factor', '_next')

    def __init__(self, factor):
        if factor < 0:
            raise ValueError(f'decimation factor {factor}: must be >= 0')
        self.factor = int(factor)
        self._next = 0                 # the first tick that may carry the next pose

    def due(self, tick):
        n = self.factor
        if not n or tick < self._next:
            return False
        self._next = (tick // n + 1) * n
        return True


# ----- geometry_msgs/PoseStamped, serialized ---------------------------------------------------------------

class PoseEncoder:
    """The serialized (little-endian XCDR1, as rmw_fastrtps writes it) geometry_msgs/PoseStamped of an
    attitude, stamped, with frame_id `frame_id`, position zero and the orientation of eta.

    Layout after the 4-byte encapsulation header: header.stamp (int32 sec, uint32 nanosec), frame_id
    (uint32 length with the terminating NUL, the bytes, NUL), padding to a multiple of 8, then
    pose.position (3 float64) and pose.orientation (x, y, z, w float64). Padding bytes are zero."""

    def __init__(self, frame_id):
        text = frame_id.encode('utf-8') + b'\0'
        end = 8 + 4 + len(text)                      # the string's end, counted from after the header
        pad = -end % 8
        self.frame_id = frame_id
        self._struct = struct.Struct(f'<4siII{len(text)}s{pad}x7d')
        self._text = text

    def encode(self, stamp_ns, eta):
        """The message's bytes, stamped `stamp_ns` (integer ns), of the attitude eta (phi, theta, psi)."""
        x, y, z, w = euler_to_quaternion(eta)
        sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
        return self._struct.pack(b'\x00\x01\x00\x00', sec, nanosec, len(self._text), self._text,
                                 0.0, 0.0, 0.0, x, y, z, w)
