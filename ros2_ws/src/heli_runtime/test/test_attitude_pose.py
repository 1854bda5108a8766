"""heli_runtime.attitude_pose: the model's Euler angles as a quaternion (against scipy's Rotation, an
independent implementation), its inverse, the pose decimation and the serialized PoseStamped (against
rclpy's own serialization)."""

import itertools
import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from heli_runtime.attitude_pose import (
    PoseEncoder,
    TickDecimator,
    decimation,
    euler_to_quaternion,
    quaternion_to_euler,
    rotate,
    rotation_matrix,
)

TOL = 1e-12
PI, HALF_PI = math.pi, 0.5 * math.pi
# Angles at and near the edges: +-pi (roll, yaw wrap), +-pi/2 (pitch: gimbal lock), zero.
EDGE = (0.0, 1e-9, -1e-9, PI, -PI, PI - 1e-9, -PI + 1e-9, HALF_PI, -HALF_PI, HALF_PI - 1e-9, -HALF_PI + 1e-9,
        HALF_PI + 1e-9, 1.0, -2.5)


def _angles():
    rng = random.Random(11)
    grid = list(itertools.product(EDGE, repeat=3))
    rand = [(rng.uniform(-PI, PI), rng.uniform(-HALF_PI, HALF_PI), rng.uniform(-PI, PI)) for _ in range(2000)]
    return grid + rand


ANGLES = _angles()


def _same_rotation(q, r):
    """|q - r| or |q + r| (q and -q are one rotation), the smaller."""
    q, r = np.asarray(q), np.asarray(r)
    return min(np.max(np.abs(q - r)), np.max(np.abs(q + r)))


def test_quaternion_equals_scipys_intrinsic_zyx():
    """R(eta) = Rz(psi) Ry(theta) Rx(phi): scipy's intrinsic 'ZYX' of (psi, theta, phi), which is its
    extrinsic 'xyz' of (phi, theta, psi); scipy's quaternions are (x, y, z, w) too."""
    for eta in ANGLES:
        q = euler_to_quaternion(eta)
        intrinsic = Rotation.from_euler('ZYX', [eta[2], eta[1], eta[0]])
        extrinsic = Rotation.from_euler('xyz', eta)
        assert _same_rotation(q, intrinsic.as_quat()) <= TOL, eta
        assert _same_rotation(q, extrinsic.as_quat()) <= TOL, eta
        assert abs(math.fsum(c * c for c in q) - 1.0) <= TOL, eta
        np.testing.assert_allclose(rotation_matrix(q), intrinsic.as_matrix(), rtol=0, atol=TOL, err_msg=str(eta))


def test_body_to_world_meaning():
    """Body axes in world axes: yaw alone turns the nose (body x) toward world +y; pitch alone tips it
    toward world -z; roll alone turns body y toward world +z."""
    a = 0.3
    np.testing.assert_allclose(rotate(euler_to_quaternion((0, 0, a)), (1, 0, 0)), (math.cos(a), math.sin(a), 0),
                               atol=TOL)
    np.testing.assert_allclose(rotate(euler_to_quaternion((0, a, 0)), (1, 0, 0)), (math.cos(a), 0, -math.sin(a)),
                               atol=TOL)
    np.testing.assert_allclose(rotate(euler_to_quaternion((a, 0, 0)), (0, 1, 0)), (0, math.cos(a), math.sin(a)),
                               atol=TOL)
    # Order: the yaw is applied about the world z axis after pitch and roll (outermost), not before.
    eta = (0.4, -0.7, 1.9)
    yaw_then = Rotation.from_euler('z', eta[2]) * Rotation.from_euler('y', eta[1]) * Rotation.from_euler('x', eta[0])
    assert _same_rotation(euler_to_quaternion(eta), yaw_then.as_quat()) <= TOL


def test_inverse_gives_the_same_rotation_everywhere():
    """quaternion_to_euler then euler_to_quaternion: the same rotation to 1e-12, at gimbal lock too."""
    for eta in ANGLES:
        q = euler_to_quaternion(eta)
        back = quaternion_to_euler(q)
        assert _same_rotation(euler_to_quaternion(back), q) <= TOL, (eta, back)
        assert -HALF_PI <= back[1] <= HALF_PI and abs(back[0]) <= PI and abs(back[2]) <= PI


def _wrapped(a, b):
    return abs(math.remainder(a - b, 2.0 * PI))


