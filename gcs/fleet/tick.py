"""One control period of the ground service, without I/O: what ``gcs run`` does at each tick
between reading its sockets and writing to them.

In (:class:`TickIn`): mission time t, the newest ODOMETRY of every hosted vehicle (NED rows of
``gcs.run.link.VehicleLink.odometry_row``), which are landed (their autopilots' land detectors),
which are armed (their heartbeats), and the gamma messages due now (after the receive filter).
Out (:class:`TickOut`): the ENU state, the control step (the log's row), a SET_ATTITUDE_TARGET
(body rates FRD, normalized thrust) for each vehicle to be commanded, the landed vehicles that
get zero thrust and a disarm, the gamma messages to publish, and the separation lines.

The state between ticks is the controller's (:class:`gcs.fleet.controller.FleetController`),
what each agent has heard (:class:`gcs.network.neighbours.NeighbourTable`), the separation
watch and the gamma sequence. No clock, socket or task: tests drive it in-process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.control.predict import predict_state
from gcs.control.so3 import Array, BoolArray
from gcs.fleet.controller import FleetController
from gcs.fleet.phase import ControlStep, Phase
from gcs.fleet.plan import FlightPlan
from gcs.fleet.separation import SeparationWatch
from gcs.frames import (
    command_enu_to_mavlink,
    enu_to_ned,
    frd_to_flu,
    ned_to_enu,
    state_ned_to_enu,
)
from gcs.mission.schema import Mission
from gcs.network.neighbours import Estimates, NeighbourTable
from gcs.network.payload import GammaMessage

__all__ = ["FleetTick", "TickIn", "TickOut", "standing_odometry"]

_COORDINATED = int(Phase.COORDINATED)  # an int: numpy compares an IntEnum member slowly


@dataclass(frozen=True)
class TickIn:
    t: float
    """Mission time, s (0 = start of the coordinated phase)."""
    odometry_ned: Array
    """(N, 13): position NED, velocity NED, quaternion NED->FRD, body rates FRD, per vehicle."""
    landed: BoolArray
    armed: BoolArray
    gamma: list[tuple[int, GammaMessage]]
    """Messages delivered now: (row of the hosted receiver, message)."""
    odometry_age_s: Array | None = None
    """(N,) how long ago each ODOMETRY arrived, s: the state is carried forward by it to t
    (gcs.control.predict); None: the samples are of this instant (gcs sim, tests)."""
    truth_ned: Array | None = None
    """(N, 6): the vehicles' simulated truth, position and velocity NED in their local frames
    (NaN rows: none heard), for the figures against the truth; None: no truth."""
    truth_age_s: Array | None = None
    """(N,) how old each truth is: carried forward by its velocity, as ODOMETRY is."""


@dataclass(frozen=True)
class TickOut:
    step: ControlStep
    x: Array
    v: Array
    R: Array
    """(N, 3, 3) attitudes, body FLU in ENU."""
    estimates: Estimates
    rates_frd: Array
    """(N, 3) body rates for SET_ATTITUDE_TARGET, rad/s."""
    thrust: Array
    """(N,) normalized thrust for SET_ATTITUDE_TARGET."""
    command: BoolArray
    """Vehicles that get (rates_frd, thrust)."""
    idle: BoolArray
    """Vehicles that landed and are still armed: zero thrust, and a disarm."""
    gamma_out: list[GammaMessage]
    separation: list[str]
    received: int
    """Messages of ``TickIn.gamma`` stored (newer than what the receiver had)."""
    replayed: int
    """Messages of another vehicle not newer than what the receiver had (replays)."""
    gamma_rows: list[int]
    """The row of each message of ``gamma_out`` (its sender's)."""
    received_by_row: list[int]
    """``received`` by the row of the receiver."""
    x_true: Array | None = None
    """(N, 3) the true positions, ENU m, at the instant x is of (None: no truth)."""


class FleetTick:
    def __init__(
        self,
        m: Mission,
        plan: FlightPlan,
        local: list[str],
        origin_ned: Array,
        runs: int = 1,
        truth_origin_ned: Array | None = None,
    ) -> None:
        """The vehicles ``local`` of the mission ``m``, flown by ``plan``; with ``runs`` > 1,
        that many runs of them laid end to end (``plan`` stacked: gcs.fleet.plan.stack_plans),
        each hearing only its own run's gamma and watched for separation on its own."""
        c = m.coordination
        names = [v.name for v in m.vehicles]
        self.local = list(local) * runs
        self.col = [names.index(n) for n in self.local]
        self.plan = plan
        self.ctrl = FleetController(plan)
        self.table = NeighbourTable(names, c.extrapolate, c.stale_after_s, self.local)
        self.watch = SeparationWatch(
            self.local,
            m.mission.min_separation_m,
            hold_m=m.mission.hold_separation_m,
            groups=runs,
        )
        self.origin_ned = origin_ned
        self.truth_origin_ned = origin_ned if truth_origin_ned is None else truth_origin_ned
        """The truths' frame offsets (TickIn.truth_ned): the estimates' unless told."""
        self.gamma_every = max(1, round(m.mission.control_rate_hz / c.gamma_rate_hz))
        self._seq = 0
        self._slot = -1
        """gamma is shared once per gamma_every ticks, also across skipped ones."""

    def lose(self, row: int) -> None:
        self.ctrl.mark_lost(row)
        self.table.forget(self.col[row])

    def hold(self, row: int) -> None:
        self.ctrl.mark_held(row)
        self.table.forget(self.col[row])

    def __call__(self, k: int, inp: TickIn) -> TickOut:
        """Tick k of the control grid (k counts periods from the take-off)."""
        t = inp.t
        replayed = 0
        by_row = [0] * len(self.local)
        for row, msg in inp.gamma:
            if self.table.receive(row, msg, t):
                by_row[row] += 1
            elif msg.sender != self.local[row]:
                replayed += 1
        odo = inp.odometry_ned
        x, v, R = state_ned_to_enu(odo[:, 0:3] + self.origin_ned, odo[:, 3:6], odo[:, 6:10])
        if inp.odometry_age_s is not None:
            x, R = predict_state(x, v, R, frd_to_flu(odo[:, 10:13]), inp.odometry_age_s)
        x_true = None if inp.truth_ned is None else self._truth(inp.truth_ned, inp.truth_age_s)
        est = self.table.estimates(t)
        ctrl = self.ctrl
        step = ctrl.step(t, x, v, R, inp.landed, est)
        lines = self.watch.update(t, x) if (step.phase == _COORDINATED).any() else []
        pf = step.out.pf
        rates, thrust = command_enu_to_mavlink(
            pf.f, pf.omega_c, self.plan.mass, self.plan.hover_throttle
        )
        command = ctrl.active & step.armed
        idle = ctrl.active & ~step.armed & inp.armed
        gamma_out, rows = [], []
        if k // self.gamma_every != self._slot and t >= 0.0:
            self._slot = k // self.gamma_every
            # sequence numbers follow mission time (ms), so a restarted shard goes on where it
            # was instead of being taken for a replay
            self._seq = max(self._seq + 1, int((t + 1000.0) * 1000.0))
            rows = np.flatnonzero(ctrl.active).tolist()
            gamma_out = [
                GammaMessage(self.local[i], self._seq, t, float(step.gamma[i]), g_dot)
                for i, g_dot in zip(rows, step.gamma_dot[rows].tolist(), strict=True)
            ]
        return TickOut(
            step,
            x,
            v,
            R,
            est,
            rates,
            thrust,
            command,
            idle,
            gamma_out,
            lines,
            sum(by_row),
            replayed,
            rows,
            by_row,
            x_true,
        )

    def _truth(self, truth_ned: Array, age_s: Array | None) -> Array:
        x_true = ned_to_enu(truth_ned[:, 0:3] + self.truth_origin_ned)
        if age_s is not None:
            x_true = x_true + ned_to_enu(truth_ned[:, 3:6]) * age_s[:, None]
        return x_true


def standing_odometry(m: Mission) -> Array:
    """``TickIn.odometry_ned`` of vehicles standing still where the mission puts them, facing
    north (identity attitude NED -> FRD): the tick driven without vehicles (tests, gcs bench)."""
    pos = enu_to_ned(np.array([v.initial_position_m for v in m.vehicles], dtype=float))
    n = len(pos)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return np.hstack([pos, np.zeros((n, 3)), q, np.zeros((n, 3))])
