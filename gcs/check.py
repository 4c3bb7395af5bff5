"""``gcs check``: validate a mission beyond its syntax and report the Lemma 1 quantities.

:func:`validate_feasibility` raises :class:`MissionError` for what no vehicle can fly (a path
needing more thrust than the vehicle has, eq 9; a link schedule that never connects the graph);
``gcs check``, ``gcs sim`` and ``gcs run`` all call it before anything starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.control.analysis import (
    closest_approach,
    initial_attitude_psi,
    path_bounds,
    persistency_of_excitation,
    schedule_prediction,
)
from gcs.fleet.plan import FlightPlan, build_plan
from gcs.link_advice import consensus_report, format_advice
from gcs.mission.errors import MissionError
from gcs.mission.schema import Mission
from gcs.network.radio import RangeRadio, RangeSchedule, range_report
from gcs.network.schedule import LinkSchedule
from gcs.summary import nominal_arrivals

__all__ = ["Feasible", "feasible", "validate_feasibility", "check_report", "format_report"]

LATE_S = 0.1
"""An on-time fleet predicted to arrive later than this after the schedule: catch-up infeasible."""
PE_WINDOWS_S = [0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 30.0]


def _connected(adj: np.ndarray) -> bool:
    n = adj.shape[0]
    seen = {0}
    stack = [0]
    while stack:
        i = stack.pop()
        for j in np.flatnonzero(adj[i]):
            if int(j) not in seen:
                seen.add(int(j))
                stack.append(int(j))
    return len(seen) == n


def mission_signing_key(m: Mission) -> bytes | None:
    """The mission's MAVLink signing key, or None; a MissionError if it cannot be loaded."""
    from gcs.mavlink.signing import SigningKeyError, load_key

    sec = m.security
    if not sec.signing:
        return None
    key = "security.signing_key_file" if sec.signing_key_file else "security.signing_key_env"
    try:
        return load_key(sec.signing_key_file, sec.signing_key_env)
    except SigningKeyError as exc:
        raise MissionError(m.file, key, str(exc)) from None


@dataclass(frozen=True)
class Feasible:
    """A mission that can be flown: its plan, and its signing key loaded (None: unsigned)."""

    plan: FlightPlan
    signing_key: bytes | None


def validate_feasibility(m: Mission) -> FlightPlan:
    """Build the flight plan, refusing missions that cannot be flown. Returns the plan."""
    return feasible(m).plan


def feasible(m: Mission) -> Feasible:
    """:func:`validate_feasibility` with the signing key it loaded, for ``gcs run`` to use
    (the key file is read once)."""
    key = mission_signing_key(m)
    plan = build_plan(m)
    bounds = path_bounds(plan.paths, plan.mass)
    f_max = plan.params.f_max
    for i in range(len(m.vehicles)):
        if bounds.thrust_needed_n[i] >= f_max[i]:
            raise MissionError(
                m.file,
                f"vehicles[{i}].path",
                f"needs {bounds.thrust_needed_n[i]:.1f} N of thrust at gamma = "
                f"{bounds.thrust_needed_at_gamma[i]:.2f} s, more than max_thrust_n = "
                f"{f_max[i]:g} N (eq 9); slow it down (duration_s) or smooth it",
            )
    g = m.gains
    if g.disturbance == "integral":
        for i, v in enumerate(m.vehicles):
            # Routh on m s^3 + k_v s^2 + k_x s + k_i: the integral loop is stable iff this holds
            if g.k_i * v.params.mass_kg >= g.k_x * g.k_v:
                raise MissionError(
                    m.file,
                    "gains.k_i",
                    f"must be below k_x k_v / m = {g.k_x * g.k_v / v.params.mass_kg:.3g} "
                    f"(vehicles[{i}]) for the integral loop to be stable",
                    g.k_i,
                )
    n = len(m.vehicles)
    if n > 1 and m.coordination.mode == "tcpf":
        sched = LinkSchedule(plan.names, m.network)
        union = np.zeros((n, n), dtype=bool)
        for t in np.arange(0.0, m.mission.duration_s, 0.01):
            union |= sched.adjacency(float(t))
        if not _connected(union):
            raise MissionError(
                m.file,
                "network",
                "the link schedule never connects the graph over the mission "
                "(eq 19 cannot hold); add links or shorten the dropouts",
            )
    return Feasible(plan, key)


