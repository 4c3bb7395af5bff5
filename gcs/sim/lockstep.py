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
from numpy.typing import NDArray

from gcs.control.so3 import Array
from gcs.fleet.plan import FlightPlan, build_plan, mission_paths, stack_plans
from gcs.fleet.tick import FleetTick, TickIn
from gcs.flightlog import FlightLog, StepFrame, StepKeeper, StepRecord, step_frame
from gcs.frames import enu_to_ned
from gcs.mission.schema import Mission
from gcs.network.neighbours import ReceiveFilter
from gcs.network.payload import GammaMessage, decode, encode
from gcs.network.radio import RangeRadio
from gcs.network.schedule import LinkSchedule
from gcs.vehicles import disturbance_windows, estimator_seed, quad_params
from vehicle_sim.model import BOOT_YAW_NED_RAD, QuadrotorFleet, TrackingBounds
from vehicle_sim.model.disturbances import DisturbanceWindow
from vehicle_sim.model.quadrotor import Integrator
from vehicle_sim.px4.land_detector import LandDetector

__all__ = ["Flown", "fly", "PHYSICS_MIN_HZ", "time_limit"]

PHYSICS_MIN_HZ = 500.0
INTEGRATOR: Integrator = "euler"
"""The vehicle model's step in gcs sim: one forward-Euler step, as PX4's SIH integrates
(vehicle-sim steps it at SIH's 250 Hz), here at 500 Hz. Over a 3 s manoeuvre it is within
0.4 mm of RK4 at the same rate (tests/unit/test_vehicle_model.py), on square_swap within
0.6 mm of the closest approach RK4 gives; and it is a quarter of RK4's four derivatives a
step (the flight loop of square_swap 2.59 -> 1.93 s, one after the other, 2026-12-25)."""
PROGRESS_EVERY = 100
"""Control steps between two reports of ``on_progress``."""

StepHook = Callable[[int, StepFrame], None]
"""Called after every control step of a single run: (k, its frame)."""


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
    return plan.time_limit_s


