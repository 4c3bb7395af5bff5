"""Lockstep simulation: FleetController -> frames -> QuadrotorFleet, gamma shared in process.

Deterministic: the same mission file (and network seed) gives the same numbers. Each control
period the controller reads the vehicles' NED state through ``gcs.frames`` exactly as
``gcs run`` reads ODOMETRY, and its commands go through the same conversion to FRD rates and
normalized thrust; the physics then runs at >= 500 Hz until the next control step. gamma is
published at ``gamma_rate_hz`` as encoded payloads through the receive-side filter (link
schedule, loss, delay) that ``gcs run`` applies to zenoh samples.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.fleet.controller import FleetController
from gcs.fleet.plan import FlightPlan, build_plan
from gcs.flightlog import FlightLogWriter, StepRecord
from gcs.frames import command_enu_to_mavlink, enu_to_ned, state_ned_to_enu
from gcs.mission.schema import Mission
from gcs.network.neighbours import NeighbourTable, ReceiveFilter
from gcs.network.payload import GammaMessage, decode, encode
from gcs.network.schedule import LinkSchedule
from gcs.summary import build_summary, controller_figures, write_summary
from gcs.vehicles import disturbance_windows, estimator_seed, quad_params
from gcs.viewer.recorder import MCAP_NAME, FoxgloveRecorder
from vehicle_sim.model import BOOT_YAW_NED_RAD, QuadrotorFleet
from vehicle_sim.px4.land_detector import LandDetector

__all__ = ["SimResult", "run_sim", "PHYSICS_MIN_HZ"]

PHYSICS_MIN_HZ = 500.0


@dataclass(frozen=True)
class SimResult:
    summary: dict[str, Any]
    out_dir: Path


def _time_limit(plan: FlightPlan) -> float:
    sec = plan.mission.mission
    return 3.0 * sec.duration_s + sec.hold_s + plan.land_s + 30.0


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
    models = quad_params(mission)
    # the thrust is converted with the hover throttle the vehicles report (MPC_THR_HOVER), as
    # gcs run does, not with the true one
    plan = build_plan(mission, np.array([q.mpc_thr_hover for q in models]))
    names = plan.names
    n = len(names)
    sec = mission.mission
    fleet = QuadrotorFleet(
        models,
        enu_to_ned(plan.initial_enu),
        np.full(n, BOOT_YAW_NED_RAD),
        disturbance_windows(mission),
        seeds=[estimator_seed(mission, v.instance) for v in mission.vehicles],
    )
    ctrl = FleetController(plan)
    detector = LandDetector(n)
    no_climb_control = np.zeros(n, dtype=bool)  # offboard rates throughout
    net = mission.network
    coord = mission.coordination
    schedule = LinkSchedule(names, net)
    filt = ReceiveFilter(schedule, net.loss_probability, net.delay_s, net.seed)
    table = NeighbourTable(names, coord.extrapolate, coord.stale_after_s)
    dt = 1.0 / sec.control_rate_hz
    substeps = max(1, math.ceil(dt * physics_hz - 1e-9))
    dt_phys = dt / substeps
    gamma_every = max(1, round(sec.control_rate_hz / coord.gamma_rate_hz))
    # who hears whom in the base graph: a message offered to anyone else is only counted as
    # ignored (no draw of the loss), so it is offered to these alone, in the same order
    hearers = [[int(j) for j in np.flatnonzero(schedule.base[:, i])] for i in range(n)]
    seq = np.zeros(n, dtype=np.int64)
    sent = received = 0
    log = FlightLogWriter(out_dir / "log.csv", names, wall_clock=wall_clock, keep=True)
    rec = FoxgloveRecorder(names, plan.paths, mcap_path=out_dir / MCAP_NAME) if mcap else None
    status = "aborted"
    t = -plan.pre_s
    k = 0
    limit = _time_limit(plan)
    fleet.set_armed(True)
    try:
        while t <= limit:
            t = -plan.pre_s + k * dt
            for receiver, msg in filt.due(t):
                if table.receive(receiver, msg, t):
                    received += 1
            x, v, R = state_ned_to_enu(fleet.est_pos_ned, fleet.est_vel_ned, fleet.quat_ned_frd)
            # what the vehicles' autopilots say of landing, as gcs run hears it
            landed = detector.update(
                t,
                fleet.armed,
                fleet.cmd_thrust,
                plan.hover_throttle,
                fleet.est_vel_ned,
                fleet.rates_frd,
                no_climb_control,
                no_climb_control,
            ).copy()
            step = ctrl.step(t, x, v, R, landed, table.estimates(t))
            pf = step.out.pf
            rates_frd, thrust = command_enu_to_mavlink(
                pf.f, pf.omega_c, plan.mass, plan.hover_throttle
            )
            fleet.set_armed(step.armed)
            fleet.command(t, rates_frd, thrust)
            if k % gamma_every == 0 and t >= 0.0:
                for i, name in enumerate(names):
                    seq[i] += 1
                    wire = encode(
                        GammaMessage(name, int(seq[i]), t, step.gamma[i], step.gamma_dot[i])
                    )
                    sent += 1
                    msg = decode(wire)  # frozen: one decoded message serves every receiver
                    for j in hearers[i]:
                        filt.offer(j, msg, t)
            logged = StepRecord(step, x, v, R, rates_frd, thrust, schedule.adjacency(t))
            log.write(logged)
            if rec is not None:  # log time: the simulation's, from the take-off
                rec.write(logged, round(k * dt * 1e9))
            if ctrl.finished:
                status = "completed"
                break
            for s in range(substeps):
                fleet.step(t + s * dt_phys, dt_phys)
            k += 1
    finally:
        log.close()
        if rec is not None:
            rec.close()
    wall = wall_clock() - wall0
    sim_time = t + plan.pre_s
    bounds = fleet.tracking_bounds()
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
        for name, b in zip(names, bounds, strict=True)
    }
    for name, figs in controller_figures(ctrl.hover_throttle_estimate, names).items():
        vehicle_extra[name].update(figs)
    summary = build_summary(
        log.in_memory(),  # the figures from the steps as flown; log.csv is their export
        plan.paths,
        status=status,
        mode="sim",
        coordination=coord.mode,
        section=sec,
        sim_time_s=sim_time,
        wall_time_s=wall,
        extra={
            "real_time_factor": sim_time / wall if wall > 0 else None,
            "network": {
                "gamma_sent": sent,
                "gamma_received": received,
                "gamma_dropped": filt.dropped,
                "gamma_dropped_by_schedule": filt.dropped_link,
                "gamma_dropped_by_loss": filt.dropped_loss,
            },
            "control": {
                "steps": k + 1,
                "rate_hz": sec.control_rate_hz,
                "physics_hz": substeps / dt,
            },
        },
        vehicle_extra=vehicle_extra,
    )
    write_summary(out_dir / "summary.json", summary)
    return SimResult(summary, out_dir)
