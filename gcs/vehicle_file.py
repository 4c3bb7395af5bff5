"""vehicle-sim's config file (``vehicle-sim --config FILE``) as one dataclass, to and from TOML.

``gcs run`` writes one for each vehicle-sim process it starts (gcs.run.spawn) and vehicle-sim
reads it back (vehicle_sim.cli), so the two sides share the file's one definition:

    [vehicle]                 # the mission's [vehicle] keys (gcs.vehicle_spec), checked there
    mass_kg = 1.0
    [[instances]]             # where each instance stands (local NED, m) and its heading
    instance = 0
    initial_ned_m = [0.0, 0.0, 0.0]
    yaw_deg = 0.0
    [[disturbances]]          # in mission time; without "instance": every instance
    instance = 0
    kind = "wind"             # or "hold": pinned in place over the window
    start_s = 3.0
    end_s = 6.0
    force_ned_n = [1.0, 0.0, 0.0]

A mistake is one line naming the file, the key and the value (:class:`VehicleFileError`).
Bottom level: it imports only gcs.vehicle_spec, and both gcs and vehicle_sim import it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from gcs.vehicle_spec import FACT

__all__ = [
    "VehicleFile",
    "InstanceEntry",
    "DisturbanceEntry",
    "VehicleFileError",
    "vehicle_table",
]

Vec3 = tuple[float, float, float]


class VehicleFileError(ValueError):
    """One line: the file, the key and what is wrong with its value."""


@dataclass(frozen=True)
class InstanceEntry:
    instance: int
    initial_ned_m: Vec3 | None = None
    yaw_deg: float | None = None


@dataclass(frozen=True)
class DisturbanceEntry:
    kind: Literal["wind", "hold"]
    start_s: float
    end_s: float
    force_ned_n: Vec3 = (0.0, 0.0, 0.0)
    instance: int | None = None
    """None: every instance of the process."""


@dataclass(frozen=True)
class VehicleFile:
    vehicle: dict[str, float | str] = field(default_factory=dict)
    """[vehicle]: keys of gcs.vehicle_spec.FACTS (those not given keep vehicle-sim's own)."""
    instances: tuple[InstanceEntry, ...] = ()
    disturbances: tuple[DisturbanceEntry, ...] = ()

    # ---------------------------------------------------------------- write
    def to_toml(self, comment: str = "") -> str:
        lines = [f"# {comment}"] if comment else []
        lines.append("[vehicle]")
        for key, value in self.vehicle.items():
            lines.append(f"{key} = {_value(value)}")
        for e in self.instances:
            lines += ["", "[[instances]]", f"instance = {e.instance}"]
            if e.initial_ned_m is not None:
                lines.append(f"initial_ned_m = {_value(e.initial_ned_m)}")
            if e.yaw_deg is not None:
                lines.append(f"yaw_deg = {_value(e.yaw_deg)}")
        for d in self.disturbances:
            lines += ["", "[[disturbances]]"]
            if d.instance is not None:
                lines.append(f"instance = {d.instance}")
            lines += [
                f"kind = {_value(d.kind)}",
                f"start_s = {_value(d.start_s)}",
                f"end_s = {_value(d.end_s)}",
            ]
            if d.kind == "wind":
                lines.append(f"force_ned_n = {_value(d.force_ned_n)}")
        return "\n".join(lines) + "\n"

    # ----------------------------------------------------------------- read
    @classmethod
    def read(cls, path: Path) -> VehicleFile:
        where = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise VehicleFileError(f"{where}: no such file") from None
        except UnicodeDecodeError as exc:
            raise VehicleFileError(f"{where}: is not valid TOML: {exc}") from None
        return cls.from_toml(text, where)

    @classmethod
    def from_toml(cls, text: str, where: str) -> VehicleFile:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise VehicleFileError(f"{where}: is not valid TOML: {exc}") from None
        unknown = set(data) - {"vehicle", "instances", "disturbances"}
        if unknown:
            raise VehicleFileError(f"{where}: {sorted(unknown)[0]}: unknown key")
        vehicle = vehicle_table(where, data.get("vehicle", {}))
        instances = tuple(
            _instance(f"{where}: instances[{k}]", e)
            for k, e in enumerate(data.get("instances", []))
        )
        disturbances = tuple(
            _disturbance(f"{where}: disturbances[{k}]", d)
            for k, d in enumerate(data.get("disturbances", []))
        )
        return cls(vehicle, instances, disturbances)


def vehicle_table(where: str, table: dict[str, Any]) -> dict[str, float | str]:
    """A [vehicle] table checked key by key as gcs.vehicle_spec says (numbers as floats)."""
    out: dict[str, float | str] = {}
    for k, v in table.items():
        f = FACT.get(k)
        if f is None:
            raise VehicleFileError(f"{where}: vehicle.{k}: unknown key")
        why = f.problem(v)
        if why is not None:
            raise VehicleFileError(f"{where}: vehicle.{k}: {why}")
        out[k] = v if f.choices else float(v)
    return out


def _value(v: Any) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(c) for c in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def number(where: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise VehicleFileError(f"{where}.{key}: must be a finite number (got {v!r})")
    return float(v)


def _vec(where: str, key: str, v: Any) -> Vec3:
    if not isinstance(v, list) or len(v) != 3:
        raise VehicleFileError(f"{where}.{key}: must be a list of 3 numbers (got {v!r})")
    a, b, c = (number(where, key, x) for x in v)
    return (a, b, c)


def _integer(where: str, key: str, v: Any) -> int:
    if not isinstance(v, int) or isinstance(v, bool):
        raise VehicleFileError(f"{where}.{key}: must be an integer (got {v!r})")
    return v


def _instance(where: str, e: dict[str, Any]) -> InstanceEntry:
    pos = _vec(where, "initial_ned_m", e["initial_ned_m"]) if "initial_ned_m" in e else None
    yaw = number(where, "yaw_deg", e["yaw_deg"]) if "yaw_deg" in e else None
    return InstanceEntry(_integer(where, "instance", e.get("instance")), pos, yaw)


def _disturbance(where: str, d: dict[str, Any]) -> DisturbanceEntry:
    kind = d.get("kind")
    if kind not in ("wind", "hold"):
        raise VehicleFileError(f"{where}.kind: must be 'wind' or 'hold' (got {kind!r})")
    start, end = number(where, "start_s", d.get("start_s")), number(where, "end_s", d.get("end_s"))
    if end <= start:
        raise VehicleFileError(f"{where}.end_s: must be after start_s (got {end!r})")
    force = _vec(where, "force_ned_n", d.get("force_ned_n")) if kind == "wind" else (0.0, 0.0, 0.0)
    target = _integer(where, "instance", d["instance"]) if "instance" in d else None
    return DisturbanceEntry(kind, start, end, force, target)