def _schedule_report(m: Mission, plan: FlightPlan, warnings: list[str]) -> dict[str, Any]:
    """The schedule: when the fleet arrives after its vehicles held back (the mission's hold
    disturbances), predicted by eq 29 on one agent (:func:`schedule_prediction`), and for the
    on-time schedule the thrust that its catch-up speed needs (eq 9 at that gamma_dot)."""
    c = m.coordination
    tc = plan.params.tc
    nominal = float(np.nanmax(nominal_arrivals(plan.paths, m.mission.arrival_radius_m)))
    holds = sorted((d.start_s, d.end_s) for d in m.disturbances if d.kind == "hold")
    report: dict[str, Any] = {"schedule": c.schedule, "nominal_arrival_s": nominal}
    if c.mode == "tcpf" and c.schedule == "on_time":
        u = min(1.0 + c.catch_up_max, c.gamma_dot_max)
        need = path_bounds(plan.paths, plan.mass, gamma_dot=u, gamma_ddot_max=c.gamma_ddot_max)
        report["catch_up_gamma_dot"] = u
        report["catch_up_thrust_n"] = {
            name: float(need.thrust_needed_n[k]) for k, name in enumerate(plan.names)
        }
        for k, name in enumerate(plan.names):
            if need.thrust_needed_n[k] >= plan.params.f_max[k]:
                warnings.append(
                    f"catch-up at gamma_dot = {u:g} needs {need.thrust_needed_n[k]:.1f} N for "
                    f"{name}, more than max_thrust_n = {plan.params.f_max[k]:g} N "
                    "(coordination.catch_up_max)"
                )
    if holds and c.mode == "tcpf":
        horizon = m.mission.duration_s + 4.0 * sum(e - s for s, e in holds) + 10.0
        pred = schedule_prediction(tc, holds, nominal, horizon)
        report["predicted_arrival_s"] = pred.arrival_s
        report["predicted_lateness_s"] = pred.lateness_s
        report["back_on_clock_s"] = pred.back_on_clock_s
        if c.schedule == "on_time" and pred.lateness_s > LATE_S:
            warnings.append(
                f"on-time catch-up infeasible: after the holds the fleet arrives at "
                f"{pred.arrival_s:.1f} s at the earliest, {pred.lateness_s:.1f} s after the "
                f"schedule's {nominal:.1f} s (gamma_dot <= {c.gamma_dot_max:g}, |gamma_ddot| <= "
                f"{c.gamma_ddot_max:g}, catch_up_max {c.catch_up_max:g})"
            )
    return report


def _closeness_warnings(
    m: Mission, names: list[str], d: float, i: int, j: int, g: float
) -> list[str]:
    """Two paths closer at equal gamma than the mission's separation, or its keep-apart."""
    near = f"paths {names[i]} and {names[j]} come within {d:.2f} m of each other at equal gamma "
    near += f"({g:.2f} s), below"
    keep = m.mission.keep_apart_distance_m
    if len(names) > 1 and d < m.mission.min_separation_m:
        return [
            f"{near} mission.min_separation_m {m.mission.min_separation_m:g} m: the "
            "fleet flies that close when it keeps together"
        ]
    if len(names) > 1 and d < keep:
        return [
            f"{near} the keep-apart distance {keep:g} m (mission.keep_apart_m): the "
            "barrier will brake the vehicles off their schedule where they do"
        ]
    return []


def _path_rows(m: Mission, plan: FlightPlan, bounds: Any, psi0: Any) -> dict[str, Any]:
    """Each path's length, bounds (eqs 5, 6), thrust needed (eq 9) and Psi(R~(0)) (eq 34)."""
    return {
        name: {
            "kind": m.vehicles[k].path.kind,
            "length_m": float(bounds.length_m[k]),
            "b1_m_s": float(bounds.b1[k]),
            "b2_m_s2": float(bounds.b2[k]),
            "thrust_needed_n": float(bounds.thrust_needed_n[k]),
            "max_thrust_n": float(plan.params.f_max[k]),
            "psi_R0": float(psi0[k]),
        }
        for k, name in enumerate(plan.names)
    }


