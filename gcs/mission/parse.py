"""TOML mission file -> :class:`Mission`, every error naming the file, the key path and value.

Defaults for ``[vehicle]`` apply to every ``[[vehicles]]`` entry, each of which may override any
of those keys. Unknown keys are refused (a typo should fail at once, not be ignored).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from gcs.mission.errors import MissionError
from gcs.mission.overrides import apply_overrides
from gcs.mission.parse_network import parse_disturbances, parse_network
from gcs.mission.schema import (
    CoordinationConfig,
    GainsConfig,
    Mission,
    MissionSection,
    PathConfig,
    RealtimeConfig,
    SecurityConfig,
    Vec3,
    VehicleConfig,
    VehicleParamsConfig,
)
from gcs.mission.table import Table as _Table
from gcs.mission.table import read_toml
from gcs.vehicle_spec import FACTS

__all__ = ["load_mission", "parse_mission"]

_TOP_KEYS = {
    "mission",
    "coordination",
    "gains",
    "vehicle",
    "vehicles",
    "network",
    "disturbances",
    "security",
    "realtime",
}


def _mission_section(t: _Table) -> MissionSection:
    d = MissionSection
    t.check_keys({f.name for f in fields(d)})
    name = t.string("name")
    if not all(c.isalnum() or c in "-_" for c in name):
        raise t.error("name", "may contain only letters, digits, '-' and '_'", name)
    rate = t.number("control_rate_hz", 100.0, minimum=10.0, maximum=1000.0)
    min_sep = t.number("min_separation_m", d.min_separation_m, minimum=0.0)
    hold_sep = t.number("hold_separation_m", d.hold_separation_m, minimum=0.0)
    if hold_sep > 0.0 and min_sep > 0.0 and hold_sep >= min_sep:
        raise t.error(
            "hold_separation_m", f"must be below min_separation_m ({min_sep:g})", hold_sep
        )
    return MissionSection(
        name=name,
        duration_s=t.number("duration_s", minimum=0.0, strict_min=True),
        control_rate_hz=rate,
        arrival_radius_m=t.number("arrival_radius_m", 0.15, minimum=0.0, strict_min=True),
        hold_s=t.number("hold_s", 2.0, minimum=0.0),
        heading_deg=t.number("heading_deg", 0.0, minimum=-360.0, maximum=360.0),
        end=t.string("end", "land", ("land", "hover")),  # type: ignore[arg-type]
        timing=t.string("timing", "septic", ("quintic", "septic")),  # type: ignore[arg-type]
        takeoff_speed_mps=t.number("takeoff_speed_mps", 0.8, minimum=0.05, maximum=5.0),
        settle_s=t.number("settle_s", 1.5, minimum=0.0),
        land_speed_mps=t.number("land_speed_mps", 0.5, minimum=0.05, maximum=3.0),
        min_separation_m=min_sep,
        max_path_error_m=t.number(
            "max_path_error_m", d.max_path_error_m, minimum=0.0, strict_min=True
        ),
        hold_separation_m=hold_sep,
        keep_apart_m=(
            t.number("keep_apart_m", minimum=0.0, maximum=100.0)
            if "keep_apart_m" in t.data
            else None
        ),
        keep_apart_rate=t.number(
            "keep_apart_rate", d.keep_apart_rate, minimum=0.0, maximum=50.0, strict_min=True
        ),
    )


def _coordination(t: _Table) -> CoordinationConfig:
    d = CoordinationConfig()
    t.check_keys({f.name for f in fields(CoordinationConfig)})
    cfg = CoordinationConfig(
        mode=t.string("mode", d.mode, ("tcpf", "clock")),  # type: ignore[arg-type]
        a=t.number("a", d.a, minimum=0.0),
        b=t.number("b", d.b, minimum=0.0),
        d=t.number("d", d.d, minimum=0.0),
        c1=t.number("c1", d.c1, minimum=0.0),
        gamma_rate_hz=t.number("gamma_rate_hz", d.gamma_rate_hz, minimum=0.1, maximum=1000.0),
        reference=t.string("reference", d.reference, ("literal", "chain_rule")),  # type: ignore[arg-type]
        alpha_scale=t.number("alpha_scale", d.alpha_scale, minimum=0.0),
        gamma_dot_min=t.number("gamma_dot_min", d.gamma_dot_min, minimum=-10.0, maximum=1.0),
        gamma_dot_max=t.number("gamma_dot_max", d.gamma_dot_max, minimum=1.0, maximum=10.0),
        gamma_ddot_max=t.number(
            "gamma_ddot_max", d.gamma_ddot_max, minimum=0.0, maximum=1000.0, strict_min=True
        ),
        alpha_filter_s=t.number("alpha_filter_s", d.alpha_filter_s, minimum=0.0, maximum=10.0),
        delay_ref_s=t.number("delay_ref_s", d.delay_ref_s, minimum=0.0, maximum=10.0),
        schedule=t.string("schedule", d.schedule, ("relative", "on_time")),  # type: ignore[arg-type]
        schedule_gain=t.number("schedule_gain", d.schedule_gain, minimum=0.0, maximum=100.0),
        catch_up_max=t.number("catch_up_max", d.catch_up_max, minimum=0.0, maximum=9.0),
        extrapolate=t.boolean("extrapolate", d.extrapolate),
        stale_after_s=t.number("stale_after_s", d.stale_after_s, minimum=0.0, strict_min=True),
    )
    return cfg


def _gains(t: _Table) -> GainsConfig:
    d = GainsConfig()
    t.check_keys({f.name for f in fields(GainsConfig)})
    return GainsConfig(
        k_x=t.number("k_x", d.k_x, minimum=0.0, strict_min=True),
        k_v=t.number("k_v", d.k_v, minimum=0.0, strict_min=True),
        k_R=t.number("k_R", d.k_R, minimum=0.0, strict_min=True),
        k_R_yaw=t.number("k_R_yaw", d.k_R_yaw, minimum=0.0, strict_min=True),
        v_dot=t.string("v_dot", d.v_dot, choices=("commanded", "attitude")),  # type: ignore[arg-type]
        drag_feedforward=t.boolean("drag_feedforward", d.drag_feedforward),
        disturbance=t.string(  # type: ignore[arg-type]
            "disturbance", d.disturbance, choices=("none", "observer", "integral")
        ),
        disturbance_tau_s=t.number(
            "disturbance_tau_s", d.disturbance_tau_s, minimum=0.02, maximum=100.0
        ),
        k_i=t.number("k_i", d.k_i, minimum=0.0),
        disturbance_max_n=t.number("disturbance_max_n", d.disturbance_max_n, minimum=0.0),
        velocity_blend_s=t.number(
            "velocity_blend_s", d.velocity_blend_s, minimum=0.0, maximum=60.0
        ),
    )


_PARAM_KEYS = {f.name for f in fields(VehicleParamsConfig)}


def _params(t: _Table, base: VehicleParamsConfig) -> VehicleParamsConfig:
    """The [vehicle] keys over ``base``, each checked as gcs.vehicle_spec says."""
    kw: dict[str, Any] = {}
    for f in FACTS:
        if f.choices:
            kw[f.key] = t.string(f.key, getattr(base, f.key), f.choices)
        else:
            kw[f.key] = t.number(
                f.key,
                getattr(base, f.key),
                minimum=f.minimum,
                strict_min=f.strict_min,
                maximum=f.maximum,
            )
    return VehicleParamsConfig(**kw)


def _points(t: _Table, name: str, minimum: int, maximum: int | None = None) -> tuple[Vec3, ...]:
    v = t.data.get(name)
    if v is None:
        raise t.error(name, "is required")
    if not isinstance(v, list):
        raise t.error(name, "must be a list of [x, y, z] points", v)
    if len(v) < minimum:
        raise t.error(name, f"needs at least {minimum} points", v)
    if maximum is not None and len(v) > maximum:
        raise t.error(name, f"takes at most {maximum} points", v)
    pts = tuple(t.vec3(name, p, key=f"{name}[{i}]") for i, p in enumerate(v))
    return pts


def _path(t: _Table) -> PathConfig:
    kind = t.string("kind", choices=("line", "bezier", "waypoints"))
    pts: tuple[Vec3, ...]
    if kind == "line":
        t.check_keys({"kind", "from_m", "to_m"})
        for k in ("from_m", "to_m"):
            if not t.has(k):
                raise t.error(k, "is required")
        pts = (t.vec3("from_m"), t.vec3("to_m"))
        if math.dist(*pts) < 1e-6:
            raise t.error("to_m", "must differ from from_m", list(pts[1]))
    elif kind == "bezier":
        t.check_keys({"kind", "control_points_m"})
        pts = _points(t, "control_points_m", 2, 8)
    else:
        t.check_keys({"kind", "points_m"})
        pts = _points(t, "points_m", 2)
        for i in range(1, len(pts)):
            if math.dist(pts[i - 1], pts[i]) < 1e-6:
                raise t.error(f"points_m[{i}]", "repeats the previous point", list(pts[i]))
    return PathConfig(kind=kind, points_m=pts)  # type: ignore[arg-type]


def _check_alpha_filter(file: str, c: CoordinationConfig, control_rate_hz: float) -> None:
    """The low-pass on alpha_bar is stepped once a control period and its rate feeds eq 29's
    chain-rule feedforward: shorter than two periods, that rate is a difference over one
    period divided by a much shorter time (square_swap in gcs sim at 100 Hz: 0.005 s flew
    the vehicles off their paths, gamma_dot off by 0.63; 0.01 s off by 0.025; 0.03 s and
    longer within 0.015)."""
    shortest = 2.0 / control_rate_hz
    if 0.0 < c.alpha_filter_s < shortest:
        raise MissionError(
            file,
            "coordination.alpha_filter_s",
            f"must be 0 (off) or at least two control periods, {shortest:g} s at "
            f"mission.control_rate_hz {control_rate_hz:g}",
            c.alpha_filter_s,
        )


def parse_mission(data: dict[str, Any], file: str = "mission.toml") -> Mission:
    """Validate a decoded TOML document into a :class:`Mission`."""
    top = _Table(file, "", data)
    top.check_keys(_TOP_KEYS)
    section = _mission_section(top.sub("mission", required=True))
    coordination = _coordination(top.sub("coordination"))
    _check_alpha_filter(file, coordination, section.control_rate_hz)
    gains = _gains(top.sub("gains"))
    vt = top.sub("vehicle")
    vt.check_keys(_PARAM_KEYS)
    base = _params(vt, VehicleParamsConfig())
    entries = top.array_of_tables("vehicles")
    if not entries:
        raise MissionError(file, "vehicles", "needs at least one [[vehicles]] entry")
    vehicles: list[VehicleConfig] = []
    seen_names: dict[str, int] = {}
    seen_inst: dict[int, int] = {}
    for i, e in enumerate(entries):
        e.check_keys({"name", "instance", "initial_position_m", "path"} | _PARAM_KEYS)
        name = e.string("name")
        if not all(c.isalnum() or c in "-_" for c in name):
            raise e.error("name", "may contain only letters, digits, '-' and '_'", name)
        if name in seen_names:
            raise e.error("name", f"duplicates vehicles[{seen_names[name]}].name", name)
        seen_names[name] = i
        inst = e.integer("instance", i)
        if inst > 999:
            raise e.error("instance", "must be <= 999", inst)
        if inst in seen_inst:
            raise e.error("instance", f"duplicates vehicles[{seen_inst[inst]}].instance", inst)
        seen_inst[inst] = i
        path = _path(e.sub("path", required=True))
        start = path.points_m[0]
        if e.has("initial_position_m"):
            init = e.vec3("initial_position_m")
            if init[2] < 0.0:
                raise e.error(
                    "initial_position_m", "must not be below the ground (z >= 0)", list(init)
                )
        else:
            init = (start[0], start[1], 0.0)
        if start[2] <= init[2]:
            raise e.error(
                "path",
                f"must start above the vehicle's initial position (z > {init[2]:g})",
                start[2],
            )
        vehicles.append(VehicleConfig(name, inst, path, init, _params(e, base)))
    names = [v.name for v in vehicles]
    network = parse_network(top.sub("network"), names)
    disturbances = parse_disturbances(top.array_of_tables("disturbances"), names)
    security = _security(top.sub("security"), file)
    realtime = _realtime(top.sub("realtime"))
    return Mission(
        file,
        section,
        coordination,
        gains,
        tuple(vehicles),
        network,
        disturbances,
        security,
        realtime,
    )


def _realtime(t: _Table) -> RealtimeConfig:
    d = RealtimeConfig
    t.check_keys({f.name for f in fields(d)})

    def fraction(name: str) -> float:
        return t.number(name, getattr(d, name), minimum=0.0, maximum=1.0)

    def positive(name: str) -> float:
        return t.number(name, getattr(d, name), minimum=0.0, strict_min=True)

    return RealtimeConfig(
        window_s=t.number("window_s", d.window_s, minimum=0.1),
        max_deadline_miss_fraction=fraction("max_deadline_miss_fraction"),
        max_skipped_fraction=fraction("max_skipped_fraction"),
        max_tick_lateness_p95_ms=positive("max_tick_lateness_p95_ms"),
        min_odometry_rate_fraction=fraction("min_odometry_rate_fraction"),
        max_odometry_age_p95_ms=positive("max_odometry_age_p95_ms"),
        max_round_trip_p95_ms=positive("max_round_trip_p95_ms"),
        hold_tick_lateness_ms=t.number(
            "hold_tick_lateness_ms", d.hold_tick_lateness_ms, minimum=0.0
        ),
        hold_odometry_age_ms=t.number("hold_odometry_age_ms", d.hold_odometry_age_ms, minimum=0.0),
        hold_gamma_silence_s=t.number("hold_gamma_silence_s", d.hold_gamma_silence_s, minimum=0.0),
    )


def _security(t: _Table, file: str) -> SecurityConfig:
    t.check_keys({"signing_key_file", "signing_key_env"})
    key_file = t.string("signing_key_file", "") or None
    key_env = t.string("signing_key_env", "") or None
    if key_file and key_env:
        raise t.error("signing_key_env", "give signing_key_file or signing_key_env, not both")
    if key_file is not None and not Path(key_file).is_absolute():
        key_file = str(Path(file).resolve().parent / key_file)
    return SecurityConfig(key_file, key_env)


def load_mission(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Mission:
    """Read and validate a mission file; every problem is a :class:`MissionError`.
    ``overrides`` set values by key path before validation (:mod:`gcs.mission.overrides`)."""
    file = str(path)
    data = read_toml(path)
    if overrides:
        data = apply_overrides(data, overrides, file)
    return parse_mission(data, file)