class _Network:
    """One run's gamma exchange: its receive filter over its link schedule, into its rows of
    the batch's neighbour table (rows ``row0`` .. ``row0`` + N)."""

    def __init__(self, m: Mission, schedule: LinkSchedule, row0: int) -> None:
        net = m.network
        self.names = schedule.names
        self.schedule = schedule
        self.row0 = row0
        self.radio = None if net.radio is None else RangeRadio(mission_paths(m), net.radio)
        self.filt = ReceiveFilter(schedule, net.loss_probability, net.delay_s, net.seed, self.radio)
        # who hears whom in the base graph: a message offered to anyone else is only counted
        # as ignored (no draw of the loss), so it is offered to these alone, in the same order
        n = len(self.names)
        base = schedule.base
        self.hearers = [[int(j) for j in np.flatnonzero(base[:, i])] for i in range(n)]
        self.index = {name: i for i, name in enumerate(self.names)}
        self.sent = 0
        self.received = 0

    def due(self, t: float) -> list[tuple[int, GammaMessage]]:
        """The messages delivered at t, by the batch's row of the receiver."""
        return [(self.row0 + receiver, msg) for receiver, msg in self.filt.due(t)]

    def publish(self, t: float, msgs: list[GammaMessage]) -> None:
        for msg in msgs:
            i = self.index[msg.sender]
            self.sent += 1
            wire = decode(encode(msg))  # frozen: one decoded message serves every receiver
            for j in self.hearers[i]:
                self.filt.offer(j, wire, t)

    def figures(self) -> dict[str, int]:
        return {
            "gamma_sent": self.sent,
            "gamma_received": self.received,
            "gamma_dropped": self.filt.dropped,
            "gamma_dropped_by_schedule": self.filt.dropped_link,
            "gamma_dropped_by_loss": self.filt.dropped_loss,
            **({} if self.radio is None else {"gamma_dropped_by_range": self.filt.dropped_range}),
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


class _Batch:
    """The runs flown side by side: their plans, one vehicle model and one control tick over
    all their vehicles, each run's gamma network; one control period at a time."""

    def __init__(
        self, missions: Sequence[Mission], physics_hz: float, columns: Sequence[str] | None
    ) -> None:
        self.runs = runs = len(missions)
        models = [quad_params(m) for m in missions]
        # the thrust is converted with the hover throttle the vehicles report (MPC_THR_HOVER),
        # as gcs run does, not with the true one
        self.plans = [
            build_plan(m, np.array([q.mpc_thr_hover for q in qs]))
            for m, qs in zip(missions, models, strict=True)
        ]
        self.plan = plan = stack_plans(self.plans)
        self.n = n = len(self.plans[0].names)
        total = runs * n
        windows: list[DisturbanceWindow] = []
        for r, m in enumerate(missions):
            windows += [replace(w, vehicle=w.vehicle + r * n) for w in disturbance_windows(m)]
        self.fleet = QuadrotorFleet(
            [q for qs in models for q in qs],
            enu_to_ned(plan.initial_enu),
            np.full(total, BOOT_YAW_NED_RAD),
            windows,
            seeds=[estimator_seed(m, v.instance) for m in missions for v in m.vehicles],
            integrator=INTEGRATOR,
        )
        names = self.plans[0].names
        # gcs run's control period, for every run's vehicles at once (its separation watch
        # says where gcs run would have held a fleet; gcs sim has no autopilot to hold it with)
        self.tick = FleetTick(plan.mission, plan, names, np.zeros((total, 3)), runs=runs)
        self.detector = LandDetector(total)
        self.no_climb_control = np.zeros(total, dtype=bool)  # offboard rates throughout
        self.schedules = _schedules(missions, names)
        self.distinct = list({id(sc): sc for sc in self.schedules}.values())  # once a step
        self.nets = [_Network(m, self.schedules[r], r * n) for r, m in enumerate(missions)]
        self.dt = 1.0 / plan.mission.mission.control_rate_hz
        self.substeps = max(1, math.ceil(self.dt * physics_hz - 1e-9))
        self.keeper = StepKeeper(names, columns)

    def _in_range(self, links: NDArray[np.bool_], gamma: Array) -> NDArray[np.bool_]:
        """The schedule's links less those out of each run's radio range (model = "range")."""
        if all(net.radio is None for net in self.nets):
            return links
        links = links.copy()
        n = self.n
        for r, net in enumerate(self.nets):
            if net.radio is not None:
                rows = slice(r * n, (r + 1) * n)
                links[rows] &= net.radio.in_range(list(range(n)), gamma[rows])
        return links

    def period(self, k: int, t: float, flying: list[int]) -> StepFrame:
        """Control period k at mission time t for the runs still ``flying``: gamma in, the
        tick on what the vehicles report, commands to the model, gamma out; its frame kept."""
        fleet, n = self.fleet, self.n
        due = [d for r in flying for d in self.nets[r].due(t)]
        # what the vehicles' autopilots say of landing, as gcs run hears it
        landed = self.detector.update(
            t,
            fleet.armed,
            fleet.cmd_thrust,
            self.plan.hover_throttle,
            fleet.est_vel_ned,
            fleet.rates_frd,
            self.no_climb_control,
            self.no_climb_control,
        ).copy()
        odometry = np.hstack(
            [fleet.est_pos_ned, fleet.est_vel_ned, fleet.quat_ned_frd, fleet.rates_frd]
        )
        truth = np.hstack([fleet.pos_ned, fleet.vel_ned])
        o = self.tick(k, TickIn(t, odometry, landed, fleet.armed.copy(), due, None, truth))
        step = o.step
        fleet.set_armed(step.armed)
        fleet.command(t, o.rates_frd, o.thrust)
        for r in flying:
            net = self.nets[r]
            net.received += sum(o.received_by_row[r * n : (r + 1) * n])
            net.publish(
                t, [m for m, row in zip(o.gamma_out, o.gamma_rows, strict=True) if row // n == r]
            )
        now = {id(sc): sc.adjacency(t) for sc in self.distinct}
        links = (
            now[id(self.schedules[0])]
            if self.runs == 1
            else np.concatenate([now[id(sc)] for sc in self.schedules])
        )
        links = self._in_range(links, step.gamma)
        frame = step_frame(StepRecord(step, o.x, o.v, o.R, o.rates_frd, o.thrust, links, o.x_true))
        self.keeper.keep(frame)
        return frame

    def physics(self, t: float) -> None:
        """The vehicle model from t to the next control period."""
        dt_phys = self.dt / self.substeps
        for s in range(self.substeps):
            self.fleet.step(t + s * dt_phys, dt_phys)

    def tracking(self, r: int) -> list[TrackingBounds]:
        return self.fleet.tracking_bounds(range(r * self.n, (r + 1) * self.n))

    def flown(
        self, r: int, completed: bool, steps: int, last_t: float, tracking: list[TrackingBounds]
    ) -> Flown:
        """Run r as flown: completed after ``steps`` control steps, or aborted by the time
        limit (its log then as far as the batch flew); ``last_t``: its last step's time."""
        n = self.n
        return Flown(
            plan=self.plans[r],
            status="completed" if completed else "aborted",
            steps=steps,
            sim_time_s=last_t + self.plan.pre_s,
            log=self.keeper.log(r, steps if completed else None),
            network=self.nets[r].figures(),
            tracking=tracking,
            hover_throttle_estimate=self.tick.ctrl.hover_throttle_estimate[r * n : (r + 1) * n],
            physics_hz=self.substeps / self.dt,
        )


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
    b = _Batch(missions, physics_hz, columns)
    plan, sec = b.plan, b.plan.mission.mission
    steps = np.zeros(runs, dtype=np.int64)  # control steps flown by each run, 0: still flying
    done_t = np.zeros(runs)
    tracking: dict[int, list[TrackingBounds]] = {}
    t = -plan.pre_s
    k = 0
    limit = time_limit(plan)
    nominal = plan.pre_s + sec.duration_s + sec.hold_s + (plan.land_s if sec.end == "land" else 0)
    b.fleet.set_armed(True)
    while t <= limit:
        t = -plan.pre_s + k * b.dt
        flying = [r for r in range(runs) if steps[r] == 0]
        frame = b.period(k, t, flying)
        if on_step is not None:
            on_step(k, frame)
        finished = b.tick.ctrl.finished_runs
        for r in flying:
            if finished[r]:  # its tracking bounds as they stand (a hover's vehicles fly on)
                steps[r], done_t[r] = k + 1, t
                tracking[r] = b.tracking(r)
        if steps.all():
            break
        if on_progress is not None and k % PROGRESS_EVERY == 0:
            on_progress(min(0.99, (t + plan.pre_s) / nominal))  # 1: when it is done
        b.physics(t)
        k += 1
    return [
        b.flown(r, True, int(steps[r]), float(done_t[r]), tracking[r])
        if steps[r] > 0
        # aborted: its steps and tracking bounds as the time limit found them
        else b.flown(r, False, k + 1, t, b.tracking(r))
        for r in range(runs)
    ]
