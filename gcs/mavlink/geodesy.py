"""Where a vehicle's local NED frame lies on the Earth, as PX4 puts it there.

MAVLink carries positions on the Earth as latitude and longitude in 1e-7 degrees and altitude
in millimetres (GLOBAL_POSITION_INT, HIL_STATE_QUATERNION, GPS_GLOBAL_ORIGIN). PX4 maps them to
its local frame by an azimuthal equidistant projection about the local frame's origin (its
``MapProjection``: the distance from the origin along the great circle is kept, on a sphere of
6,371 km), and z is the origin's altitude less the altitude. Both sides here use the same map:
vehicle-sim to say where its vehicles are, the ground to read where PX4 SIH's and
vehicle-sim's truths are (gcs.run.truth). At 1e-7 degrees a message's position is good to
about 1 cm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["EARTH_RADIUS_M", "Origin", "SIH_ORIGIN", "geodetic_to_ned", "ned_to_geodetic"]

EARTH_RADIUS_M = 6371000.0
"""PX4's CONSTANTS_RADIUS_OF_EARTH."""


@dataclass(frozen=True)
class Origin:
    """A local frame's origin: latitude and longitude in degrees, altitude (AMSL) in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float


SIH_ORIGIN = Origin(47.397742, 8.545594, 489.4)
"""PX4 SIH's default home (SIH_LOC_LAT0, SIH_LOC_LON0, SIH_LOC_H0): vehicle-sim's origin."""


def ned_to_geodetic(pos_ned: Array, origin: Origin) -> tuple[Array, Array, Array]:
    """Latitude and longitude (degrees) and altitude (m) of (..., 3) local NED positions."""
    x = np.asarray(pos_ned[..., 0]) / EARTH_RADIUS_M
    y = np.asarray(pos_ned[..., 1]) / EARTH_RADIUS_M
    lat0, lon0 = np.radians(origin.lat_deg), np.radians(origin.lon_deg)
    c = np.hypot(x, y)
    sin_c, cos_c = np.sin(c), np.cos(c)
    safe_c = np.where(c > 0.0, c, 1.0)
    lat = np.arcsin(cos_c * np.sin(lat0) + np.where(c > 0.0, x * sin_c * np.cos(lat0) / safe_c, 0))
    lon = lon0 + np.arctan2(y * sin_c, c * np.cos(lat0) * cos_c - x * np.sin(lat0) * sin_c)
    lon = np.where(c > 0.0, lon, lon0)
    return np.degrees(lat), np.degrees(lon), origin.alt_m - np.asarray(pos_ned[..., 2])


def geodetic_to_ned(lat_deg: Array, lon_deg: Array, alt_m: Array, origin: Origin) -> Array:
    """(..., 3) local NED positions of latitudes and longitudes (degrees) and altitudes (m)."""
    lat, dlon = np.radians(lat_deg), np.radians(lon_deg) - np.radians(origin.lon_deg)
    lat0 = np.radians(origin.lat_deg)
    cos_arg = np.sin(lat0) * np.sin(lat) + np.cos(lat0) * np.cos(lat) * np.cos(dlon)
    c = np.arccos(np.clip(cos_arg, -1.0, 1.0))
    k = np.where(c > 0.0, c / np.sin(np.where(c > 0.0, c, 1.0)), 1.0)
    north = k * (np.cos(lat0) * np.sin(lat) - np.sin(lat0) * np.cos(lat) * np.cos(dlon))
    east = k * np.cos(lat) * np.sin(dlon)
    down = np.asarray(origin.alt_m) - np.asarray(alt_m, dtype=float)
    return np.stack(
        np.broadcast_arrays(north * EARTH_RADIUS_M, east * EARTH_RADIUS_M, down), axis=-1
    )
