"""Lockstep flight of one run of a mission, or of many runs side by side in one batch.

FleetController -> frames -> QuadrotorFleet, gamma shared in process. Each control period the
controller reads the vehicles' NED state through ``gcs.frames`` exactly as ``gcs run`` reads
ODOMETRY, and its commands go through the same conversion to FRD rates and normalized thrust;
the physics then runs at >= 500 Hz until the next control step. gamma is published at
``gamma_rate_hz`` as encoded payloads through the receive-side filter (link schedule, loss,
delay) that ``gcs run`` applies to zenoh samples, one filter and neighbour table per run.

A batch of runs (``gcs sweep``) is one controller and one vehicle model over all their vehicles
laid end to end (:func:`gcs.fleet.plan.stack_plans`): numpy's cost per call is then shared by
the runs, and every vehicle's numbers are bit for bit those of its run flown alone, so that
``gcs sim --seed S`` reproduces any run of a sweep exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from gcs.fleet.controller import FleetController
from gcs.fleet.plan import FlightPlan, build_plan, stack_plans
from gcs.flightlog import FlightLog, StepKeeper, StepRecord, step_table
from gcs.frames import command_enu_to_mavlink, enu_to_ned, state_ned_to_enu
from gcs.mission.schema import Mission
from gcs.network.neighbours import NeighbourTable, ReceiveFilter
from gcs.network.payload import GammaMessage, decode, encode
from gcs.network.schedule import LinkSchedule
from gcs.vehicles import disturbance_windows, estimator_seed, quad_params
from vehicle_sim.model import BOOT_YAW_NED_RAD, QuadrotorFleet, TrackingBounds
from vehicle_sim.model.disturbances import DisturbanceWindow
from vehicle_sim.px4.land_detector import LandDetector

__all__ = ["Flown", "fly", "PHYSICS_MIN_HZ", "time_limit"]

PHYSICS_MIN_HZ = 500.0
PROGRESS_EVERY = 100
"""Control steps between two reports of ``on_progress``."""

StepHook = Callable[[int, StepRecord, np.ndarray], None]
"""Called after every control step of a single run: (k, record, :func:`step_table` of it)."""


@dataclass(frozen=True)
class Flown:
    """One run as flown: what its summary is made of."""

    plan: FlightPlan
    status: str
    """completed, or aborted (the time limit came first)."""
    steps: int
    """Control steps flown, the last included."""
    sim_time_s: float
    log: FlightLog
    network: dict[str, int]
    tracking: list[TrackingBounds]
    hover_throttle_estimate: np.ndarray
    physics_hz: float


def time_limit(plan: FlightPlan) -> float:
    sec = plan.mission.mission
    return 3.0 * sec.duration_s + sec.hold_s + plan.land_s + 30.0


class _Network:
    """One run's gamma exchange: its receive filter over its link schedule, into its rows of
    the batch's neighbour table (rows ``row0`` .. ``row0`` + N)."""

    def __init__(self, m: Mission, schedule: LinkSchedule, row0: int) -> None:
        net = m.network
        self.names = schedule.names
        self.schedule = schedule
        self.row0 = row0
        self.filt = ReceiveFilter(schedule, net.loss_probability, net.delay_s, net.seed)
        # who hears whom in the base graph: a message offered to anyone else is only counted
        # as ignored (no draw of the loss), so it is offered to these alone, in the same order
        n = len(self.names)
        base = schedule.base
        self.hearers = [[int(j) for j in np.flatnonzero(base[:, i])] for i in range(n)]
        self.seq = np.zeros(n, dtype=np.int64)
        self.sent = 0
        self.received = 0

    def deliver(self, table: NeighbourTable, t: float) -> None:
        for receiver, msg in self.filt.due(t):
            if table.receive(self.row0 + receiver, msg, t):
                self.received += 1

    def publish(self, t: float, gamma: np.ndarray, gamma_dot: np.ndarray) -> None:
        for i, name in enumerate(self.names):
            self.seq[i] += 1
            wire = encode(GammaMessage(name, int(self.seq[i]), t, gamma[i], gamma_dot[i]))
            self.sent += 1
            msg = decode(wire)  # frozen: one decoded message serves every receiver
            for j in self.hearers[i]:
                self.filt.offer(j, msg, t)

    def figures(self) -> dict[str, int]:
        return {
            "gamma_sent": self.sent,
            "gamma_received": self.received,
            "gamma_dropped": self.filt.dropped,
            "gamma_dropped_by_schedule": self.filt.dropped_link,
            "gamma_dropped_by_loss": self.filt.dropped_loss,
        }


def _schedules(missions: Sequence[Mission], names: list[str]) -> list[LinkSchedule]:
    """Each run's link schedule; runs with the same links and dropouts share one."""
    made: dict[tuple[object, ...], LinkSchedule] = {}
    out = []
    for m in missions:
        net = m.network
        key = (net.links, net.dropouts, net.session_outages)
        if key not in made:
            made[key] = LinkSchedule(names, net)
        out.append(made[key])
    return out


