"""The record of one ``gcs run``: what the parts measured, made into summary.json.

The service fills it as the run goes (what the vehicles reported at start-up, the plan, the
take-off time, which had landed at the end) and the parts keep their own figures (the links,
the gamma bus, the control loop, the vehicles' watch, the launcher); :meth:`RunRecord.summary`
puts them together, with the flight's figures computed from the steps kept in memory
(gcs.summary), as ``gcs sim`` does: log.csv is their export, not read back.
"""

from __future__ import annotations

import dataclasses
import resource
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.fleet.plan import FlightPlan, build_plan
from gcs.flightlog import StepKeeper
from gcs.mission.schema import Mission
from gcs.run.control_loop import ControlLoop, LoopStats
from gcs.run.gamma_bus import GammaBus
from gcs.run.launcher import Launcher
from gcs.run.link import VehicleLink
from gcs.run.link_hub import LinkHub
from gcs.run.state_out import StatePublisher
from gcs.run.vehicle_watch import VehicleWatch
from gcs.summary import LOG_COLUMNS, build_summary, controller_figures, write_summary

__all__ = ["RunRecord", "process_figures"]


def process_figures() -> dict[str, float]:
    """This process's CPU time and peak memory so far (the simulators report their own)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return {"cpu_s": ru.ru_utime + ru.ru_stime, "max_rss_mb": ru.ru_maxrss / 1024}


@dataclass
class RunRecord:
    m: Mission
    sub_mission: Mission
    """The mission of the vehicles flown here (a shard's)."""
    out_dir: Path
    links: Sequence[VehicleLink]
    bus: GammaBus
    watch: VehicleWatch
    launcher: Launcher
    loop: ControlLoop | None = None
    priority: str = "normal priority"
    """The control loop's scheduling, as granted (gcs.realtime)."""
    plan: FlightPlan | None = None
    hover: np.ndarray | None = None
    """MPC_THR_HOVER of each vehicle, as read at start-up."""
    loss_t: np.ndarray | None = None
    """COM_OF_LOSS_T of each vehicle, s."""
    t_start_local: float | None = None
    """The loop's clock at the take-off."""
    landed_at_exit: dict[str, bool] | None = None
    steps: StepKeeper | None = None
    """The flown steps, the columns the summary reads (log.csv is their export)."""
    hub: LinkHub | None = None
    """The MAVLink channels, whose traffic the summary gives by endpoint."""
    feed: StatePublisher | None = None
    """What was published for a ground monitor (``--publish-state``)."""

    def keep_steps(self) -> StepKeeper:
        fleet = [v.name for v in self.m.vehicles]  # a shard's link masks span the whole fleet
        self.steps = StepKeeper([lk.name for lk in self.links], LOG_COLUMNS, fleet)
        return self.steps

    def _startup(self) -> dict[str, float | None]:
        """From the first vehicle's first heartbeat: to the take-off, and to mission t = 0."""
        firsts = [lk.first_heartbeat_at for lk in self.links if lk.first_heartbeat_at is not None]
        if not firsts or self.t_start_local is None or self.plan is None:
            return {"first_heartbeat_to_takeoff_s": None, "first_heartbeat_to_t0_s": None}
        takeoff = self.t_start_local - min(firsts)
        return {
            "first_heartbeat_to_takeoff_s": takeoff,
            "first_heartbeat_to_t0_s": takeoff + self.plan.pre_s,
        }

    def _control(self) -> dict[str, Any]:
        stats = self.loop.stats if self.loop is not None else LoopStats()
        return {
            **stats.figures(),
            "commands_sent": sum(lk.commands_sent for lk in self.links),
            "rate_hz": self.m.mission.control_rate_hz,
            "priority": self.priority,
        }

    def _sections(self) -> dict[str, Any]:
        loop, watch = self.loop, self.watch
        hold = loop.fleet_hold if loop is not None else None
        preflight = loop.preflight if loop is not None else None
        return {
            "control": self._control(),
            "network": self.bus.figures(),
            "realtime": {
                "limits": dataclasses.asdict(self.m.realtime),
                "preflight": None if preflight is None else preflight.figures(),
                "held": loop.realtime_hold if loop is not None else None,
            },
            "startup": self._startup(),
            "process": process_figures(),
            "vehicles_lost": dict(watch.lost),
            "vehicles_held": dict(watch.held),
            "vehicle_events": watch.event_records(),
            "fleet_held": None
            if hold is None
            else {
                "at_s": hold.t,
                "pair": list(hold.pair),
                "distance_m": hold.distance_m,
                "limit_m": hold.limit_m,
            },
            "landed_at_exit": self.landed_at_exit,
            "shard": [lk.name for lk in self.links],
            "mavlink_links": self.hub.stats() if self.hub is not None else [],
            "autopilot": self.launcher.autopilot(),
            "monitor_feed": None if self.feed is None else self.feed.figures(),
        }

    def _vehicles(self) -> dict[str, dict[str, Any]]:
        names = [lk.name for lk in self.links]
        out: dict[str, dict[str, Any]] = {
            lk.name: {"mavlink_rejected": dict(lk.errors.counts)} for lk in self.links
        }
        if self.hover is not None and self.loss_t is not None:  # reported at start-up
            for i, n in enumerate(names):
                out[n]["mpc_thr_hover"] = float(self.hover[i])
                out[n]["com_of_loss_t_s"] = float(self.loss_t[i])
        if self.loop is not None:
            est = self.loop.tick.ctrl.hover_throttle_estimate
            for n, figs in controller_figures(est, names).items():
                out[n].update(figs)
        for n, figs in self.launcher.vehicle_figures().items():
            out[n].update(figs)
        for n, why in self.watch.lost.items():
            out[n]["lost"] = why
        for n, why in self.watch.held.items():
            out[n]["held"] = why
        return out

    def summary(self, status: str, sim_time: float, wall: float, reason: str) -> dict[str, Any]:
        """summary.json, written to the run's folder and returned."""
        plan = self.plan or build_plan(self.sub_mission)  # the paths, also after a failed start
        extra = self._sections()
        if reason:
            extra["reason"] = reason
        vehicles = self._vehicles()
        log = self.steps.log() if self.steps is not None else None
        if log is not None and len(log.t) > 0:
            summary = build_summary(
                log,
                plan.paths,
                status=status,
                mode="run",
                coordination=self.m.coordination.mode,
                section=self.m.mission,
                sim_time_s=sim_time,
                wall_time_s=wall,
                extra=extra,
                vehicle_extra=vehicles,
            )
        else:
            summary = {
                "status": status,
                "mode": "run",
                "coordination": self.m.coordination.mode,
                "sim_time_s": sim_time,
                "wall_time_s": wall,
                **extra,
                "vehicles": vehicles,
            }
        write_summary(self.out_dir / "summary.json", summary)
        return summary