def test_inverse_gives_the_angles_away_from_gimbal_lock():
    """Away from pitch +-pi/2 each angle comes back to 1e-12 (phi and psi modulo 2 pi), as scipy's."""
    checked = 0
    for eta in ANGLES:
        if abs(eta[1]) > HALF_PI - 1e-3:
            continue
        back = quaternion_to_euler(euler_to_quaternion(eta))
        assert _wrapped(back[0], eta[0]) <= TOL and abs(back[1] - eta[1]) <= TOL and _wrapped(back[2], eta[2]) <= TOL, \
            (eta, back)
        psi, theta, phi = Rotation.from_quat(euler_to_quaternion(eta)).as_euler('ZYX')
        assert _wrapped(back[0], phi) <= TOL and abs(back[1] - theta) <= TOL and _wrapped(back[2], psi) <= TOL
        checked += 1
    assert checked > 1000


def test_gimbal_lock_keeps_the_defined_combination():
    """At pitch +pi/2 only psi - phi is defined (psi + phi at -pi/2): phi comes out 0, psi carries it."""
    phi, theta, psi = quaternion_to_euler(euler_to_quaternion((0.3, HALF_PI, 1.0)))
    assert (phi, abs(theta - HALF_PI) <= TOL) == (0.0, True) and abs(psi - 0.7) <= TOL
    phi, theta, psi = quaternion_to_euler(euler_to_quaternion((0.3, -HALF_PI, 1.0)))
    assert phi == 0.0 and abs(theta + HALF_PI) <= TOL and abs(psi - 1.3) <= TOL


def test_a_scaled_quaternion_is_normalised_and_a_zero_one_refused():
    q = euler_to_quaternion((0.1, 0.2, 0.3))
    back = quaternion_to_euler(tuple(3.0 * c for c in q))
    assert max(abs(a - b) for a, b in zip(back, (0.1, 0.2, 0.3))) <= TOL
    with pytest.raises(ValueError, match='zero or not finite'):
        rotation_matrix((0.0, 0.0, 0.0, 0.0))


# ----- decimation -----

def test_decimation_factor():
    assert decimation(500.0, 50.0) == 10
    assert decimation(500.0, 0.0) == 0            # off
    assert decimation(500.0, 1000.0) == 1         # never faster than the stream
    assert decimation(500.0, 40.0) == 13          # 12.5: a half rounds up
    assert decimation(125.0, 50.0) == 3
    assert decimation(1000.0, 50.0) == 20


def test_tick_decimator():
    every_tenth = TickDecimator(10)
    assert [k for k in range(35) if every_tenth.due(k)] == [0, 10, 20, 30]
    again = TickDecimator(10)
    # A tick again (retransmit, repeated window) or an earlier one: no second pose.
    assert [again.due(k) for k in (0, 0, 1, 10, 10, 9, 11, 20)] == [True, False, False, True, False, False,
                                                                   False, True]
    skipped = TickDecimator(10)
    # Ticks 9..12 skipped (a realtime overrun): the first tick of the next block has it.
    assert [k for k in (0, 5, 8, 13, 19, 20, 41, 45) if skipped.due(k)] == [0, 13, 20, 41]
    off = TickDecimator(0)
    assert not any(off.due(k) for k in range(100))
    with pytest.raises(ValueError):
        TickDecimator(-1)


# ----- the serialized PoseStamped -----

@pytest.mark.parametrize('frame_id', ['', 'w', 'wo', 'wor', 'worl', 'world', 'world_', 'world_fr', 'wörld'])
def test_pose_bytes_are_geometry_msgs_pose_stamped(frame_id):
    """Every frame id length modulo 8: rclpy reads the bytes as the message, and the bytes equal rclpy's
    own serialization (but for padding, which rmw leaves unset and this module writes zero)."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message, serialize_message
    eta = (0.2, -1.1, 3.0)
    stamp_ns = 1_700_000_123_456_789_012
    data = PoseEncoder(frame_id).encode(stamp_ns, eta)
    msg = deserialize_message(data, PoseStamped)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp_ns, 1_000_000_000)
    assert msg.header.frame_id == frame_id
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (0.0, 0.0, 0.0)
    o = msg.pose.orientation
    assert (o.x, o.y, o.z, o.w) == euler_to_quaternion(eta)
    expected = serialize_message(msg)
    assert len(data) == len(expected)
    string_end = 4 + 12 + len(frame_id.encode()) + 1         # header, stamp, length, text with its NUL
    pad_end = 4 + -(-(string_end - 4) // 8) * 8              # the position, aligned to 8 after the header
    assert data[:string_end] == expected[:string_end] and data[pad_end:] == expected[pad_end:]
    assert data[string_end:pad_end] == bytes(pad_end - string_end)
