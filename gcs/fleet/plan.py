"""A mission turned into what the controller needs: paths, phase timing and per-vehicle gains.

Timeline in mission time t (the same in ``gcs sim`` and ``gcs run``):

* t in [-T_pre, 0): take-off. Each vehicle follows a vertical line from where it stands to the
  altitude of its path start (rest-to-rest over T_takeoff), then hovers ``settle_s``.
* t >= 0: coordinated phase, gamma by eq 29 (or gamma = t for ``clock``), until every gamma
  reached duration_s; then hover ``hold_s`` at the end points.
* land (``end = "land"``): a vertical line to LAND_DEPTH_M below the ground, so that the
  vehicle presses on the ground and is detected landed; then thrust zero and disarm.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from gcs.control.coordination import TCParams
from gcs.control.disturbance import DisturbanceParams
from gcs.control.keep_apart import KeepApartParams
from gcs.control.paths import Curve, PathSet, bezier_curve, line_curve, waypoints_curve
from gcs.control.so3 import Array
from gcs.control.tcpf import FleetParams
from gcs.frames import GRAVITY
from gcs.mission.schema import Mission, PathConfig

__all__ = [
    "FlightPlan",
    "build_plan",
    "stack_plans",
    "batch_key",
    "curve_from_config",
    "LAND_DEPTH_M",
]

LAND_DEPTH_M = 0.3  # the landing reference ends this far below the ground, m


def curve_from_config(p: PathConfig) -> Curve:
    pts = np.asarray(p.points_m, dtype=float)
    if p.kind == "line":
        return line_curve(pts[0], pts[1])
    if p.kind == "bezier":
        return bezier_curve(pts)
    return waypoints_curve(pts)


@dataclass(frozen=True)
class FlightPlan:
    mission: Mission
    names: list[str]
    paths: PathSet
    """The coordinated paths x_d,i(gamma), gamma in [0, duration_s]."""
    takeoff: PathSet
    """Vertical take-off lines, parameter t + T_pre in [0, takeoff_s]."""
    takeoff_s: float
    pre_s: float
    """T_pre = takeoff_s + settle_s: mission time starts at -pre_s."""
    land_s: float
    params: FleetParams
    disturbance: DisturbanceParams
    """The steady force estimate (gains.disturbance and its constants)."""
    mass: Array
    hover_throttle: Array
    """Normalized hover thrust of each vehicle as the plan assumes it (m g / f_max)."""
    initial_enu: Array
    """(N, 3) where each vehicle stands at the start."""

    @property
    def time_limit_s(self) -> float:
        """Mission time after which a flight that has not finished is ended (aborted), s:
        three times the nominal duration, the hold, the landing and 30 s (gcs sim, gcs run)."""
        sec = self.mission.mission
        return 3.0 * sec.duration_s + sec.hold_s + self.land_s + 30.0

    def land_paths(self, from_enu: Array) -> PathSet:
        """Vertical landing lines from the given points (ENU) to below the ground."""
        curves = [
            line_curve(p, np.array([p[0], p[1], -LAND_DEPTH_M])) for p in np.asarray(from_enu)
        ]
        return PathSet(curves, self.land_s, "septic")


def mission_paths(m: Mission) -> PathSet:
    """The mission's paths x_d(gamma), every vehicle's."""
    sec = m.mission
    return PathSet([curve_from_config(v.path) for v in m.vehicles], sec.duration_s, sec.timing)


def _fleet_params(m: Mission) -> FleetParams:
    """The law's parameters of the mission's fleet (eqs 7, 27-29; one row a vehicle)."""
    sec, c, g = m.mission, m.coordination, m.gains
    n = len(m.vehicles)
    return FleetParams(
        mass=np.array([v.params.mass_kg for v in m.vehicles]),
        f_max=np.array([v.params.max_thrust_n for v in m.vehicles]),
        k_x=np.full(n, g.k_x),
        k_v=np.full(n, g.k_v),
        k_R=np.full(n, g.k_R),
        k_R_yaw=np.full(n, g.k_R_yaw),
        drag=np.array([v.params.drag_n_s_per_m for v in m.vehicles])
        if g.drag_feedforward
        else None,
        psi_d=np.full(n, np.deg2rad(sec.heading_deg)),
        reference=c.reference,
        v_dot=g.v_dot,
        keep_apart=KeepApartParams(d_s_m=sec.keep_apart_distance_m, omega=sec.keep_apart_rate),
        tc=TCParams(
            a=c.a,
            b=c.b,
            d=c.d,
            c1=c.c1,
            alpha_scale=c.alpha_scale,
            gamma_dot_min=c.gamma_dot_min,
            gamma_dot_max=c.gamma_dot_max,
            gamma_ddot_max=c.gamma_ddot_max,
            alpha_filter_s=c.alpha_filter_s,
            delay_ref_s=c.delay_ref_s,
            schedule_gain=c.schedule_gain if c.schedule == "on_time" else 0.0,
            catch_up_max=c.catch_up_max,
        ),
    )


def build_plan(m: Mission, hover_throttle: Array | None = None) -> FlightPlan:
    """Build the plan; ``hover_throttle`` overrides the model's m g / f_max (e.g. read from
    each vehicle's MPC_THR_HOVER by ``gcs run``)."""
    sec, g = m.mission, m.gains
    paths = mission_paths(m)
    starts = paths.start_points()
    init = np.array([v.initial_position_m for v in m.vehicles], dtype=float)
    top = np.column_stack([init[:, 0], init[:, 1], starts[:, 2]])
    climb = float(np.max(top[:, 2] - init[:, 2]))
    takeoff_s = max(2.0, climb / sec.takeoff_speed_mps)
    takeoff = PathSet([line_curve(a, b) for a, b in zip(init, top, strict=True)], takeoff_s)
    ends = paths.end_points()
    land_s = max(2.0, float(np.max(ends[:, 2] + LAND_DEPTH_M)) / sec.land_speed_mps)
    params = _fleet_params(m)
    mass = params.mass
    hover = mass * GRAVITY / params.f_max if hover_throttle is None else np.asarray(hover_throttle)
    return FlightPlan(
        mission=m,
        names=[v.name for v in m.vehicles],
        paths=paths,
        takeoff=takeoff,
        takeoff_s=takeoff_s,
        pre_s=takeoff_s + sec.settle_s,
        land_s=land_s,
        params=params,
        disturbance=DisturbanceParams(
            kind=g.disturbance,
            tau_s=g.disturbance_tau_s,
            k_i=g.k_i,
            max_n=g.disturbance_max_n,
            window_m=2.0 * g.disturbance_max_n / g.k_x,
        ),
        mass=mass,
        hover_throttle=hover,
        initial_enu=init,
    )


