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

import math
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
    """Latitude and longitude (degrees) and altitude (m) of (..., 3) local NED positions:
    PX4's ``MapProjection::reproject``, position by position in plain floats (a simulator
    process holds a few vehicles, and numpy's calls on one position cost ten times the
    arithmetic)."""
    pos = np.asarray(pos_ned, dtype=float)
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    o = (lat0, lon0, math.sin(lat0), math.cos(lat0), origin.alt_m)  # the origin's, once
    rows = [_reproject(n, e, d, *o) for n, e, d in pos.reshape(-1, 3).tolist()]
    out = np.array(rows, dtype=float).reshape(pos.shape)
    return out[..., 0], out[..., 1], out[..., 2]


def _reproject(
    north: float,
    east: float,
    down: float,
    lat0: float,
    lon0: float,
    sin_lat0: float,
    cos_lat0: float,
    alt0: float,
) -> tuple[float, ...]:
    """One position of :func:`ned_to_geodetic`, the origin's angles (rad) and sines given."""
    x, y = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
    c = math.hypot(x, y)
    alt = alt0 - down
    if c == 0.0:
        return math.degrees(lat0), math.degrees(lon0), alt
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * sin_lat0 + x * sin_c * cos_lat0 / c)
    lon = lon0 + math.atan2(y * sin_c, c * cos_lat0 * cos_c - x * sin_lat0 * sin_c)
    return math.degrees(lat), math.degrees(lon), alt


def geodetic_to_ned(
    lat_deg: float, lon_deg: float, alt_m: float, origin: Origin
) -> tuple[float, float, float]:
    """The local NED position (north, east, down), m, of a latitude and longitude (degrees)
    and an altitude (m): PX4's ``MapProjection::project``. The ground reads one message at a
    time (25 a second a vehicle), so this is plain floats: a tenth of numpy's time on scalars."""
    lat, dlon = math.radians(lat_deg), math.radians(lon_deg) - math.radians(origin.lon_deg)
    lat0 = math.radians(origin.lat_deg)
    sin_lat, cos_lat, sin_lat0, cos_lat0 = (
        math.sin(lat),
        math.cos(lat),
        math.sin(lat0),
        math.cos(lat0),
    )
    cos_dlon = math.cos(dlon)
    c = math.acos(min(1.0, max(-1.0, sin_lat0 * sin_lat + cos_lat0 * cos_lat * cos_dlon)))
    k = c / math.sin(c) if c > 0.0 else 1.0
    north = k * (cos_lat0 * sin_lat - sin_lat0 * cos_lat * cos_dlon)
    east = k * cos_lat * math.sin(dlon)
    return north * EARTH_RADIUS_M, east * EARTH_RADIUS_M, origin.alt_m - alt_m
