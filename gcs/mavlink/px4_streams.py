"""The MAVLink streams of PX4 v1.16's onboard (API) link, as the ground service sees them:
those it never uses (dropped by message id without being parsed) and those it switches off
(at 64 vehicles they cost more than ODOMETRY and overflowed the service's sockets)."""

from __future__ import annotations

from gcs.mavlink.codec import mavlink2

__all__ = ["PX4_ONBOARD_EXTRAS", "UNUSED_STREAMS"]


PX4_ONBOARD_EXTRAS = (
    "HIGHRES_IMU",
    "ALTITUDE",
    "ATTITUDE_TARGET",
    "BATTERY_STATUS",
    "ESTIMATOR_STATUS",
    "GLOBAL_POSITION_INT",
    "GPS_GLOBAL_ORIGIN",
    "GPS_RAW_INT",
    "GPS_STATUS",
    "NAV_CONTROLLER_OUTPUT",
    "PING",
    "POSITION_TARGET_GLOBAL_INT",
    "POSITION_TARGET_LOCAL_NED",
    "RC_CHANNELS",
    "SCALED_PRESSURE",
    "SERVO_OUTPUT_RAW",
    "SYSTEM_TIME",
    "VFR_HUD",
    "VIBRATION",
    "WIND_COV",
    "UTM_GLOBAL_POSITION",
    "LINK_NODE_STATUS",
    "OPEN_DRONE_ID_LOCATION",
    "OPEN_DRONE_ID_SYSTEM",
    "ESC_INFO",
    "ESC_STATUS",
    "TIME_ESTIMATE_TO_TARGET",
    "ORBIT_EXECUTION_STATUS",
    "CURRENT_EVENT_SEQUENCE",
    "DISTANCE_SENSOR",
    "OBSTACLE_DISTANCE",
    "MOUNT_ORIENTATION",
    "GIMBAL_DEVICE_ATTITUDE_STATUS",
    "GIMBAL_MANAGER_STATUS",
    "ADSB_VEHICLE",
    "AVAILABLE_MODES",
    "CURRENT_MODE",
    "EFI_STATUS",
    "HYGROMETER_SENSOR",
    "OPEN_DRONE_ID_ARM_STATUS",
    "RAW_RPM",
    "DEBUG",
    "DEBUG_VECT",
    "DEBUG_FLOAT_ARRAY",
    "NAMED_VALUE_FLOAT",
    "FUEL_STATUS",
    "OPTICAL_FLOW_RAD",
    "CAMERA_TRIGGER",
    "GPS2_RAW",
    "MISSION_CURRENT",
)
"""Messages PX4 v1.16 streams on its onboard (API) link that the ground service does not use."""


UNUSED_STREAMS = (
    mavlink2.MAVLINK_MSG_ID_ATTITUDE,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
)
"""Streams of the API link at tens of Hz that the service does not use (ODOMETRY has all)."""