PER_VEHICLE_GAINS = frozenset({"k_x", "k_v", "k_R", "k_R_yaw"})
"""gains.* that the controller holds per vehicle: runs that differ in them fly in one batch."""
PER_VEHICLE_COORDINATION = frozenset({"a", "b", "d", "alpha_scale"})
"""coordination.* (eq 29's gains) that may be per vehicle in :class:`TCParams`, likewise."""


def _fields_but(obj: Any, names: frozenset[str]) -> tuple[Any, ...]:
    return tuple(getattr(obj, f.name) for f in dataclasses.fields(obj) if f.name not in names)


def batch_key(plan: FlightPlan) -> tuple[Any, ...]:
    """What plans must share to be flown side by side by one controller (:func:`stack_plans`):
    the mission's sections other than the vehicles, the network, the disturbances and the
    gains held per vehicle (:data:`PER_VEHICLE_GAINS`, :data:`PER_VEHICLE_COORDINATION`), the
    fleet's size and the phase timing."""
    m = plan.mission
    return (
        m.mission,
        _fields_but(m.coordination, PER_VEHICLE_COORDINATION),
        _fields_but(m.gains, PER_VEHICLE_GAINS),
        len(plan.names),
        plan.takeoff_s,
        plan.pre_s,
        plan.land_s,
        plan.paths.duration_s,
    )


def _differ(what: str) -> ValueError:
    return ValueError(f"plans differ in {what}: they cannot be flown in one batch")


def _stack(values: list[Any], what: str) -> Any:
    """Per-vehicle arrays end to end; anything else must be the same in every plan."""
    first = values[0]
    if isinstance(first, np.ndarray):
        return np.concatenate(values)
    if any(v != first for v in values[1:]):
        raise _differ(what)
    return first


T = TypeVar("T")


def _merge(objs: list[T], n: int, per_vehicle: frozenset[str], what: str) -> T:
    """One of the plans' parameter dataclasses: the ``per_vehicle`` fields in which they
    differ as (plans x n,) arrays, every other field the same in all."""
    first = objs[0]
    changes = {}
    for f in dataclasses.fields(first):  # type: ignore[arg-type]
        values = [getattr(o, f.name) for o in objs]
        if all(np.array_equal(v, values[0]) for v in values[1:]):
            continue
        if f.name not in per_vehicle:
            raise _differ(f"{what}.{f.name}")
        changes[f.name] = np.concatenate([np.broadcast_to(v, (n,)) for v in values])
    return dataclasses.replace(first, **changes) if changes else first  # type: ignore[type-var]


def stack_plans(plans: list[FlightPlan]) -> FlightPlan:
    """Plans of one mission (equal :func:`batch_key`) as one plan of len(plans) fleets laid
    end to end: vehicle i of fleet r is row r N + i. Its ``mission`` is the first plan's (the
    gains that differ between the plans are in ``params`` and ``disturbance``, per vehicle)."""
    if len(plans) == 1:
        return plans[0]
    if len({batch_key(p) for p in plans}) != 1:
        raise _differ("their mission or timing")
    first = plans[0]
    n = len(first.names)
    fields = {f.name for f in dataclasses.fields(first.params)} - {"runs", "tc"}
    params = dataclasses.replace(
        first.params,
        **{k: _stack([getattr(p.params, k) for p in plans], k) for k in fields},
        tc=_merge([p.params.tc for p in plans], n, PER_VEHICLE_COORDINATION, "coordination"),
        runs=len(plans),
    )
    timing = first.mission.mission.timing
    return dataclasses.replace(
        first,
        names=[name for p in plans for name in p.names],
        paths=PathSet([c for p in plans for c in p.paths.curves], first.paths.duration_s, timing),
        takeoff=PathSet([c for p in plans for c in p.takeoff.curves], first.takeoff_s),
        params=params,
        # the integral's window 2 max_n / k_x follows k_x
        disturbance=_merge([p.disturbance for p in plans], n, frozenset({"window_m"}), "gains"),
        mass=np.concatenate([p.mass for p in plans]),
        hover_throttle=np.concatenate([p.hover_throttle for p in plans]),
        initial_enu=np.concatenate([p.initial_enu for p in plans]),
    )
