"""The onboard position controller of the autonomous modes (Hold, Takeoff, Land), batched, NED.

A PD loop on position and velocity gives the acceleration, the thrust vector follows from it
(tilt limited), and a proportional attitude loop on SO(3) gives body rates (FRD) for the inner
loop; thrust is normalized with the vehicle's MPC_THR_HOVER. Deliberately simple: these modes
only have to hold, climb and descend safely, as PX4's do when the ground program stops.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vehicle_sim.model.params import GRAVITY

Array = NDArray[np.float64]

__all__ = ["position_control", "attitude_rates"]

KP_POS = 1.8  # 1/s^2
KD_VEL = 2.6  # 1/s
K_ATT = 6.0  # 1/s
MAX_ACC = 4.0  # m/s^2, horizontal and vertical demand limit
MAX_TILT = np.deg2rad(35.0)


def position_control(
    pos_ned: Array,
    vel_ned: Array,
    R_ned_frd: Array,
    target_pos_ned: Array,
    target_vel_ned: Array,
    yaw_ned: Array,
    hover_throttle: Array,
) -> tuple[Array, Array]:
    """Body rates (N, 3; rad/s FRD) and normalized thrust (N,) to reach the targets."""
    acc = KP_POS * (target_pos_ned - pos_ned) + KD_VEL * (target_vel_ned - vel_ned)
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    acc = acc * np.minimum(1.0, MAX_ACC / np.maximum(norm, 1e-9))
    # specific thrust vector (points up, i.e. -z in NED): a - g e3
    T = acc - np.array([0.0, 0.0, GRAVITY])
    horiz = np.linalg.norm(T[:, :2], axis=1)
    vert = -T[:, 2]
    max_h = np.maximum(vert, 0.1) * np.tan(MAX_TILT)
    scale = np.minimum(1.0, max_h / np.maximum(horiz, 1e-9))
    T[:, :2] *= scale[:, None]
    zb_des = -T / np.linalg.norm(T, axis=1, keepdims=True)
    xc = np.stack([np.cos(yaw_ned), np.sin(yaw_ned), np.zeros_like(yaw_ned)], axis=1)
    yb = np.cross(zb_des, xc)
    yb /= np.linalg.norm(yb, axis=1, keepdims=True)
    xb = np.cross(yb, zb_des)
    R_des = np.stack([xb, yb, zb_des], axis=2)
    rates = attitude_rates(R_ned_frd, R_des)
    zb = R_ned_frd[:, :, 2]
    f_specific = np.maximum(-(T * zb).sum(axis=1), 0.0)  # per unit mass, along the body axis
    thrust = np.clip(f_specific / GRAVITY * hover_throttle, 0.0, 1.0)
    return rates, thrust


def attitude_rates(R_ned_frd: Array, R_des: Array) -> Array:
    """Proportional attitude loop on SO(3): rates = -K_ATT vee-part of R_des^T R (FRD)."""
    E = np.swapaxes(R_des, 1, 2) @ R_ned_frd
    e = 0.5 * np.stack(
        [E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], axis=1
    )
    return -K_ATT * e