def fly(
    missions: Sequence[Mission],
    *,
    physics_hz: float = PHYSICS_MIN_HZ,
    on_step: StepHook | None = None,
    columns: Sequence[str] | None = None,
    on_progress: Callable[[float], None] | None = None,
) -> list[Flown]:
    """Fly the missions side by side (one run each; they must share
    :func:`gcs.fleet.plan.batch_key`) until each is finished or its time limit; ``on_step``
    (a single run only) sees every step; the logs keep ``columns`` (all by default);
    ``on_progress`` hears now and then how far the flight is, 0..1 of its nominal length."""
    runs = len(missions)
    if on_step is not None and runs != 1:
        raise ValueError("on_step follows a single run")
    models = [quad_params(m) for m in missions]
    # the thrust is converted with the hover throttle the vehicles report (MPC_THR_HOVER), as
    # gcs run does, not with the true one
    plans = [
        build_plan(m, np.array([q.mpc_thr_hover for q in qs]))
        for m, qs in zip(missions, models, strict=True)
    ]
    plan = stack_plans(plans)
    n = len(plans[0].names)
    total = runs * n
    sec = plan.mission.mission
    windows: list[DisturbanceWindow] = []
    for r, m in enumerate(missions):
        windows += [replace(w, vehicle=w.vehicle + r * n) for w in disturbance_windows(m)]
    fleet = QuadrotorFleet(
        [q for qs in models for q in qs],
        enu_to_ned(plan.initial_enu),
        np.full(total, BOOT_YAW_NED_RAD),
        windows,
        seeds=[estimator_seed(m, v.instance) for m in missions for v in m.vehicles],
    )
    ctrl = FleetController(plan)
    detector = LandDetector(total)
    no_climb_control = np.zeros(total, dtype=bool)  # offboard rates throughout
    names = plans[0].names
    coord = plan.mission.coordination
    # one table for every run's agents: rows end to end, columns the agents of a fleet
    heard = NeighbourTable(names, coord.extrapolate, coord.stale_after_s, names * runs)
    schedules = _schedules(missions, names)
    distinct = list({id(sc): sc for sc in schedules}.values())  # adjacency once a step each
    nets = [_Network(m, schedules[r], r * n) for r, m in enumerate(missions)]
    dt = 1.0 / sec.control_rate_hz
    substeps = max(1, math.ceil(dt * physics_hz - 1e-9))
    dt_phys = dt / substeps
    gamma_every = max(1, round(sec.control_rate_hz / coord.gamma_rate_hz))
    keeper = StepKeeper(names, columns)
    steps = np.zeros(runs, dtype=np.int64)  # control steps flown by each run, 0: still flying
    done_t = np.zeros(runs)
    tracking: dict[int, list[TrackingBounds]] = {}
    t = -plan.pre_s
    k = 0
    limit = time_limit(plan)
    nominal = plan.pre_s + sec.duration_s + sec.hold_s + (plan.land_s if sec.end == "land" else 0)
    fleet.set_armed(True)
    while t <= limit:
        t = -plan.pre_s + k * dt
        flying = [r for r in range(runs) if steps[r] == 0]
        for r in flying:
            nets[r].deliver(heard, t)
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
        step = ctrl.step(t, x, v, R, landed, heard.estimates(t))
        pf = step.out.pf
        rates_frd, thrust = command_enu_to_mavlink(pf.f, pf.omega_c, plan.mass, plan.hover_throttle)
        fleet.set_armed(step.armed)
        fleet.command(t, rates_frd, thrust)
        if k % gamma_every == 0 and t >= 0.0:
            for r in flying:
                rows = slice(r * n, (r + 1) * n)
                nets[r].publish(t, step.gamma[rows], step.gamma_dot[rows])
        now = {id(sc): sc.adjacency(t) for sc in distinct}
        links = (
            now[id(schedules[0])]
            if runs == 1
            else np.concatenate([now[id(sc)] for sc in schedules])
        )
        rec = StepRecord(step, x, v, R, rates_frd, thrust, links)
        table = step_table(rec)
        keeper.keep(rec, table)
        if on_step is not None:
            on_step(k, rec, table)
        finished = ctrl.finished_runs
        for r in flying:
            if finished[r]:  # its tracking bounds as they stand (a hover's vehicles fly on)
                steps[r], done_t[r] = k + 1, t
                tracking[r] = fleet.tracking_bounds(range(r * n, (r + 1) * n))
        if steps.all():
            break
        if on_progress is not None and k % PROGRESS_EVERY == 0:
            on_progress(min(0.99, (t + plan.pre_s) / nominal))  # 1: when it is done
        for s in range(substeps):
            fleet.step(t + s * dt_phys, dt_phys)
        k += 1
    out = []
    for r in range(runs):
        if r not in tracking:  # aborted: the bounds as the time limit found them
            tracking[r] = fleet.tracking_bounds(range(r * n, (r + 1) * n))
        completed = steps[r] > 0
        last_t = done_t[r] if completed else t
        out.append(
            Flown(
                plan=plans[r],
                status="completed" if completed else "aborted",
                steps=int(steps[r]) if completed else k + 1,
                sim_time_s=last_t + plan.pre_s,
                log=keeper.log(r, int(steps[r]) if completed else None),
                network=nets[r].figures(),
                tracking=tracking[r],
                hover_throttle_estimate=ctrl.hover_throttle_estimate[r * n : (r + 1) * n],
                physics_hz=substeps / dt,
            )
        )
    return out
