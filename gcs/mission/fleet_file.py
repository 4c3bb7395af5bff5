"""The fleet file: where each vehicle of a mission is, as MAVLink endpoints and system ids.

It is separate from the mission, so that one mission flies on SITL or on hardware
(``gcs run MISSION --fleet fleet.toml``)::

    signing_key_file = "fleet.key"             # gcs keygen's, if the mission names none

    [[vehicles]]
    name = "A"                                 # a vehicle of the mission
    endpoint = "serial:///dev/ttyUSB0?baud=57600"
    sysid = 1
    autopilot = "px4"                          # what its HEARTBEAT must say (optional)
    firmware = "1.16"                          # and its AUTOPILOT_VERSION (optional)

    [[vehicles]]
    name = "B"
    endpoint = "serial:///dev/ttyUSB0?baud=57600"   # the same radio: told apart by sysid
    sysid = 2

Endpoint URLs are gcs.mavlink.endpoint's (udp, udpin, tcp, serial). Every mistake is one
line naming the file, the key and the value (:class:`gcs.mission.errors.MissionError`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from gcs.mavlink.conventions import AUTOPILOT_IDS
from gcs.mavlink.endpoint import Endpoint, EndpointError, parse_endpoint
from gcs.mission.errors import MissionError
from gcs.mission.schema import Mission, SecurityConfig
from gcs.mission.table import Table, read_toml

__all__ = ["FleetFile", "FleetVehicle", "load_fleet", "keyed"]


@dataclass(frozen=True)
class FleetVehicle:
    name: str
    endpoint: Endpoint
    sysid: int
    autopilot: str | None = None
    """What the vehicle's HEARTBEAT must say (a key of AUTOPILOT_IDS); None: any."""
    firmware: str | None = None
    """The version its AUTOPILOT_VERSION must report, as "1.16" or "1.16.0" (None: any)."""
    odometry_hz: float | None = None
    """ODOMETRY's rate on this vehicle's link (None: 4x the control rate, at most 100 Hz)."""
    capacity_bytes_per_s: float | None = None
    """What its link carries, bytes a second, where the URL does not say it (a radio whose air
    rate is not its serial baud rate; a network link); None: a serial port's baud / 10."""


@dataclass(frozen=True)
class FleetFile:
    file: str
    vehicles: tuple[FleetVehicle, ...]
    signing_key_file: str | None = None
    """The fleet's MAVLink signing key (``gcs keygen``), for a mission that names none; a path
    relative to the fleet file's folder."""

    def of(self, name: str) -> FleetVehicle:
        return next(v for v in self.vehicles if v.name == name)


def _vehicle(t: Table, names: tuple[str, ...]) -> FleetVehicle:
    t.check_keys(
        {
            "name",
            "endpoint",
            "sysid",
            "autopilot",
            "firmware",
            "odometry_hz",
            "capacity_bytes_per_s",
        }
    )
    name = t.string("name")
    if name not in names:
        raise t.error("name", f"is no vehicle of the mission ({', '.join(names)})", name)
    url = t.string("endpoint")
    try:
        endpoint = parse_endpoint(url)
    except EndpointError as exc:
        raise t.error("endpoint", str(exc).split(": ", 1)[-1], url) from None
    sysid = t.integer("sysid", minimum=1)
    if sysid > 255:
        raise t.error("sysid", "must be 1..255", sysid)
    autopilot = t.string("autopilot", "any", ("any", *AUTOPILOT_IDS))
    firmware = t.string("firmware") if t.has("firmware") else None
    if firmware is not None and not all(p.isdigit() for p in firmware.split(".")):
        raise t.error("firmware", 'must be a version such as "1.16" or "1.16.0"', firmware)
    odometry = t.number("odometry_hz", 0.0, minimum=1.0) if t.has("odometry_hz") else None
    capacity = (
        t.number("capacity_bytes_per_s", 0.0, minimum=1.0)
        if t.has("capacity_bytes_per_s")
        else endpoint.bytes_per_s()
    )
    return FleetVehicle(
        name,
        endpoint,
        sysid,
        None if autopilot == "any" else autopilot,
        firmware,
        odometry,
        capacity,
    )


def parse_fleet(data: dict[str, object], file: str, mission: Mission) -> FleetFile:
    top = Table(file, "", data)
    top.check_keys({"vehicles", "signing_key_file"})
    key_file = top.string("signing_key_file") if top.has("signing_key_file") else None
    if key_file is not None and not Path(key_file).is_absolute():
        key_file = str(Path(file).resolve().parent / key_file)
    if key_file is not None and mission.security.signing:
        raise top.error(
            "signing_key_file", "the mission names a key already: give it in one of the two"
        )
    names = tuple(v.name for v in mission.vehicles)
    tables = top.array_of_tables("vehicles")
    if not tables:
        raise top.error("vehicles", "is required: one [[vehicles]] table for each vehicle")
    vehicles: list[FleetVehicle] = []
    for t in tables:
        v = _vehicle(t, names)
        for other in vehicles:
            if other.name == v.name:
                raise t.error("name", "is given twice", v.name)
            if other.endpoint == v.endpoint and other.sysid == v.sysid:
                raise t.error(
                    "sysid", f"is {other.name}'s too, on the same endpoint {v.endpoint}", v.sysid
                )
            if (
                other.endpoint == v.endpoint
                and other.capacity_bytes_per_s != v.capacity_bytes_per_s
            ):
                raise t.error(
                    "capacity_bytes_per_s",
                    f"differs from {other.name}'s on the same endpoint {v.endpoint}",
                    v.capacity_bytes_per_s,
                )
        vehicles.append(v)
    return FleetFile(file, tuple(vehicles), key_file)


def keyed(mission: Mission, fleet: FleetFile) -> Mission:
    """The mission with the fleet file's signing key, where it names one (a key that cannot
    be loaded is the fleet file's mistake, said so)."""
    from gcs.mavlink.signing import SigningKeyError, load_key

    if fleet.signing_key_file is None:
        return mission
    try:
        load_key(fleet.signing_key_file)
    except SigningKeyError as exc:
        raise MissionError(fleet.file, "signing_key_file", str(exc)) from None
    return dataclasses.replace(mission, security=SecurityConfig(fleet.signing_key_file))


def load_fleet(
    path: str | Path, mission: Mission, flown: tuple[str, ...] | None = None
) -> FleetFile:
    """Read and check a fleet file for ``mission``; every vehicle ``flown`` (None: all of the
    mission's) must be in it."""
    file = str(path)
    fleet = parse_fleet(read_toml(path), file, mission)
    given = {v.name for v in fleet.vehicles}
    for name in flown if flown is not None else tuple(v.name for v in mission.vehicles):
        if name not in given:
            raise MissionError(file, "vehicles", f"has no entry for vehicle {name} of the mission")
    return fleet
