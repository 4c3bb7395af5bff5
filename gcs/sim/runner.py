"""``gcs sim``: one run of a mission flown in lockstep (:mod:`gcs.sim.lockstep`), written out.

Deterministic: the same mission file (and network seed) gives the same numbers. The summary
is made from the steps as flown, in memory; ``log.csv`` and ``flight.mcap`` are exports.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.mission.schema import Mission
from gcs.sim.exports import Exports
from gcs.sim.lockstep import PHYSICS_MIN_HZ, Flown, fly
from gcs.summary import build_summary, controller_figures, write_summary

__all__ = ["SimResult", "run_sim", "summarize", "PHYSICS_MIN_HZ"]


@dataclass(frozen=True)
class SimResult:
    summary: dict[str, Any]
    out_dir: Path


def summarize(mission: Mission, run: Flown, wall_time_s: float) -> dict[str, Any]:
    """The summary of one run as flown (what ``summary.json`` holds)."""
    names = run.plan.names
    vehicle_extra = {
        name: {
            "tracking_bounds": {
                "delta_p_rad_s": b.delta_p,
                "delta_q_rad_s": b.delta_q,
                "delta_r_rad_s": b.delta_r,
                "delta_f_n": b.delta_f,
                "rms_p_rad_s": b.rms_p,
                "rms_q_rad_s": b.rms_q,
                "rms_r_rad_s": b.rms_r,
                "rms_f_n": b.rms_f,
            }
        }
        for name, b in zip(names, run.tracking, strict=True)
    }
    for name, figs in controller_figures(run.hover_throttle_estimate, names).items():
        vehicle_extra[name].update(figs)
    sec = mission.mission
    wall = wall_time_s
    return build_summary(
        run.log,
        run.plan.paths,
        status=run.status,
        mode="sim",
        coordination=mission.coordination.mode,
        section=sec,
        sim_time_s=run.sim_time_s,
        wall_time_s=wall,
        extra={
            "real_time_factor": run.sim_time_s / wall if wall > 0 else None,
            "network": run.network,
            "control": {
                "steps": run.steps,
                "rate_hz": sec.control_rate_hz,
                "physics_hz": run.physics_hz,
            },
        },
        vehicle_extra=vehicle_extra,
    )


def run_sim(
    mission: Mission,
    out_dir: Path,
    *,
    wall_clock: Callable[[], float] = time.perf_counter,
    physics_hz: float = PHYSICS_MIN_HZ,
    mcap: bool = True,
) -> SimResult:
    """Fly the mission in lockstep; write ``log.csv``, ``summary.json`` and (with ``mcap``)
    ``flight.mcap`` into out_dir."""
    out_dir.mkdir(parents=True, exist_ok=True)
    wall0 = wall_clock()
    # log.csv and flight.mcap are written beside the flight by a process of their own
    with Exports(out_dir, mission, mcap) as exports:
        (run,) = fly([mission], physics_hz=physics_hz, on_step=exports.write)
    summary = summarize(mission, run, wall_clock() - wall0)
    write_summary(out_dir / "summary.json", summary)
    return SimResult(summary, out_dir)
