"""The mission file's [network] and [[disturbances]]: the tables that name vehicles and time
windows (gcs.mission.parse reads the rest), every problem a MissionError naming its key."""

from __future__ import annotations

from typing import Any

from gcs.mission.schema import (
    DisturbanceConfig,
    DropoutConfig,
    NetworkConfig,
    RadioConfig,
    SessionOutageConfig,
)
from gcs.mission.table import Table as _Table

__all__ = ["parse_network", "parse_disturbances"]


def _pair(t: _Table, key: str, v: Any, names: set[str]) -> tuple[str, str]:
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(s, str) for s in v)):
        raise t.error(key, 'must be a pair of vehicle names ["A", "B"]', v)
    for s in v:
        if s not in names:
            raise t.error(key, f"names an unknown vehicle {s!r}", v)
    if v[0] == v[1]:
        raise t.error(key, "links a vehicle to itself", v)
    return (v[0], v[1])


def _window(t: _Table) -> tuple[float, float]:
    """start_s and end_s of a scripted window, end after start."""
    start = t.number("start_s")
    end = t.number("end_s")
    if end <= start:
        raise t.error("end_s", f"must be after start_s ({start:g})", end)
    return start, end


def _vehicle(t: _Table, names: list[str] | set[str]) -> str:
    vehicle = t.string("vehicle")
    if vehicle not in names:
        raise t.error("vehicle", "names an unknown vehicle", vehicle)
    return vehicle


def parse_network(t: _Table, names: list[str]) -> NetworkConfig:
    radio_keys = {"range_m", "path_loss_exponent", "shadowing_db"}
    t.check_keys(
        {"links", "loss_probability", "delay_s", "seed", "dropouts", "session_outages", "model"}
        | radio_keys
    )
    model = t.string("model", "scripted", choices=("scripted", "range"))
    radio = None
    if model == "range":
        radio = RadioConfig(
            range_m=t.number("range_m", minimum=0.0, strict_min=True),
            path_loss_exponent=t.number("path_loss_exponent", 2.0, minimum=1.0, maximum=6.0),
            shadowing_db=t.number("shadowing_db", 4.0, minimum=0.0, strict_min=True, maximum=20.0),
        )
    else:
        for k in sorted(radio_keys):
            if t.has(k):
                raise t.error(k, 'needs model = "range"', t.data[k])
    known = set(names)
    if t.has("links"):
        raw = t.data["links"]
        if not isinstance(raw, list):
            raise t.error("links", "must be a list of vehicle-name pairs", raw)
        links = tuple(_pair(t, f"links[{i}]", v, known) for i, v in enumerate(raw))
    else:
        links = tuple((a, b) for i, a in enumerate(names) for b in names[i + 1 :])
    dropouts = []
    for d in t.array_of_tables("dropouts"):
        d.check_keys({"link", "start_s", "end_s", "every_s"})
        raw = d.data.get("link")
        link = None if raw == "*" else _pair(d, "link", raw, known)
        start, end = _window(d)
        every = d.number("every_s", minimum=0.0, strict_min=True) if d.has("every_s") else None
        if every is not None and every <= end - start:
            raise d.error("every_s", f"must exceed the window length ({end - start:g} s)", every)
        dropouts.append(DropoutConfig(link, start, end, every))
    outages = []
    for o in t.array_of_tables("session_outages"):
        o.check_keys({"vehicle", "start_s", "end_s"})
        outages.append(SessionOutageConfig(_vehicle(o, known), *_window(o)))
    return NetworkConfig(
        links=links,
        loss_probability=t.number("loss_probability", 0.0, minimum=0.0, maximum=0.99),
        delay_s=t.number("delay_s", 0.0, minimum=0.0, maximum=5.0),
        seed=t.integer("seed", 0),
        dropouts=tuple(dropouts),
        session_outages=tuple(outages),
        radio=radio,
    )


def parse_disturbances(tables: list[_Table], names: list[str]) -> tuple[DisturbanceConfig, ...]:
    out = []
    for t in tables:
        kind = t.string("kind", choices=("wind", "hold"))
        t.check_keys(
            {"vehicle", "kind", "start_s", "end_s"} | ({"force_n"} if kind == "wind" else set())
        )
        vehicle = _vehicle(t, names)
        start, end = _window(t)
        force = t.vec3("force_n") if kind == "wind" else (0.0, 0.0, 0.0)
        out.append(DisturbanceConfig(vehicle, kind, start, end, force))  # type: ignore[arg-type]
    return tuple(out)
