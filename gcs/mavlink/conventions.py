"""The numbers both sides of the link agree on, beyond MAVLink's own."""

from __future__ import annotations

__all__ = [
    "AUTOPILOT_IDS",
    "autopilot_name",
    "firmware_text",
    "GCS_LINK_BASE",
    "MISSION_START_COMMAND",
    "QGC_PORT",
    "PX4_GROUND_BASE",
    "PX4_VEHICLE_BASE",
]

MISSION_START_COMMAND = 31010
"""MAV_CMD_USER_1 from the ground service: "mission t = 0 is param1 s from now". vehicle-sim
keeps its disturbance windows in mission time by it; PX4 answers it UNSUPPORTED, which the
service accepts."""

QGC_PORT = 14550
"""Where PX4 SITL's GCS links (and vehicle-sim's) stream: QGroundControl's UDP port."""

GCS_LINK_BASE = 18570
"""PX4 SITL's GCS link of instance i binds udp GCS_LINK_BASE + i (and vehicle-sim's does)."""

PX4_VEHICLE_BASE = 14580
"""PX4 SITL's API link of instance i binds udp PX4_VEHICLE_BASE + i (and vehicle-sim's does)..."""
PX4_GROUND_BASE = 14540
"""... and sends to the ground program on PX4_GROUND_BASE + i (gcs.run.ports lays out the rest)."""

AUTOPILOT_IDS = {"px4": 12, "ardupilot": 3, "generic": 0}
"""MAV_AUTOPILOT of a HEARTBEAT, by the name a fleet file gives it."""


def autopilot_name(mav_autopilot: int) -> str | None:
    """The fleet file's name of a HEARTBEAT's MAV_AUTOPILOT (None: none of AUTOPILOT_IDS)."""
    return next((k for k, v in AUTOPILOT_IDS.items() if v == mav_autopilot), None)


def firmware_text(flight_sw_version: int) -> str:
    """AUTOPILOT_VERSION's flight_sw_version as major.minor.patch (PX4 puts one in each of its
    top three bytes, and the release type in the last)."""
    v = flight_sw_version
    return f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}"
