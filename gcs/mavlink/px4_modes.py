"""PX4 flight modes as MAVLink encodes them.

HEARTBEAT.custom_mode = main_mode << 16 | sub_mode << 24 (PX4's px4_custom_mode union);
base_mode carries MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1) and SAFETY_ARMED (128) when armed.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "MainMode",
    "AutoSubMode",
    "FlightMode",
    "HOLD",
    "LAND",
    "TAKEOFF",
    "OFFBOARD",
    "decode_custom_mode",
    "BASE_CUSTOM_ENABLED",
    "BASE_SAFETY_ARMED",
]

BASE_CUSTOM_ENABLED = 1
BASE_SAFETY_ARMED = 128


class MainMode(IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class AutoSubMode(IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


@dataclass(frozen=True)
class FlightMode:
    main: int
    sub: int = 0

    @property
    def custom_mode(self) -> int:
        return (self.main << 16) | (self.sub << 24)

    @property
    def name(self) -> str:
        if self.main == MainMode.AUTO:
            try:
                return {AutoSubMode.LOITER: "HOLD"}.get(
                    AutoSubMode(self.sub), AutoSubMode(self.sub).name
                )
            except ValueError:
                return f"AUTO.{self.sub}"
        try:
            return MainMode(self.main).name
        except ValueError:
            return f"MODE.{self.main}"


HOLD = FlightMode(MainMode.AUTO, AutoSubMode.LOITER)
LAND = FlightMode(MainMode.AUTO, AutoSubMode.LAND)
TAKEOFF = FlightMode(MainMode.AUTO, AutoSubMode.TAKEOFF)
OFFBOARD = FlightMode(MainMode.OFFBOARD, 0)
SUPPORTED = (HOLD, LAND, TAKEOFF, OFFBOARD)


def decode_custom_mode(custom_mode: int) -> FlightMode:
    return FlightMode((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
