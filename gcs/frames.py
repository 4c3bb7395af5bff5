"""The one place where frames and thrust units are converted.

The paper, the mission files and ``gcs.control`` use local ENU metres (z up) and body FLU.
MAVLink and the vehicle simulator use local NED and body FRD, quaternions (w, x, y, z), and a
normalized thrust in 0..1. Both position maps are involutions, so each function here is its own
inverse:

    p_ned = (y, x, -z)_enu
    w_frd = (p, -q, -r)_flu
    R_ned<-frd = M R_enu<-flu D,  M = [[0,1,0],[1,0,0],[0,0,-1]],  D = diag(1, -1, -1)

Normalized thrust uses the hover-throttle model: u = f * thr_hover / (m g), with thr_hover the
vehicle's MPC_THR_HOVER. For a vehicle whose thrust is linear in u (PX4 SIH, our simulator)
thr_hover = m g / f_max and this is exactly u = f / f_max.
"""

from __future__ import annotations

import numpy as np

from gcs.control.path_following import GRAVITY  # standard gravity, as PX4's CONSTANTS_ONE_G
from gcs.control.so3 import Array

__all__ = [
    "GRAVITY",
    "M_ENU_NED",
    "D_FLU_FRD",
    "enu_to_ned",
    "ned_to_enu",
    "flu_to_frd",
    "frd_to_flu",
    "rot_enu_flu_to_ned_frd",
    "rot_ned_frd_to_enu_flu",
    "quat_mul",
    "quat_enu_flu_to_ned_frd",
    "quat_ned_frd_to_enu_flu",
    "thrust_newtons_to_normalized",
    "thrust_normalized_to_newtons",
    "yaw_enu_to_ned",
    "state_ned_to_enu",
    "command_enu_to_mavlink",
    "body_frd_to_ned",
]


M_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
D_FLU_FRD = np.diag([1.0, -1.0, -1.0])

_SWAP = np.array([1, 0, 2])
_NEG_Z = np.array([1.0, 1.0, -1.0])
_FLIP_YZ = np.array([1.0, -1.0, -1.0])
# quaternions of M (a half turn about (1, 1, 0)/sqrt 2) and D (a half turn about x)
_Q_M = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])
_Q_D = np.array([0.0, 1.0, 0.0, 0.0])


def enu_to_ned(v_enu: Array) -> Array:
    """Vector(s) in local ENU to local NED: (x, y, z) -> (y, x, -z)."""
    v = np.asarray(v_enu, dtype=float)
    return v[..., _SWAP] * _NEG_Z


ned_to_enu = enu_to_ned  # the map is an involution


def flu_to_frd(w_flu: Array) -> Array:
    """Body vector(s) FLU to FRD: (x, y, z) -> (x, -y, -z)."""
    return np.asarray(w_flu, dtype=float) * _FLIP_YZ


frd_to_flu = flu_to_frd  # the map is an involution


def rot_enu_flu_to_ned_frd(R_enu_flu: Array) -> Array:
    """R_ned<-frd = M R_enu<-flu D (batched)."""
    return M_ENU_NED @ np.asarray(R_enu_flu, dtype=float) @ D_FLU_FRD


rot_ned_frd_to_enu_flu = rot_enu_flu_to_ned_frd  # M and D are symmetric involutions


def quat_mul(p: Array, q: Array) -> Array:
    """Hamilton product p * q of quaternions (w, x, y, z), batched."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def _canonical(q: Array) -> Array:
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_enu_flu_to_ned_frd(q_enu_flu: Array) -> Array:
    """Attitude quaternion body FLU -> ENU to body FRD -> NED (w >= 0)."""
    return _canonical(quat_mul(quat_mul(_Q_M, q_enu_flu), _Q_D))


quat_ned_frd_to_enu_flu = quat_enu_flu_to_ned_frd  # same conjugation, an involution


def yaw_enu_to_ned(yaw_enu_rad: Array | float) -> Array:
    """Heading from +x (east) towards +y (north) to heading from north towards east."""
    return np.asarray(np.pi / 2.0 - np.asarray(yaw_enu_rad, dtype=float))


def thrust_newtons_to_normalized(f_n: Array, mass_kg: Array, hover_throttle: Array) -> Array:
    """Total thrust in newtons to normalized 0..1 (hover-throttle model, clipped)."""
    u = np.asarray(f_n, dtype=float) * hover_throttle / (np.asarray(mass_kg) * GRAVITY)
    return np.clip(u, 0.0, 1.0)


def thrust_normalized_to_newtons(u: Array, mass_kg: Array, hover_throttle: Array) -> Array:
    """Inverse of :func:`thrust_newtons_to_normalized` (without the clip)."""
    return np.asarray(u, dtype=float) * np.asarray(mass_kg) * GRAVITY / hover_throttle


_R_SIGNS = _NEG_Z[:, None] * _FLIP_YZ[None, :]  # (M R D)_ij = s_i t_j R_{swap(i), j}


def state_ned_to_enu(
    pos_ned: Array, vel_ned: Array, q_ned_frd: Array
) -> tuple[Array, Array, Array]:
    """ODOMETRY-like state (NED / FRD) to the controller's x, v (ENU) and R (ENU <- FLU).

    R_enu<-flu = M R_ned<-frd D, done as a row swap and a sign pattern (M and D are signed
    permutations), which is the same as :func:`rot_ned_frd_to_enu_flu` but cheaper.
    """
    from gcs.control.so3 import quat_to_rot

    R_ned = quat_to_rot(q_ned_frd)
    return ned_to_enu(pos_ned), ned_to_enu(vel_ned), R_ned[..., _SWAP, :] * _R_SIGNS


def command_enu_to_mavlink(
    f_n: Array, omega_flu: Array, mass_kg: Array, hover_throttle: Array
) -> tuple[Array, Array]:
    """Controller output (f in N, omega_c in FLU) to SET_ATTITUDE_TARGET (rates FRD, 0..1)."""
    return flu_to_frd(omega_flu), thrust_newtons_to_normalized(f_n, mass_kg, hover_throttle)


def body_frd_to_ned(
    q_ned_frd: tuple[float, ...], v_frd: tuple[float, ...]
) -> tuple[float, float, float]:
    """One body FRD vector in local NED, R(q) v, for a unit quaternion (w, x, y, z): plain
    floats, for the ground's every ODOMETRY sample (PX4 sends its velocity in body FRD), where
    numpy's calls on one vector cost ten times the arithmetic."""
    w, x, y, z = q_ned_frd
    a, b, c = v_frd
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return (
        (ww + xx - yy - zz) * a + 2.0 * (xy - wz) * b + 2.0 * (xz + wy) * c,
        2.0 * (xy + wz) * a + (ww - xx + yy - zz) * b + 2.0 * (yz - wx) * c,
        2.0 * (xz - wy) * a + 2.0 * (yz + wx) * b + (ww - xx - yy + zz) * c,
    )
