"""Telemetry messages built from one consistent snapshot of a vehicle (NED / FRD, SI units).

Times: ``time_boot_ms`` and ``time_usec`` both count from the instance's boot on the same clock,
so every message of one snapshot carries the same instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.codec import mavlink2
from gcs.mavlink.hot import hot_message
from gcs.mavlink.px4_modes import BASE_CUSTOM_ENABLED, BASE_SAFETY_ARMED, FlightMode
from vehicle_sim.model.rotation import quat_yaw

__all__ = [
    "Snapshot",
    "BUILDERS",
    "DEFAULT_RATES_HZ",
    "MAX_RATES_HZ",
    "GCS_RATES_HZ",
    "Built",
    "message",
    "heartbeat",
    "autopilot_version",
]

NAN21 = [math.nan] * 21
Built = tuple[int, tuple[Any, ...]]
"""A message as its id and the arguments of the dialect's ``<name>_encode``, in their order
(framed by gcs.mavlink.hot.HotEncoder, or made a pymavlink message by :func:`message`)."""
MAV_FRAME_LOCAL_NED = 1


@dataclass(frozen=True)
class Snapshot:
    boot_us: int
    pos_ned: NDArray[np.float64]
    vel_ned: NDArray[np.float64]
    q: NDArray[np.float64]
    """(w, x, y, z), body FRD to NED."""
    rates_frd: NDArray[np.float64]
    armed: bool
    landed: bool
    mode: FlightMode
    home_ned: NDArray[np.float64]
    ready_to_arm: bool = True
    """The pre-arm checks pass (SYS_STATUS's MAV_SYS_STATUS_PREARM_CHECK health bit)."""

    @property
    def yaw_rad(self) -> float:
        """Heading of the body's x axis from north, rad (NED)."""
        return quat_yaw(self.q)


def message(built: Built) -> Any:
    """The pymavlink message of a built one (for pymavlink's packing: signed frames)."""
    return hot_message(*built)


def _ms(s: Snapshot) -> int:
    return (s.boot_us // 1000) & 0xFFFFFFFF


def heartbeat(s: Snapshot) -> Built:
    base = BASE_CUSTOM_ENABLED | (BASE_SAFETY_ARMED if s.armed else 0)
    status = mavlink2.MAV_STATE_ACTIVE if s.armed else mavlink2.MAV_STATE_STANDBY
    return mavlink2.MAVLINK_MSG_ID_HEARTBEAT, (
        mavlink2.MAV_TYPE_QUADROTOR,
        mavlink2.MAV_AUTOPILOT_PX4,
        base,
        s.mode.custom_mode,
        status,
    )


def odometry(s: Snapshot) -> Built:
    """As PX4 v1.16 sends EKF2's odometry: pose in LOCAL_NED and the velocity with
    child_frame_id LOCAL_NED too (PX4 names the velocity's frame there, the estimator's); the
    angular rates are body FRD."""
    p, q, w, v = s.pos_ned, s.q, s.rates_frd, s.vel_ned
    return mavlink2.MAVLINK_MSG_ID_ODOMETRY, (
        s.boot_us,
        MAV_FRAME_LOCAL_NED,
        MAV_FRAME_LOCAL_NED,
        float(p[0]),
        float(p[1]),
        float(p[2]),
        [float(c) for c in q],
        float(v[0]),
        float(v[1]),
        float(v[2]),
        float(w[0]),
        float(w[1]),
        float(w[2]),
        NAN21,
        NAN21,
        0,
        mavlink2.MAV_ESTIMATOR_TYPE_NAIVE,
        100,
    )


def attitude_quaternion(s: Snapshot) -> Built:
    q, w = s.q, s.rates_frd
    return mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, (
        _ms(s),
        float(q[0]),
        float(q[1]),
        float(q[2]),
        float(q[3]),
        float(w[0]),
        float(w[1]),
        float(w[2]),
        [0.0, 0.0, 0.0, 0.0],
    )


def attitude(s: Snapshot) -> Built:
    """Euler angles (FRD -> NED, ZYX) and body rates, as ground stations draw them."""
    w, x, y, z = (float(c) for c in s.q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    r = s.rates_frd
    return mavlink2.MAVLINK_MSG_ID_ATTITUDE, (
        _ms(s),
        roll,
        pitch,
        yaw,
        float(r[0]),
        float(r[1]),
        float(r[2]),
    )


HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 489.4
"""Where the local frame's origin lies on Earth: PX4 SIH's defaults (SIH_LOC_LAT0/LON0/H0)."""
EARTH_RADIUS_M = 6371000.0


def global_position_int(s: Snapshot) -> Built:
    """The local position on a flat Earth around SIH's home, for maps (QGroundControl)."""
    n, e, d = (float(c) for c in s.pos_ned)
    lat = HOME_LAT_DEG + math.degrees(n / EARTH_RADIUS_M)
    lon = HOME_LON_DEG + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
    v = s.vel_ned
    yaw = math.atan2(2 * (s.q[0] * s.q[3] + s.q[1] * s.q[2]), 1 - 2 * (s.q[2] ** 2 + s.q[3] ** 2))
    return mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, (
        _ms(s),
        int(round(lat * 1e7)),
        int(round(lon * 1e7)),
        int(round((HOME_ALT_M - d) * 1000)),
        int(round(-d * 1000)),
        int(round(float(v[0]) * 100)),
        int(round(float(v[1]) * 100)),
        int(round(float(v[2]) * 100)),
        int(round(math.degrees(yaw) % 360 * 100)),
    )


def local_position_ned(s: Snapshot) -> Built:
    p, v = s.pos_ned, s.vel_ned
    return mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, (
        _ms(s),
        float(p[0]),
        float(p[1]),
        float(p[2]),
        float(v[0]),
        float(v[1]),
        float(v[2]),
    )


def extended_sys_state(s: Snapshot) -> Built:
    landed = mavlink2.MAV_LANDED_STATE_ON_GROUND if s.landed else mavlink2.MAV_LANDED_STATE_IN_AIR
    return mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, (mavlink2.MAV_VTOL_STATE_UNDEFINED, landed)


_SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | 0x20 | 0x8000  # gyro, accel, mag, baro, ... rate control
PREARM_CHECK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK


def sys_status(s: Snapshot) -> Built:
    """As PX4 v1.16: the pre-arm bit appears in the health field only, when the checks pass."""
    health = _SENSORS | (PREARM_CHECK if s.ready_to_arm else 0)
    return mavlink2.MAVLINK_MSG_ID_SYS_STATUS, (
        _SENSORS,
        _SENSORS,
        health,
        100,
        16000,
        -1,
        100,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def home_position(s: Snapshot) -> Built:
    h = s.home_ned
    return mavlink2.MAVLINK_MSG_ID_HOME_POSITION, (
        0,
        0,
        0,
        float(h[0]),
        float(h[1]),
        float(h[2]),
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        s.boot_us,
    )


def autopilot_version(sysid: int) -> Built:
    caps = (
        mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    )
    version = (1 << 24) | (16 << 16) | (0 << 8) | 255  # PX4 v1.16.0 (release), as it stands in for
    return mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, (
        caps,
        version,
        0,
        0,
        0,
        [0] * 8,
        [0] * 8,
        [0] * 8,
        0,
        0,
        sysid,
        [0] * 18,
    )


# message id -> builder, for streams and REQUEST_MESSAGE
BUILDERS = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mavlink2.MAVLINK_MSG_ID_ODOMETRY: odometry,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
}

DEFAULT_RATES_HZ = {
    # PX4 v1.16's onboard (API) link defaults
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink2.MAVLINK_MSG_ID_ODOMETRY: 30.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}

GCS_RATES_HZ = {
    # PX4 v1.16's GCS link in SITL (udp 18570+i -> 14550): its "normal" mode and px4-rc.mavlink
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}

MAX_RATES_HZ = {
    # a stream is sent at most as often as its source updates: EKF2 publishes at 100 Hz
    # (EKF2_PREDICT_US), so ODOMETRY asked at 400 Hz arrives at ~100 Hz, as on PX4
    mavlink2.MAVLINK_MSG_ID_ODOMETRY: 100.0,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 100.0,
}
