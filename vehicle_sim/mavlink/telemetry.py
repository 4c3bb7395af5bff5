"""Telemetry messages built from one consistent snapshot of a vehicle (NED / FRD, SI units).

Times: ``time_boot_ms`` and ``time_usec`` both count from the instance's boot on the same clock,
so every message of one snapshot carries the same instant.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.codec import mavlink2
from gcs.mavlink.geodesy import SIH_ORIGIN, ned_to_geodetic
from gcs.mavlink.hot import hot_message, record_args, record_dtype
from gcs.mavlink.px4_modes import BASE_CUSTOM_ENABLED, BASE_SAFETY_ARMED, FlightMode
from vehicle_sim.model.rotation import quat_yaw, quat_yaws

__all__ = [
    "Snapshot",
    "StateRows",
    "BATCHED",
    "BUILDERS",
    "DEFAULT_RATES_HZ",
    "MAX_RATES_HZ",
    "GCS_RATES_HZ",
    "Built",
    "message",
    "heartbeat",
    "autopilot_version",
]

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
    true_pos_ned: NDArray[np.float64] | None = None
    """The simulated truth, where the reported state is an estimate's (None: the same)."""
    true_vel_ned: NDArray[np.float64] | None = None

    @property
    def yaw_rad(self) -> float:
        """Heading of the body's x axis from north, rad (NED)."""
        return quat_yaw(self.q)


def message(built: Built) -> Any:
    """The pymavlink message of a built one (for pymavlink's packing: signed frames)."""
    return hot_message(*built)


