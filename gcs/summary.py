"""``summary.json``: the figures of one flight, computed from its log (the same for sim and run).

* ``arrival_time_s``: first t >= 0 at which a vehicle is within ``arrival_radius_m`` of its end
  point, once it has been beyond it (a closed path starts at its end); ``arrival_spread_s``:
  the largest difference between those times; per vehicle ``schedule_slip_s``: its arrival
  time less the nominal one (when x_d(t) itself comes within ``arrival_radius_m`` of the end:
  gamma = t, the schedule), > 0 late.
* ``progress_spread_max_s``: over the coordinated phase, the largest gap between the vehicles'
  physical progress along their paths, where progress is the gamma of the point of the path
  closest to the vehicle (in seconds of path time).
* ``passage_spread_s``: the largest, over gamma = 1/2, 5/8 and 3/4 of duration_s, of the
  spread of the instants at which the vehicles' progress first passed it from t = 3 s on
  (gcs.track.passage_times; a point that one of them did not pass then is left out). It
  measures the coordination where the paths move fast: a position error dx shifts a passage
  by dx over the path's speed there, 0.9 to 2.2 times its mean speed for the septic timing
  law, where near the end the same error shifts the arrival by seconds a metre (0.27 m/s at
  0.15 m from the end): the arrival spread measures the estimate there as much as the
  coordination.
* ``truth``: where the vehicles' true positions are known (gcs sim; gcs run of vehicle-sim or
  PX4 SIH, which send HIL_STATE_QUATERNION), the position figures again against the truth:
  arrival, passage and progress spreads, min separation, max |x_true - x_d| from t = 3 s, and
  per vehicle arrival, final error and max error. The figures above are of the estimate the
  law flew on, as a real vehicle's can only be.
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
from gcs.track import (
    SETTLED_FROM_S,
    Rows,
    Track,
    nominal_arrivals,
    progress_along,
    spread,
    track_figures,
)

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

LOG_COLUMNS = ("gamma", "gamma_dot", "x", "y", "z", "ex_x", "ex_y", "ex_z", "kept_apart") + (
    "xd_x",
    "xd_y",
    "xd_z",
    "true_x",
    "true_y",
    "true_z",
)
"""The numeric columns of the flight log that :func:`build_summary` reads."""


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


def _none_if_nan(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _separation_warning(
    log: FlightLog, tr: Track, rows: Rows, section: MissionSection
) -> list[str]:
    """Two vehicles closer than mission.min_separation_m in the coordinated phase."""
    names = log.names
    min_sep, k, j = tr.closest
    if j < 0 or not min_sep < section.min_separation_m:
        return []
    iu = np.triu_indices(len(names), 1)
    return [
        f"vehicles {names[iu[0][j]]} and {names[iu[1][j]]} came within {min_sep:.2f} m "
        f"of each other at t = {float(log.t[rows.coord][k]):.2f} s "
        f"(mission.min_separation_m = {section.min_separation_m:g})"
        + (
            f"; below mission.hold_separation_m = {section.hold_separation_m:g}, "
            "where gcs run holds the fleet"
            if min_sep < section.hold_separation_m
            else ""
        )
    ]


def _truth_figures(
    log: FlightLog, paths: PathSet, rows: Rows, radius: float, final_k: int | None, est: Track
) -> dict[str, Any] | None:
    """summary.json's ``truth``: the position figures again, of the simulated truth (gcs sim;
    gcs run where the vehicles send HIL_STATE_QUATERNION), where every vehicle that stayed in
    the graph has one over the whole coordinated phase; None elsewhere."""
    if "true_x" not in log.num:
        return None
    pos = log.vec("true")
    if not rows.coord.any() or not np.isfinite(pos[rows.coord][:, rows.flown]).all():
        return None
    if np.array_equal(pos, log.vec("pos"), equal_nan=True):
        tr = est  # the true state reported: the estimate's figures are the truth's
    else:
        ex = np.linalg.norm(pos - log.vec("xd"), axis=2)
        tr = track_figures(log, paths, pos, ex, rows, radius)
    final = tr.dist_end[final_k] if final_k is not None else np.full(len(log.names), np.nan)
    return {
        "arrival_spread_s": _none_if_nan(tr.arrival_spread),
        "passage_spread_s": _none_if_nan(tr.passage_spread),
        "progress_spread_max_s": _none_if_nan(tr.progress_spread_max),
        "min_separation_m": _none_if_nan(tr.closest[0]),
        "max_position_error_settled_m": _none_if_nan(
            float(np.max(tr.max_ex_settled[rows.flown], initial=-np.inf))
        ),
        "vehicles": {
            n: {
                "arrival_time_s": _none_if_nan(float(tr.arrivals[i])),
                "final_position_error_m": _none_if_nan(float(final[i])),
                "max_position_error_settled_m": _none_if_nan(float(tr.max_ex_settled[i])),
            }
            for i, n in enumerate(log.names)
        },
    }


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


def _final_figures(log: FlightLog, rows: Rows) -> tuple[float, int | None]:
    """The gamma spread when the fleet first holds at the end (or at the last step), and the
    last step of the hold (None: no hold), where the final errors are taken."""
    gamma, flown = log.num["gamma"], rows.flown
    if rows.hold.any():
        held = np.flatnonzero(rows.hold)
        return float(spread(gamma[int(held[0])][flown])), int(held[-1])
    return (float(spread(gamma[-1][flown])) if len(gamma) else math.nan), None


def _vehicle_arrays(
    log: FlightLog, paths: PathSet, rows: Rows, tr: Track, radius: float, final_k: int | None
) -> dict[str, Array]:
    """The per-vehicle figures, one array each (NaN where a vehicle has none); final errors
    at step ``final_k`` (:func:`_final_figures`)."""
    return {
        "arrival_time_s": tr.arrivals,
        "schedule_slip_s": tr.arrivals - nominal_arrivals(paths, radius),
        "final_position_error_m": (
            tr.dist_end[final_k] if final_k is not None else np.full(len(log.names), np.nan)
        ),
        "rms_position_error_m": tr.rms_ex,
        "max_position_error_settled_m": tr.max_ex_settled,
        "gamma_dot_min_settled": np.where(rows.settled, log.num["gamma_dot"], np.inf).min(
            axis=0, initial=np.inf
        ),
        "landed_after_s": _landed_after(log),
    }


def _fleet_figures(
    log: FlightLog, rows: Rows, tr: Track, per_vehicle: dict[str, Array], gamma_spread: float
) -> dict[str, Any]:
    """The fleet's figures: spreads, separation, the worst vehicle's, the phases' lengths."""
    t, flown = log.t, rows.flown
    coord_t = t[rows.coord & rows.after0]
    landed_after = per_vehicle["landed_after_s"]
    return {
        "arrival_spread_s": tr.arrival_spread,
        "passage_spread_s": tr.passage_spread,
        "progress_spread_max_s": tr.progress_spread_max,
        "min_separation_m": tr.closest[0],
        "gamma_spread_final": gamma_spread,
        "settled_from_s": SETTLED_FROM_S,
        "max_position_error_settled_m": float(
            np.max(per_vehicle["max_position_error_settled_m"][flown], initial=-np.inf)
        ),
        "gamma_dot_min_settled": float(
            np.min(per_vehicle["gamma_dot_min_settled"][flown], initial=np.inf)
        ),
        "coordinated_phase_s": (
            float(coord_t[-1] - coord_t[0] + (t[1] - t[0] if len(t) > 1 else 0.0))
            if coord_t.size
            else math.nan
        ),
        "landing_s": (
            float(np.nanmax(landed_after)) if np.isfinite(landed_after).any() else math.nan
        ),
    }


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
    rows = Rows.of(log)
    flown = rows.flown
    radius = section.arrival_radius_m
    tr = track_figures(
        log, paths, log.vec("pos"), np.linalg.norm(log.vec("ex"), axis=2), rows, radius
    )
    kept_s = _kept_apart_s(log)
    warnings = _separation_warning(log, tr, rows, section)
    warnings += _path_warnings(names, flown, tr.max_ex_settled, kept_s, section)
    gamma_spread, final_k = _final_figures(log, rows)
    per_vehicle = _vehicle_arrays(log, paths, rows, tr, radius, final_k)
    vehicles = {
        n: {k: _none_if_nan(float(a[i])) for k, a in per_vehicle.items()}
        | {"kept_apart_s": float(kept_s[i])}
        | (vehicle_extra or {}).get(n, {})
        for i, n in enumerate(names)
    }
    figures = _fleet_figures(log, rows, tr, per_vehicle, gamma_spread)
    fleet = {k: _none_if_nan(v) for k, v in figures.items()}
    out: dict[str, Any] = {
        "status": "degraded" if status == "completed" and warnings else status,
        "warnings": warnings,
        "mode": mode,
        "coordination": coordination,
        **fleet,
        "sim_time_s": float(sim_time_s),
        "wall_time_s": float(wall_time_s),
        "vehicles": vehicles,
    }
    truth = _truth_figures(log, paths, rows, radius, final_k, tr)
    if truth is not None:
        out["truth"] = truth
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