def _excitation_report(
    sched: LinkSchedule | RangeSchedule, n: int, horizon: float
) -> dict[str, Any]:
    """Eq 19's persistency of excitation of the links over each window that fits the mission,
    and the window with the best rate bound of eq 33."""
    windows = [T for T in PE_WINDOWS_S if horizon >= T]
    pe = persistency_of_excitation(sched.adjacency, n, horizon, windows)
    best = max(pe, key=lambda r: r.lambda_tc_bound) if pe else None
    return {
        "persistency_of_excitation": [
            {
                "T_s": r.T_s,
                "mu": r.mu,
                "worst_window_start_s": r.worst_window_start_s,
                "lambda_tc_bound": r.lambda_tc_bound,
            }
            for r in pe
        ],
        "best_lambda_tc_bound": None
        if best is None
        else {"T_s": best.T_s, "mu": best.mu, "lambda_tc_bound": best.lambda_tc_bound},
    }


def check_report(m: Mission, settle_within_s: float | None = None) -> dict[str, Any]:
    """Everything ``gcs check`` prints, as a dict (also ``gcs check --json``); the topology
    advice aims at ``settle_within_s`` (gcs.link_advice's default: None)."""
    plan = validate_feasibility(m)
    names = plan.names
    n = len(names)
    bounds = path_bounds(plan.paths, plan.mass)
    d, i, j, g = closest_approach(plan.paths) if n > 1 else (float("nan"), 0, 0, 0.0)
    start = np.column_stack([plan.initial_enu[:, :2], plan.paths.start_points()[:, 2]])
    psi0 = initial_attitude_psi(plan.paths, start, plan.params.k_x, plan.mass, plan.params.psi_d)
    scripted = LinkSchedule(names, m.network)
    radio = m.network.radio
    # model = "range": the links the paths keep at equal gamma
    ranged = None if radio is None else RangeSchedule(scripted, RangeRadio(plan.paths, radio))
    sched = scripted if ranged is None else ranged
    horizon = m.mission.duration_s
    c = m.coordination
    warnings = _closeness_warnings(m, names, d, i, j, g)
    keep = m.mission.keep_apart_distance_m
    schedule = _schedule_report(m, plan, warnings)
    consensus = consensus_report(m, plan, sched, warnings, settle_within_s)
    return {
        "mission": m.mission.name,
        "file": m.file,
        "vehicles": n,
        "duration_s": m.mission.duration_s,
        "coordination": {
            "mode": c.mode,
            "reference": c.reference,
            "a": c.a,
            "b": c.b,
            "c1": c.c1,
            "alpha_scale": c.alpha_scale,
            "gamma_dot_bounds": [c.gamma_dot_min, c.gamma_dot_max],
        },
        "paths": _path_rows(m, plan, bounds, psi0),
        "b1_sum": float(bounds.b1.sum()),
        "b2_sum": float(bounds.b2.sum()),
        "closest_approach": {
            "distance_m": d,
            "pair": [names[i], names[j]] if n > 1 else [],
            "gamma_s": g,
        },
        "keep_apart": {"distance_m": keep, "rate": m.mission.keep_apart_rate},
        "attitude_domain_ok": bool(np.all(psi0 < 1.0)),
        **_excitation_report(sched, n, horizon),
        "network": {
            "links": [list(link) for link in m.network.links],
            "dropouts": len(m.network.dropouts),
            "loss_probability": m.network.loss_probability,
            "delay_s": m.network.delay_s,
        },
        "schedule": schedule,
        "consensus": consensus,
        "radio": None if ranged is None else range_report(ranged, horizon),
        "warnings": warnings,
    }


