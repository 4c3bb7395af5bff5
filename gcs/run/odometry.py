"""One ODOMETRY sample as the ground takes it: checked, its quaternion normalized, its
velocity in NED (rotated from body FRD where its child_frame_id says BODY_FRD), as 13 plain
floats for the control loop (gcs.run.link), and as arrays only when asked for."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.frames import body_frd_to_ned
from gcs.mavlink.hot import finite_fields

__all__ = ["Odometry", "odometry_row", "MAV_FRAME_BODY_FRD"]

MAV_FRAME_BODY_FRD = 12


@dataclass(frozen=True)
class Odometry:
    pos_ned: NDArray[np.float64]
    vel_ned: NDArray[np.float64]
    q_ned_frd: NDArray[np.float64]
    rates_frd: NDArray[np.float64]
    time_usec: int
    arrival: float
    """Local clock when its datagram arrived, s."""

    @classmethod
    def from_row(cls, row: tuple[float, ...], time_usec: int, arrival: float) -> Odometry:
        a = np.array(row, dtype=float)
        return cls(a[0:3], a[3:6], a[6:10], a[10:13], time_usec, arrival)


def odometry_row(
    pose: tuple[float, ...], vel: tuple[float, ...], rates: tuple[float, ...], child_frame: int
) -> tuple[float, ...] | None:
    """pose: x y z (NED) and q (NED -> FRD); vel in NED, or in FRD when ``child_frame`` is
    BODY_FRD -> position NED, velocity NED, unit q, rates FRD; None if not finite or q is
    zero. Plain floats, checked without numpy (this runs for every sample)."""
    qn = math.sqrt(pose[3] ** 2 + pose[4] ** 2 + pose[5] ** 2 + pose[6] ** 2)
    if not finite_fields(*pose, *vel, *rates) or qn < 0.5:
        return None
    q = tuple(c / qn for c in pose[3:])
    if child_frame == MAV_FRAME_BODY_FRD:
        vel = body_frd_to_ned(q, vel)
    return (*pose[:3], *vel, *q, *rates)
