"""A simulated vehicle's truth as the ground hears it: HIL_STATE_QUATERNION (PX4 SIH's
ground-truth topics; vehicle-sim sends the same), placed in the vehicle's local frame by the
origin that its GPS_GLOBAL_ORIGIN names (gcs.mavlink.geodesy).

The ground flies on the vehicle's estimate (ODOMETRY); the truth only feeds the figures
"against the truth" (gcs.summary), so that estimate noise can be told from coordination. PX4
v1.16 leaves the message's time stamp at 0, so a sample is dated by its arrival, as the
control loop dates ODOMETRY, and the tick carries both forward by their ages.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs.mavlink.codec import mavlink2
from gcs.mavlink.geodesy import Origin, geodetic_to_ned

__all__ = ["TruthFeed", "truth_rows", "TRUTH_RATE_HZ", "TRUTH_ID", "ORIGIN_ID"]

TRUTH_RATE_HZ = 25.0
"""HIL_STATE_QUATERNION's rate when asked for: PX4's own for showing SIH's truth."""
TRUTH_ID = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
ORIGIN_ID = mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN


class TruthFeed:
    """The newest truth of one vehicle: position and velocity NED in its local frame."""

    def __init__(self) -> None:
        self.origin: Origin | None = None
        self.row: tuple[float, ...] | None = None
        """(north, east, down, vn, ve, vd) of the newest sample, m and m/s."""
        self.at = -math.inf
        """Local clock when it arrived, s."""
        self.frozen = False
        """The origin is kept from now on (freeze)."""

    def freeze(self) -> None:
        """Keep the present origin: the truth's frame offset has been taken against it (PX4's
        EKF2 moves its origin while it settles: its altitude came 0 first, then 0.3-0.6 m
        off SIH's own, in the first second; a later reset would move the truth by as much)."""
        self.frozen = True

    def on_origin(self, m: Any, now: float) -> None:
        if not self.frozen:
            self.origin = Origin(m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)

    def on_state(self, m: Any, now: float) -> None:
        """A HIL_STATE_QUATERNION parsed by pymavlink."""
        self.on_fields(m.lat, m.lon, m.alt, m.vx, m.vy, m.vz, now)

    def on_fields(
        self, lat: int, lon: int, alt: int, vx: int, vy: int, vz: int, now: float
    ) -> None:
        """HIL_STATE_QUATERNION's position (1e-7 degrees, mm) and velocity (cm/s) as sent."""
        if self.origin is None:
            return  # no frame to place it in yet
        pos = geodetic_to_ned(lat * 1e-7, lon * 1e-7, alt * 1e-3, self.origin)
        self.row = (*pos, vx * 0.01, vy * 0.01, vz * 0.01)
        self.at = now

    def sample(self, now: float) -> tuple[tuple[float, ...], float]:
        """The newest sample and its age at ``now`` (NaNs and 0 before the first)."""
        if self.row is None:
            return (math.nan,) * 6, 0.0
        return self.row, now - self.at


def truth_rows(feeds: list[TruthFeed], now: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(N, 6) truths and (N,) ages of a fleet's feeds, None where none has been heard."""
    if not any(f.row is not None for f in feeds):
        return None
    rows, ages = zip(*(f.sample(now) for f in feeds), strict=True)
    return np.array(rows, dtype=float), np.array(ages, dtype=float)
