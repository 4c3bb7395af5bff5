"""``summary.json``: the figures of one flight, computed from its log (the same for sim and run).

* ``arrival_time_s``: first t >= 0 at which a vehicle is within ``arrival_radius_m`` of its end
  point, once it has been beyond it (a closed path starts at its end); ``arrival_spread_s``:
  the largest difference between those times; per vehicle ``schedule_slip_s``: its arrival
  time less the nominal one (when x_d(t) itself comes within ``arrival_radius_m`` of the end:
  gamma = t, the schedule), > 0 late.
* ``progress_spread_max_s``: over the coordinated phase, the largest gap between the vehicles'
  physical progress along their paths, where progress is the gamma of the point of the path
  closest to the vehicle (in seconds of path time).
* ``min_separation_m``: smallest distance between any two vehicles in the coordinated phase.
* ``gamma_spread_final``: max - min gamma when the last gamma reached duration_s.
* ``final_position_error_m``: distance from the end point when ``hold_s`` is over (before any
  landing); ``rms_position_error_m``: RMS of |e_x| over the coordinated phase.
* ``max_position_error_settled_m`` and ``gamma_dot_min_settled``: the largest |e_x| and the
  smallest gamma_dot over the coordinated phase from t = ``settled_from_s`` (3 s) on, per
  vehicle and over the fleet: a flight that went badly (a vehicle far off its path, a fleet
  that crawled) shows there even when it arrived together.
* ``kept_apart_s`` (per vehicle): how long the keep-apart barrier (gcs.control.keep_apart)
  braked the vehicle, s.
* ``coordinated_phase_s``: from t = 0 until every gamma reached duration_s (nominal:
  duration_s); ``landing_s``: from the start of the landing until the last vehicle was done
  (landed by its autopilot's land detector), per vehicle ``landed_after_s``.

The spreads (arrival, progress, gamma) are over the vehicles that stayed in the graph; when a
vehicle was lost or held, ``figures_over`` names the ones they cover. Separation covers all.

``warnings``: one line per limit of the mission that the flight crossed (two vehicles closer
than ``mission.min_separation_m``, lost or held ones included, at their last known positions;
the |e_x| from t = 3 s of a vehicle that stayed in the graph over
``mission.max_path_error_m``); a flight that completed with any is ``degraded``, not
``completed``: arriving together is not enough when a vehicle was far off its path.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.control.paths import PathSet
from gcs.control.so3 import Array
from gcs.flightlog import FlightLog
from gcs.mission.schema import MissionSection

__all__ = [
    "progress_along",
    "nominal_arrivals",
    "build_summary",
    "write_summary",
    "controller_figures",
    "largest_over_vehicles",
    "format_figure",
    "SETTLED_FROM_S",
    "LOG_COLUMNS",
]

LOG_COLUMNS = ("gamma", "gamma_dot", "x", "y", "z", "ex_x", "ex_y", "ex_z", "kept_apart")
"""The numeric columns of the flight log that :func:`build_summary` reads."""
SETTLED_FROM_S = 3.0
"""Mission time after which the initial errors (vehicle A's 2 m) are taken as absorbed, s."""


def largest_over_vehicles(s: dict[str, Any], key: str) -> float | None:
    """The largest of a per-vehicle figure of summary ``s``; None if a vehicle has none (never
    arrived, lost) or there is no vehicle."""
    vals = [v[key] for v in s["vehicles"].values()]
    return None if not vals or any(x is None for x in vals) else float(max(vals))


def format_figure(x: object, fmt: str) -> str:
    """A figure for a table or a final line, rounded; "n/a" where there is none (None, NaN,
    infinite)."""
    if not isinstance(x, int | float) or not math.isfinite(x):
        return "n/a"
    return format(x, fmt)


def _project(X: Array, P0: Array, seg: Array) -> tuple[Array, Array]:
    """Squared distances from each row of X (M, 3) to segments P0 + s seg (M, K, 3), and s."""
    rel = X[:, None, :] - P0
    s = np.clip((rel * seg).sum(axis=2) / np.maximum((seg**2).sum(axis=2), 1e-12), 0.0, 1.0)
    return ((rel - s[..., None] * seg) ** 2).sum(axis=2), s


def progress_along(paths: PathSet, pos: Array, samples: int = 1501, coarse: int = 10) -> Array:
    """gamma of the closest path point for each (step, vehicle) position (T, N, 3) -> (T, N).

    The path is a polyline of ``samples`` points; the nearest of every ``coarse``-th point is
    found first (one matrix product), then the nearest of the fine segments over two coarse
    intervals on either side of it (for a smooth path that does not come back near itself,
    the segment a search of all of them finds, at a fraction of the cost)."""
    grid = np.linspace(0.0, paths.duration_s, samples)
    pts = paths.sample(grid)  # (N, G, 3)
    T, N, _ = pos.shape
    out = np.full((T, N), np.nan)
    cidx = np.arange(0, samples, coarse)
    if cidx[-1] != samples - 1:
        cidx = np.append(cidx, samples - 1)
    width = 4 * coarse
    for i in range(N):
        P = pts[i]
        C = P[cidx]
        cc = np.einsum("kj,kj->k", C, C)
        for start in range(0, T, 512):
            X = pos[start : start + 512, i]
            ok = np.all(np.isfinite(X), axis=1)
            if not ok.any():
                continue
            Xo = X[ok]
            # |X - C|^2 less |X|^2, the same for every coarse point of a row
            kc = np.argmin(cc[None, :] - 2.0 * (Xo @ C.T), axis=1)
            lo = cidx[np.maximum(kc - 2, 0)]
            fine = np.minimum(lo[:, None] + np.arange(width)[None, :], samples - 2)
            d2, s = _project(Xo, P[fine], P[fine + 1] - P[fine])
            k = np.argmin(d2, axis=1)
            rows = np.arange(len(k))
            g = grid[fine[rows, k]] + s[rows, k] * (grid[1] - grid[0])
            block = out[start : start + 512, i]
            block[ok] = g
    return out


def nominal_arrivals(paths: PathSet, arrival_radius_m: float, step_s: float = 1e-3) -> Array:
    """Per vehicle the first t at which x_d(t) is within arrival_radius_m of its end point: when
    a vehicle that keeps the schedule (gamma = t) arrives."""
    ends = paths.end_points()[:, None, :]
    # a coarse pass finds the interval of the first crossing, a fine one within it
    coarse = np.arange(0.0, paths.duration_s + 10 * step_s, 10 * step_s)
    coarse[-1] = min(coarse[-1], paths.duration_s)
    d = _once_away(np.linalg.norm(paths.sample(coarse) - ends, axis=2).T, arrival_radius_m)
    t_hit = _first_within(coarse, d, arrival_radius_m)
    out = np.full(len(paths), np.nan)
    for i in np.flatnonzero(np.isfinite(t_hit)):
        fine = np.arange(max(t_hit[i] - 10 * step_s, 0.0), t_hit[i] + 0.5 * step_s, step_s)
        d_i = np.linalg.norm(paths.sample(fine, rows=[int(i)])[0] - ends[i], axis=1)
        out[i] = _first_within(fine, d_i[:, None], arrival_radius_m)[0]
    return out


def _once_away(dist: Array, radius: float) -> Array:
    """dist (T, N) to the end point, infinite until the first step at which it is beyond the
    radius: a closed path (a full ring) starts at its end, and has not arrived there then."""
    left = np.maximum.accumulate(dist > radius, axis=0)
    return np.where(left, dist, np.inf)


def _first_within(times: Array, dist: Array, radius: float) -> Array:
    """Per column of dist (T, N) the first of times (T,) at which it is <= radius; NaN if
    never (a NaN distance, a step without a row, is not within)."""
    hit = dist <= radius
    return np.where(hit.any(axis=0), times[np.argmax(hit, axis=0)], np.nan)


def _none_if_nan(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _spread(a: Array) -> Array:
    """max - min over the last axis (vehicles); NaN where there is no vehicle."""
    if a.shape[-1] == 0:
        return np.full(a.shape[:-1], np.nan)
    return np.asarray(np.nanmax(a, axis=-1) - np.nanmin(a, axis=-1))


def _closest_pair(
    P: Array, iu: tuple[NDArray[np.intp], NDArray[np.intp]], block: int = 256
) -> tuple[float, int, int]:
    """The smallest distance between two vehicles over the steps of P (T, N, 3): (distance,
    step, pair index in ``iu``), NaN positions left out, (nan, -1, -1) when there is none.
    Block by block over the steps and over the pairs of ``iu`` only: all N x N distances at
    once were 300 MB at 64 vehicles, most of gcs sim's peak memory."""
    best, at, pair = math.inf, -1, -1
    if iu[0].size == 0:
        return math.nan, at, pair
    for s in range(0, len(P), block):
        d = np.linalg.norm(P[s : s + block, iu[0]] - P[s : s + block, iu[1]], axis=2)
        if np.isnan(d).all():
            continue
        m = float(np.nanmin(d))
        if m < best:  # strictly: the first step of the closest approach, as one argmin
            k, j = np.unravel_index(int(np.nanargmin(d)), d.shape)
            best, at, pair = m, s + int(k), int(j)
    return (best if at >= 0 else math.nan), at, pair


def _coordinated_figures(
    log: FlightLog,
    paths: PathSet,
    pos: Array,
    ex_all: Array,
    coord_rows: NDArray[np.bool_],
    flown: NDArray[np.bool_],
    section: MissionSection,
    warnings: list[str],
) -> tuple[float, float, Array]:
    """Over the coordinated phase: the largest progress spread, the closest approach (warned
    of below mission.min_separation_m) and each vehicle's RMS |e_x|."""
    names = log.names
    if not coord_rows.any():
        return math.nan, math.nan, np.full(len(names), np.nan)
    spread = _spread(progress_along(paths, pos[coord_rows])[:, flown])
    # none stayed in the graph (an agent whose one vehicle was lost): no spread
    progress_spread_max = float(np.nanmax(spread)) if flown.any() else math.nan
    iu = np.triu_indices(len(names), 1)
    min_sep, k, j = _closest_pair(pos[coord_rows], iu)
    if iu[0].size and min_sep < section.min_separation_m:
        warnings.append(
            f"vehicles {names[iu[0][j]]} and {names[iu[1][j]]} came within {min_sep:.2f} m "
            f"of each other at t = {float(log.t[coord_rows][k]):.2f} s "
            f"(mission.min_separation_m = {section.min_separation_m:g})"
            + (
                f"; below mission.hold_separation_m = {section.hold_separation_m:g}, "
                "where gcs run holds the fleet"
                if min_sep < section.hold_separation_m
                else ""
            )
        )
    rms_ex = np.sqrt(np.nanmean(ex_all[coord_rows] ** 2, axis=0))
    return progress_spread_max, min_sep, rms_ex


def _kept_apart_s(log: FlightLog) -> Array:
    """How long the keep-apart barrier braked each vehicle, s."""
    kept = log.num.get("kept_apart")
    t = log.t
    if kept is None:
        return np.zeros(len(log.names))
    step_s = np.diff(t, append=t[-1]) if len(t) else t
    return np.asarray((np.nan_to_num(kept) * step_s[:, None]).sum(axis=0))


def _path_warnings(
    names: list[str],
    flown: NDArray[np.bool_],
    max_ex_settled: Array,
    kept_s: Array,
    section: MissionSection,
) -> list[str]:
    """A vehicle off its path past mission.max_path_error_m after SETTLED_FROM_S (one lost or
    held is reported as such: its path is not its own any more)."""
    return [
        f"vehicle {n} was {max_ex_settled[i]:.2f} m off its path after "
        f"t = {SETTLED_FROM_S:g} s (mission.max_path_error_m = "
        f"{section.max_path_error_m:g})"
        + (f"; the keep-apart barrier braked it for {kept_s[i]:.2f} s" if kept_s[i] > 0.0 else "")
        for i, n in enumerate(names)
        if flown[i] and max_ex_settled[i] > section.max_path_error_m
    ]


def _landed_after(log: FlightLog) -> Array:
    """Each vehicle's time from the start of the landing to done, s (NaN: never)."""
    t = log.t
    land_rows = np.any(np.isin(log.phase, ("land", "touchdown")), axis=1)
    land_t0 = float(t[land_rows][0]) if land_rows.any() else math.nan
    landed_after = np.full(len(log.names), np.nan)
    for i in range(len(log.names)):
        done = np.flatnonzero((log.phase[:, i] == "done") & (t >= land_t0))
        if done.size:
            landed_after[i] = float(t[done[0]]) - land_t0
    return landed_after


def _final_figures(
    log: FlightLog, dist_end: Array, hold_rows: NDArray[np.bool_], flown: NDArray[np.bool_]
) -> tuple[float, Array]:
    """The gamma spread when the fleet first holds at the end (or at the last step) and each
    vehicle's distance from its path's end at the last step of the hold."""
    gamma = log.num["gamma"]
    if hold_rows.any():
        k_first_hold = int(np.flatnonzero(hold_rows)[0])
        k_last_hold = int(np.flatnonzero(hold_rows)[-1])
        return float(_spread(gamma[k_first_hold][flown])), dist_end[k_last_hold]
    spread = float(_spread(gamma[-1][flown])) if len(gamma) else math.nan
    return spread, np.full(len(log.names), np.nan)


def build_summary(
    log: FlightLog,
    paths: PathSet,
    *,
    status: str,
    mode: str,
    coordination: str,
    section: MissionSection,
    sim_time_s: float,
    wall_time_s: float,
    extra: dict[str, Any] | None = None,
    vehicle_extra: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    names = log.names
    pos = log.vec("pos")
    t = log.t
    coord_rows = np.any(log.phase == "coordinated", axis=1)
    out_of_graph = np.isin(log.phase, ("lost", "held"))
    hold_rows = np.all((log.phase == "hold") | out_of_graph, axis=1) & ~coord_rows
    flown = ~np.any(out_of_graph, axis=0)  # stayed in the graph: the spreads are theirs
    after0 = t >= 0.0
    dist_end = np.linalg.norm(pos - paths.end_points()[None], axis=2)
    ex_all = np.linalg.norm(log.vec("ex"), axis=2)  # |e_x| of every (step, vehicle)
    radius = section.arrival_radius_m
    arrivals = _first_within(
        t, _once_away(np.where(after0[:, None], dist_end, 0.0), radius), radius
    )
    nominal = nominal_arrivals(paths, radius)
    arr = arrivals[flown]
    arrival_spread = float(_spread(arr)) if np.all(np.isfinite(arr)) else math.nan
    warnings: list[str] = []
    progress_spread_max, min_sep, rms_ex = _coordinated_figures(
        log, paths, pos, ex_all, coord_rows, flown, section, warnings
    )
    settled = (log.phase == "coordinated") & (t >= SETTLED_FROM_S)[:, None]
    max_ex_settled = np.where(settled, ex_all, -np.inf).max(axis=0, initial=-np.inf)
    gd_min_settled = np.where(settled, log.num["gamma_dot"], np.inf).min(axis=0, initial=np.inf)
    kept_s = _kept_apart_s(log)
    warnings += _path_warnings(names, flown, max_ex_settled, kept_s, section)
    coord_t = t[coord_rows & after0]
    landed_after = _landed_after(log)
    gamma_spread_final, final_err = _final_figures(log, dist_end, hold_rows, flown)
    vehicles: dict[str, Any] = {}
    for i, n in enumerate(names):
        vehicles[n] = {
            "arrival_time_s": _none_if_nan(float(arrivals[i])),
            "schedule_slip_s": _none_if_nan(float(arrivals[i] - nominal[i])),
            "final_position_error_m": _none_if_nan(float(final_err[i])),
            "rms_position_error_m": _none_if_nan(float(rms_ex[i])),
            "max_position_error_settled_m": _none_if_nan(float(max_ex_settled[i])),
            "gamma_dot_min_settled": _none_if_nan(float(gd_min_settled[i])),
            "landed_after_s": _none_if_nan(float(landed_after[i])),
            "kept_apart_s": float(kept_s[i]),
        }
        if vehicle_extra and n in vehicle_extra:
            vehicles[n].update(vehicle_extra[n])
    out: dict[str, Any] = {
        "status": "degraded" if status == "completed" and warnings else status,
        "warnings": warnings,
        "mode": mode,
        "coordination": coordination,
        "arrival_spread_s": _none_if_nan(arrival_spread),
        "progress_spread_max_s": _none_if_nan(progress_spread_max),
        "min_separation_m": _none_if_nan(min_sep),
        "gamma_spread_final": _none_if_nan(gamma_spread_final),
        "settled_from_s": SETTLED_FROM_S,
        "max_position_error_settled_m": _none_if_nan(
            float(np.max(max_ex_settled[flown], initial=-np.inf))
        ),
        "gamma_dot_min_settled": _none_if_nan(float(np.min(gd_min_settled[flown], initial=np.inf))),
        "coordinated_phase_s": _none_if_nan(
            float(coord_t[-1] - coord_t[0] + (t[1] - t[0] if len(t) > 1 else 0.0))
            if coord_t.size
            else math.nan
        ),
        "landing_s": _none_if_nan(
            float(np.nanmax(landed_after)) if np.isfinite(landed_after).any() else math.nan
        ),
        "sim_time_s": float(sim_time_s),
        "wall_time_s": float(wall_time_s),
        "vehicles": vehicles,
    }
    if not flown.all():
        # arrival, progress and gamma spreads leave out vehicles that were lost or held
        out["figures_over"] = [n for n, f in zip(names, flown, strict=True) if f]
    if extra:
        out.update(extra)
    return out


def controller_figures(
    hover_throttle_estimate: Array, names: list[str]
) -> dict[str, dict[str, Any]]:
    """Per vehicle what the controller learnt in flight: the hover throttle implied by its
    vertical force estimate at t = 0 (gcs.fleet.controller), None without an estimate."""
    return {
        n: {"hover_throttle_estimate": _none_if_nan(float(h))}
        for n, h in zip(names, hover_throttle_estimate, strict=True)
    }


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    tmp.replace(path)