def _ms(boot_us: int) -> int:
    return (boot_us // 1000) & 0xFFFFFFFF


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


@dataclass(frozen=True)
class StateRows:
    """The reported state of k vehicles at one instant (rows of a host's fleet view, or one
    Snapshot): what the stream messages of :data:`BATCHED` are made of."""

    boot_us: int
    pos_ned: NDArray[np.float64]
    """(k, 3)"""
    vel_ned: NDArray[np.float64]
    q: NDArray[np.float64]
    """(k, 4): (w, x, y, z), body FRD to NED."""
    rates_frd: NDArray[np.float64]

    @classmethod
    def of(cls, s: Snapshot) -> StateRows:
        return cls(s.boot_us, s.pos_ned[None], s.vel_ned[None], s.q[None], s.rates_frd[None])


Records = NDArray[np.void]


def _records(msg_id: int, s: StateRows) -> Records:
    return np.zeros(len(s.pos_ned), record_dtype(mavlink2.mavlink_map[msg_id]))


def _xyz(r: Records, names: tuple[str, str, str], v: NDArray[np.float64]) -> None:
    for k, name in enumerate(names):
        r[name] = v[:, k]


def odometry_records(s: StateRows) -> Records:
    """As PX4 v1.16 sends EKF2's odometry: pose in LOCAL_NED and the velocity with
    child_frame_id LOCAL_NED too (PX4 names the velocity's frame there, the estimator's); the
    angular rates are body FRD."""
    r = _records(mavlink2.MAVLINK_MSG_ID_ODOMETRY, s)
    r["time_usec"] = s.boot_us
    r["frame_id"] = r["child_frame_id"] = MAV_FRAME_LOCAL_NED
    _xyz(r, ("x", "y", "z"), s.pos_ned)
    r["q"] = s.q
    _xyz(r, ("vx", "vy", "vz"), s.vel_ned)
    _xyz(r, ("rollspeed", "pitchspeed", "yawspeed"), s.rates_frd)
    r["pose_covariance"] = r["velocity_covariance"] = np.nan
    r["estimator_type"] = mavlink2.MAV_ESTIMATOR_TYPE_NAIVE
    r["quality"] = 100
    return r


def attitude_quaternion_records(s: StateRows) -> Records:
    r = _records(mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, s)
    r["time_boot_ms"] = _ms(s.boot_us)
    for k, name in enumerate(("q1", "q2", "q3", "q4")):
        r[name] = s.q[:, k]
    _xyz(r, ("rollspeed", "pitchspeed", "yawspeed"), s.rates_frd)
    return r


def attitude_records(s: StateRows) -> Records:
    """Euler angles (FRD -> NED, ZYX) and body rates, as ground stations draw them."""
    r = _records(mavlink2.MAVLINK_MSG_ID_ATTITUDE, s)
    w, x, y, z = s.q.T
    r["time_boot_ms"] = _ms(s.boot_us)
    r["roll"] = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    r["pitch"] = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    r["yaw"] = quat_yaws(s.q)
    _xyz(r, ("rollspeed", "pitchspeed", "yawspeed"), s.rates_frd)
    return r


def global_position_int_records(s: StateRows) -> Records:
    """The local position on the Earth around SIH's home, for maps (QGroundControl)."""
    r = _records(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, s)
    r["time_boot_ms"] = _ms(s.boot_us)
    lat, lon, alt = ned_to_geodetic(s.pos_ned, SIH_ORIGIN)
    r["lat"], r["lon"], r["alt"] = np.rint(lat * 1e7), np.rint(lon * 1e7), np.rint(alt * 1e3)
    r["relative_alt"] = np.rint(-s.pos_ned[:, 2] * 1000)
    for k, name in enumerate(("vx", "vy", "vz")):
        r[name] = np.rint(s.vel_ned[:, k] * 100)
    r["hdg"] = np.rint(np.degrees(quat_yaws(s.q)) % 360 * 100)
    return r


def local_position_ned_records(s: StateRows) -> Records:
    r = _records(mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, s)
    r["time_boot_ms"] = _ms(s.boot_us)
    _xyz(r, ("x", "y", "z"), s.pos_ned)
    _xyz(r, ("vx", "vy", "vz"), s.vel_ned)
    return r


BATCHED = {
    mavlink2.MAVLINK_MSG_ID_ODOMETRY: odometry_records,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion_records,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned_records,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: attitude_records,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int_records,
}
"""The stream messages made of the state alone, for many vehicles in one pass: message id ->
its records of k vehicles (gcs.mavlink.hot.record_dtype; a record's bytes are its payload)."""


def _one(msg_id: int) -> Callable[[Snapshot], Built]:
    """The builder of one vehicle's message of :data:`BATCHED` (a batch of one)."""
    cls = mavlink2.mavlink_map[msg_id]
    records = BATCHED[msg_id]

    def build(s: Snapshot) -> Built:
        return msg_id, record_args(cls, records(StateRows.of(s))[0])

    return build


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


def _degE7_mm(pos_ned: NDArray[np.float64]) -> tuple[int, int, int]:
    lat, lon, alt = ned_to_geodetic(pos_ned, SIH_ORIGIN)
    return round(float(lat) * 1e7), round(float(lon) * 1e7), round(float(alt) * 1e3)


def home_position(s: Snapshot) -> Built:
    h = s.home_ned
    return mavlink2.MAVLINK_MSG_ID_HOME_POSITION, (
        *_degE7_mm(h),
        float(h[0]),
        float(h[1]),
        float(h[2]),
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        s.boot_us,
    )


def gps_global_origin(s: Snapshot) -> Built:
    """The local frame's origin on the Earth (PX4: EKF2's; here SIH's home)."""
    lat, lon, alt = _degE7_mm(np.zeros(3))
    return mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, (lat, lon, alt, s.boot_us)


def hil_state_quaternion(s: Snapshot) -> Built:
    """The simulated truth, as PX4 SIH streams it when asked (its ground-truth topics): the
    position on the Earth (1e-7 degrees, mm), the velocity (cm/s, NED), the attitude and the
    body rates. PX4 v1.16 leaves time_usec and the accelerations at 0; so does this."""
    pos = s.pos_ned if s.true_pos_ned is None else s.true_pos_ned
    vel = s.vel_ned if s.true_vel_ned is None else s.true_vel_ned
    w = s.rates_frd.tolist()
    v_cm = [max(-32768, min(32767, round(x * 100.0))) for x in vel.tolist()]
    return mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, (
        0,
        s.q.tolist(),
        *w,
        *_degE7_mm(pos),
        *v_cm,
        0,
        0,
        0,
        0,
        0,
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
    **{msg_id: _one(msg_id) for msg_id in BATCHED},
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: hil_state_quaternion,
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
