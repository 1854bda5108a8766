"""The paper's attitude dynamics compiled with numba: `rhs` is `HelicopterModel.acceleration` (model.py
beside this file) with the disturbance, operation for operation, so the same values to the last bit
(heli_offline/test/test_fast_simulation.py checks all 16 combinations of the model choices), and
`model_arguments` is the kernel's view of a HelicopterModel. No ROS import.

The plant's compiled RK4 step (heli_sim.compiled_plant) and the offline compiled core inline `rhs`; their
cache folders are named after this file's content too (heli_runtime.jit.kernel_cache), so an edit here
compiles them again.
"""

import math

import numpy as np

from heli_runtime.jit import numba_for

njit = numba_for(__file__).njit

# Layout of the model parameter vector `mp` the kernel reads.
C = 0           # c0 .. c15 at 0 .. 15
CD00, CD01, CD10, CD11, CD22, ROTOR_SPEED = 16, 17, 18, 19, 20, 21
MP_SIZE = 22


# Inlined into the kernel at numba's IR level: measured 10-30 % faster on this machine than a call per
# RK4 stage; the operations, so the results, are the same.
@njit(cache=True, nogil=True, inline='always')
def rhs(x0, x1, x2, x3, x4, x5, s_d, d_lon, d_lat, d_ped, mp, yaw_rate, a33_w2, m22_cos, dist):
    """dx/dt of the plant: `Plant._f` with `HelicopterModel.acceleration`, operation for operation;
    s_d = sin(freq t), the disturbance's phase at the stage's time (RK4's two midpoint stages share it)."""
    f1 = dist[0] + dist[1] * s_d
    f2 = dist[2] + dist[3] * s_d
    f3 = dist[4] + dist[5] * s_d
    phi, theta, psi, dtheta, dpsi = x0, x1, x2, x4, x5
    c0, c1, c2, c3, c4, c5, c6, c7 = mp[0], mp[1], mp[2], mp[3], mp[4], mp[5], mp[6], mp[7]
    c8, c9, c10, c11, c12, c13, c14, c15 = mp[8], mp[9], mp[10], mp[11], mp[12], mp[13], mp[14], mp[15]
    w = dpsi if yaw_rate else mp[ROTOR_SPEED]
    w2 = w * w
    v1 = mp[CD00] * d_lon + mp[CD01] * d_lat
    v2 = mp[CD10] * d_lon + mp[CD11] * d_lat
    v3 = mp[CD22] * d_ped
    a33 = c15 * w2 if a33_w2 else c15
    u1 = c8 * w2 * v1 + c9 * w + c10
    u2 = c11 * w2 * v2
    u3 = (c12 * w + c13) * v1 + a33 * v3 + c14 * w2 + c15
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    t1 = u1
    t2 = cp * u2 - sp * u3
    t3 = -st * u1 + sp * ct * u2 + cp * ct * u3
    c3psi = math.cos(c3 * psi)
    s = c6 * math.sin(2.0 * c3 * psi)
    m22 = c1 + c2 * (c3psi if m22_cos else c3psi * c3psi)
    r1 = t1 - c7 * cp - f1
    r2 = t2 - (s * dpsi * dtheta + s * dtheta * dpsi) - f2
    r3 = t3 + s * dtheta * dtheta - f3
    det = m22 * c5 - c4 * c4
    return (x3, x4, x5, r1 / c0, (c5 * r2 - c4 * r3) / det, (m22 * r3 - c4 * r2) / det)


def model_arguments(model):
    """The kernel's view of a HelicopterModel: the parameter vector `mp` and the flags of its choices
    (yaw-rate rotor speed, A33 = c15 W^2, M22 with cos instead of cos^2; the C_delta form is in mp)."""
    p = model.p
    mp = np.zeros(MP_SIZE)
    mp[C:C + 16] = [getattr(p, f'c{i}') for i in range(16)]
    cd = np.asarray(model.c_delta, dtype=float)
    mp[CD00], mp[CD01], mp[CD10], mp[CD11], mp[CD22] = cd[0, 0], cd[0, 1], cd[1, 0], cd[1, 1], cd[2, 2]
    mp[ROTOR_SPEED] = p.rotor_speed
    flags = np.array([p.rotor_speed_source == 'yaw_rate', p.a33 == 'c15_rotor_speed_squared', p.m22 == 'cos'],
                     dtype=np.int64)
    return mp, flags