def _network_lines(r: dict[str, Any]) -> list[str]:
    """The report's links: eq 19's excitation and eq 33's bound, the consensus, the topology
    advice, the range radio."""
    lines = ["link schedule, persistency of excitation (eq 19) and rate bound (eq 33):"]
    for pe in r["persistency_of_excitation"]:
        lines.append(
            f"  T = {pe['T_s']:5.1f} s  mu = {pe['mu']:8.4f}  "
            f"lambda_TC < {pe['lambda_tc_bound']:.3e} 1/s"
            f"  (worst window from t = {pe['worst_window_start_s']:.2f} s)"
        )
    b = r["best_lambda_tc_bound"]
    if b:
        lines.append(
            f"  best bound: lambda_TC < {b['lambda_tc_bound']:.3e} 1/s with T = {b['T_s']:g} s"
        )
    cs = r["consensus"]
    if cs:
        lines.append(
            f"consensus (eq 29's disagreement modes): lambda_2 {cs['lambda_2_base']:.4f} "
            f"({cs['lambda_2_mean']:.4f} over the dropouts), slowest mode decays at "
            f"{cs['slowest_rate_per_s']:.3f} 1/s: settles in {cs['settling_s']:.1f} s"
        )
        lines += format_advice(cs["advice"])
    rr = r.get("radio")
    if rr:
        weak = sorted(rr["link_in_range_share"].items(), key=lambda kv: kv[1])[:6]
        lines.append(
            f"radio (range {rr['range_m']:g} m, at equal gamma): the links in range connect "
            f"the fleet {100 * rr['connected_share']:.0f} % of the flight; least in range: "
            + ", ".join(f"{k} {100 * v:.0f} %" for k, v in weak)
            + (f"; never: {', '.join(rr['never_in_range'])}" if rr["never_in_range"] else "")
        )
    return lines


def format_report(r: dict[str, Any]) -> str:
    c = r["coordination"]
    lines = [
        f"mission {r['mission']} ({r['file']}): {r['vehicles']} vehicles, "
        f"t_f = {r['duration_s']:g} s",
        f"coordination: {c['mode']} (reference {c['reference']}, a = {c['a']:g}, b = {c['b']:g}, "
        f"c1 = {c['c1']:g}, alpha scale = {c['alpha_scale']:g}, "
        f"gamma_dot in [{c['gamma_dot_bounds'][0]:g}, {c['gamma_dot_bounds'][1]:g}])",
        "paths (eqs 5, 6, 9; Psi(R~(0)) of eq 34 from the take-off hover):",
    ]
    for name, p in r["paths"].items():
        lines.append(
            f"  {name:>8}  {p['kind']:<9} {p['length_m']:6.2f} m  b1 {p['b1_m_s']:5.2f} m/s  "
            f"b2 {p['b2_m_s2']:5.2f} m/s^2  thrust {p['thrust_needed_n']:5.1f} of "
            f"{p['max_thrust_n']:g} N  Psi(R~(0)) {p['psi_R0']:.3f}"
        )
    lines.append(
        f"  b1 = {r['b1_sum']:.2f} m/s, b2 = {r['b2_sum']:.2f} m/s^2 (sums over the fleet)"
    )
    ca = r["closest_approach"]
    if ca["pair"]:
        lines.append(
            f"closest approach at equal gamma: {ca['distance_m']:.2f} m "
            f"({ca['pair'][0]}-{ca['pair'][1]} at gamma = {ca['gamma_s']:.2f} s)"
        )
    ka = r["keep_apart"]
    lines.append(
        f"keep-apart barrier: every vehicle brakes to stay {ka['distance_m']:g} m from the others "
        f"(rate {ka['rate']:g}/s: a closing of v m/s stops within v/{ka['rate']:g} m)"
        if ka["distance_m"] > 0
        else "keep-apart barrier: off (mission.keep_apart_m = 0)"
    )
    lines.append(
        "attitude domain (eq 34): "
        + (
            "Psi(R~(0)) < 1 for every vehicle"
            if r["attitude_domain_ok"]
            else "VIOLATED: some Psi(R~(0)) >= 1"
        )
    )
    lines += _network_lines(r)
    sc = r["schedule"]
    line = f"schedule: {sc['schedule']}, nominal arrival {sc['nominal_arrival_s']:.2f} s"
    if "catch_up_gamma_dot" in sc:
        need = max(sc["catch_up_thrust_n"].values())
        line += f"; catch-up at gamma_dot up to {sc['catch_up_gamma_dot']:g} needs {need:.1f} N"
    if "predicted_arrival_s" in sc:
        back = sc["back_on_clock_s"]
        line += (
            f"; after the holds: arrival at {sc['predicted_arrival_s']:.2f} s at the earliest "
            f"({sc['predicted_lateness_s']:+.2f} s), "
            + (
                "not back on the clock before it arrives"
                if back is None
                else f"back on the clock at {back:.1f} s"
            )
        )
    lines.append(line)
    lines.extend(f"warning: {w}" for w in r["warnings"])
    lines.append("valid")
    return "\n".join(lines)
