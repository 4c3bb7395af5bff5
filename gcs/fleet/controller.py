"""The batched fleet controller: phases, virtual times and one TCPF step for every vehicle.

No I/O and no clock of its own: the caller passes mission time t, the vehicles' states (ENU,
from :func:`gcs.frames.state_ned_to_enu`) and the neighbour estimates, and gets the commands
(ENU / FLU) and a record for the log. ``gcs sim`` and ``gcs run`` call exactly this.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.control.coordination import (
    delay_scale,
    filter_alpha,
    information_age,
    integrate_gamma,
    laplacian_term,
)
from gcs.control.disturbance import DisturbanceState, disturbance_step
from gcs.control.estimate import VelocityBlend, blend_velocity
from gcs.control.heading import heading_of, heading_turn
from gcs.control.path_following import GRAVITY
from gcs.control.paths import PathDerivatives, PathSet, timing_law
from gcs.control.so3 import Array
from gcs.control.tcpf import TCPFOutput, tcpf_step
from gcs.fleet.phase import ControlStep, Phase
from gcs.fleet.plan import FlightPlan
from gcs.fleet.touchdown import Touchdown
from gcs.network.neighbours import Estimates

__all__ = ["FleetController"]


_TAKEOFF, _COORDINATED, _HOLD, _LAND, _DONE, _LOST, _HELD, _TOUCHDOWN = (int(p) for p in Phase)
AGE_FILTER_S = 1.0
"""Time constant of the low-pass on the information age, s (delay scaling)."""
MAX_STEP_S = 1.0
"""The longest interval a step integrates over (gamma, the filters), s. After a stall of the
ground loop (up to COM_OF_LOSS_T, beyond which the autopilot's failsafe flies), the vehicle is
where its last commands took it meanwhile, and gamma goes on from where the elapsed time puts
it. With a cap of 0.1 s, one 300 ms stall left the references behind the vehicles (0.19 m),
eq 29 raced to catch up with gamma_ddot at its bound and the fleet arrived 2 s early; over the
elapsed time: 0.05 m and on time (gcs bench run). Longer stalls count as this long."""
STALL_S = 0.1
"""An interval longer than this is a stall: the force observer re-syncs instead of reading the
unknown interval's momentum change as a force, s."""


def _select(masks: list[tuple[NDArray[np.bool_], PathDerivatives]], n: int) -> PathDerivatives:
    """Row-wise choice among references; the last mask that holds wins."""
    if len(masks) == 1 or masks[-1][0].all():
        return masks[-1][1]
    parts = {k: np.zeros((n, 3)) for k in ("x_d", "x_d1", "x_d2", "x_d3")}
    for mask, ref in masks:
        for k in parts:
            parts[k] = np.where(mask[:, None], getattr(ref, k), parts[k])
    return PathDerivatives(**parts)


class FleetController:
    """Holds gamma_i, gamma_dot_i and the phase of every vehicle of one plan.

    A plan of ``params.runs`` > 1 (:func:`gcs.fleet.plan.stack_plans`) holds that many fleets of
    one mission laid end to end: each has its own phases, end of coordination and landing, and
    each vehicle's numbers are those it would have in a plan of its fleet alone.
    """

    def __init__(self, plan: FlightPlan) -> None:
        self.plan = plan
        n = len(plan.names)
        self.n = n
        self.runs = plan.params.runs
        self._per_run = n // self.runs
        self.gamma = np.zeros(n)
        self.gamma_dot = np.ones(n)
        self.phase = np.full(n, int(Phase.TAKEOFF), dtype=np.int64)
        self.active = np.ones(n, dtype=bool)
        """False for vehicles declared lost: they leave the graph and get no commands."""
        self.coordination_end_s = np.full(self.runs, np.nan)
        """Per fleet: the mission time at which every gamma reached duration_s (NaN: not yet)."""
        self.land_start_s = np.full(self.runs, np.nan)
        """Per fleet: the mission time its landing began (NaN: not yet)."""
        self._land: PathSet = plan.land_paths(plan.paths.end_points())
        self._t_prev: float | None = None
        self._g_ddot = np.zeros(n)
        self._alpha_f = np.zeros(n)
        self._alpha_bar = np.zeros(n)
        self._clock = plan.mission.coordination.mode == "clock"
        self.arrival_s = np.full(n, np.nan)
        self.tau_info = np.zeros(n)
        """Filtered age of each agent's information on its neighbours, s (delay scaling)."""
        self.disturbance = DisturbanceState.zeros(n)
        """The steady force estimate d_hat of each vehicle (ENU, N) and its estimator state."""
        self.hover_throttle_estimate = np.full(n, np.nan)
        """The hover throttle implied by d_hat at t = 0 (after the settle hover), 0..1."""
        self.touchdown = Touchdown(n, plan.land_s)
        """The end of each vehicle's landing (its phase TOUCHDOWN, then DONE)."""
        self._psi_0: Array | None = None
        self._f_prev = np.zeros(n)
        self._b3_prev = np.tile(np.array([0.0, 0.0, 1.0]), (n, 1))
        self._timing = timing_law(plan.mission.mission.timing)
        self._hover_estimated = False
        self._blend = VelocityBlend.start(n)

    @property
    def duration_s(self) -> float:
        return self.plan.paths.duration_s

    def _track_age(self, tau: Array, t: float, t_prev: float | None) -> None:
        """tau_i for the delay scaling: the mean age, low-passed over AGE_FILTER_S, so that
        the gains follow the network's delay and not the sawtooth between two messages."""
        dt = 0.0 if t_prev is None else max(t - t_prev, 0.0)
        self.tau_info = self.tau_info + (1.0 - np.exp(-dt / AGE_FILTER_S)) * (tau - self.tau_info)

    # ------------------------------------------------------------ heading
    def _heading(self, t: float, R: Array) -> tuple[Array, Array]:
        """psi_d and its rate: from the heading each vehicle had at the first step to the
        mission's, turned over the second half of the climb and the settle hover
        (:func:`gcs.control.heading.heading_turn`); the mission's heading from t = 0 on."""
        plan = self.plan
        if self._psi_0 is None:
            self._psi_0 = heading_of(R)
        t_a = -plan.pre_s + 0.5 * plan.takeoff_s
        return heading_turn(self._psi_0, plan.params.psi_d, t, t_a, 0.0, self._timing)

    # ------------------------------------------------------- disturbance
    def _update_disturbance(
        self, t: float, dt: float, v: Array, e_x: Array, stalled: bool
    ) -> DisturbanceState:
        """Advance d_hat: it runs from the settle hover before t = 0 until the touchdown (where
        it is frozen), and is reset on the ground and for vehicles out of the fleet."""
        plan = self.plan
        ph = self.phase
        flying_refs = (ph == _COORDINATED) | (ph == _HOLD) | (ph == _LAND)
        settled = (ph == _TAKEOFF) & (t >= -plan.mission.mission.settle_s)
        active = self.active & (flying_refs | settled)
        frozen = self.active & (ph == _TOUCHDOWN)
        self.disturbance = disturbance_step(
            self.disturbance,
            plan.disturbance,
            dt,
            active,
            frozen,
            plan.mass,
            v,
            e_x,
            self._f_prev,
            self._b3_prev,
            plan.params.drag,
            resync=stalled,
        )
        if t >= 0.0 and not self._hover_estimated:
            self._hover_estimated = True
            # the vertical force estimate after the settle hover, read as a thrust scale:
            # u = f thr/(m g) held the weight with f = m g - d_z, so thr_true = thr (1 - d_z/(m g))
            d_z = self.disturbance.d_hat[:, 2]
            ok = plan.disturbance.kind != "none"
            est = plan.hover_throttle * (1.0 - d_z / (plan.mass * GRAVITY))
            self.hover_throttle_estimate = np.where(ok, est, np.nan)
        return self.disturbance

    def _d_hat_rate(self, e_x: Array) -> Array | None:
        """d(d_hat)/dt where it is known exactly: -k_i e_x for the integral (while it runs)."""
        p = self.plan.disturbance
        if p.kind != "integral":
            return None
        running = np.linalg.norm(self.disturbance.d_hat, axis=1) < p.max_n
        return np.where(running[:, None], -p.k_i * e_x, 0.0)

    # --------------------------------------------------------- touchdown
    def _advance_touchdown(self, t: float, x: Array, v: Array, landed: NDArray[np.bool_]) -> None:
        def z_ref() -> tuple[Array, Array]:
            tau = self._land_time(t)
            return tau, self._land.evaluate(tau).x_d[:, 2]

        self.touchdown.advance(t, self.phase, self.active, x, v, landed, z_ref, self._f_prev)

    def _of_run(self, per_run: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """A per-fleet mask (runs,) as a per-vehicle one (N,)."""
        return np.repeat(per_run, self._per_run)

    def _by_run(self, per_vehicle: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """A per-vehicle mask (N,) as (runs, vehicles of a fleet)."""
        return per_vehicle.reshape(self.runs, self._per_run)

    def _land_time(self, t: float) -> Array:
        """Each vehicle's time on its landing line (0 before its fleet's landing began)."""
        start = np.repeat(self.land_start_s, self._per_run)
        return np.where(np.isnan(start), 0.0, t - start)

    def mark_lost(self, i: int) -> None:
        self.active[i] = False
        self.phase[i] = Phase.LOST

    def mark_held(self, i: int) -> None:
        self.active[i] = False
        self.phase[i] = Phase.HELD

    def _advance_phases(self, t: float) -> None:
        sec = self.plan.mission.mission
        act = self.active
        live = act & (self.phase != _DONE)
        if t >= 0.0:
            self.phase[live & (self.phase == _TAKEOFF)] = _COORDINATED
            # per fleet: the coordination ends once every active gamma reached duration_s
            reached = self._by_run((self.gamma >= self.duration_s) | ~act).all(axis=1)
            ends = np.isnan(self.coordination_end_s) & reached & self._by_run(act).any(axis=1)
            if ends.any():
                self.coordination_end_s[ends] = t
                self.phase[self._of_run(ends) & act & (self.phase == _COORDINATED)] = _HOLD
        if sec.end == "land":
            lands = np.isnan(self.land_start_s) & (t >= self.coordination_end_s + sec.hold_s)
            if lands.any():
                self.land_start_s[lands] = t
                self.phase[self._of_run(lands) & act & (self.phase == _HOLD)] = _LAND

    @property
    def finished_runs(self) -> NDArray[np.bool_]:
        """Per fleet: all its live vehicles are done (landed), or its hover hold is over."""
        sec = self.plan.mission.mission
        act = self._by_run(self.active)
        over: NDArray[np.bool_]
        if sec.end == "hover":
            t_last = -np.inf if self._t_prev is None else self._t_prev
            over = t_last >= self.coordination_end_s + sec.hold_s
        else:
            over = np.all(self._by_run((self.phase == _DONE) | ~self.active), axis=1)
        return np.asarray(~act.any(axis=1) | over)

    @property
    def finished(self) -> bool:
        """Every fleet of the plan is finished (:attr:`finished_runs`)."""
        return bool(self.finished_runs.all())

    def _advance_gamma(self, t: float, t_prev: float | None, dt_step: float) -> None:
        """Virtual time: a clock before t = 0 and for the clock baseline; eq 29 integrated
        over the elapsed interval with the gamma_ddot of the previous step otherwise."""
        n, tc = self.n, self.plan.params.tc
        if self._clock or t < 0.0 or t_prev is None or t_prev < 0.0:
            self.gamma = np.full(n, max(t, 0.0))
            self.gamma_dot = np.ones(n)
            return
        moving = self.phase <= _HOLD
        g, gd = integrate_gamma(self.gamma, self.gamma_dot, self._g_ddot, dt_step, tc)
        self.gamma = np.where(moving, g, self.gamma)
        self.gamma_dot = np.where(moving, gd, self.gamma_dot)
        self._alpha_f = filter_alpha(self._alpha_f, self._alpha_bar, dt_step, tc.alpha_filter_s)

    def _references(self, t: float) -> PathDerivatives:
        """Each vehicle's reference of its phase: its path at gamma (coordinated, hold), the
        take-off line on the clock, the landing line from where it began."""
        plan, ph, n = self.plan, self.phase, self.n
        refs = [(ph <= _HOLD, plan.paths.evaluate(self.gamma))]
        if (ph == _TAKEOFF).any():
            tau = np.full(n, t + plan.pre_s)
            refs.append((ph == _TAKEOFF, plan.takeoff.evaluate(tau)))
        landing = (ph >= _LAND) & self._of_run(~np.isnan(self.land_start_s))
        if landing.any():
            refs.append((landing, self._land.evaluate(self._land_time(t))))
        return _select(refs, n)

    def step(
        self,
        t: float,
        x: Array,
        v: Array,
        R: Array,
        landed: NDArray[np.bool_],
        est: Estimates,
    ) -> ControlStep:
        """One control step at mission time t for every vehicle (states in ENU / FLU)."""
        t_prev = self._t_prev
        self._t_prev = t
        dt_step = 0.0 if t_prev is None else min(max(t - t_prev, 0.0), MAX_STEP_S)
        stalled = t_prev is not None and t - t_prev > STALL_S
        v, self._blend = blend_velocity(
            self._blend, x, v, dt_step, self.plan.mission.gains.velocity_blend_s
        )
        self._advance_gamma(t, t_prev, dt_step)
        self._advance_phases(t)
        self._advance_touchdown(t, x, v, landed)
        ph = self.phase
        coordinated = (ph == _COORDINATED) & self.active & (not self._clock)
        ref = self._references(t)
        linked, L_gamma, L_gamma_dot, scale = self._consensus_terms(coordinated, est, t, t_prev)
        e_x = ref.x_d - x
        dist = self._update_disturbance(t, dt_step, v, e_x, stalled)
        heading = self._heading(t, R)
        consensus = (L_gamma, L_gamma_dot, scale)
        forces = (dist.d_hat, self._d_hat_rate(e_x))
        out = self._law(t, x, v, R, ref, coordinated, consensus, forces, heading)
        out = self.touchdown.commands(t, self.phase, out)
        self._f_prev = out.pf.f
        self._b3_prev = R[:, :, 2]
        self._g_ddot = out.gamma_ddot
        self._alpha_bar = np.where(coordinated, out.alpha_bar, 0.0)
        return ControlStep(
            t=t,
            phase=self.phase.copy(),
            gamma=self.gamma.copy(),
            gamma_dot=self.gamma_dot.copy(),
            x_d=ref.x_d,
            out=out,
            linked=linked,
            L_gamma=L_gamma,
            armed=self.active & (self.phase != _DONE),
            d_hat=dist.d_hat,
            psi_d=heading[0],
        )

    def _law(
        self,
        t: float,
        x: Array,
        v: Array,
        R: Array,
        ref: PathDerivatives,
        coordinated: NDArray[np.bool_],
        consensus: tuple[Array, Array, Array],
        forces: tuple[Array, Array | None],
        heading: tuple[Array, Array],
    ) -> TCPFOutput:
        """Eqs 27-29 for every vehicle in its phase (``consensus``: (L gamma)_i,
        (L gamma_dot)_i and the delay factor s_i; ``forces``: the force estimate d_hat and its
        rate where it is known): the TC law keeps gamma_dot = 1 outside the coordinated phase;
        the keep-apart barrier acts in the coordinated phase and the hold, against every
        vehicle but the lost."""
        ph = self.phase
        L_gamma, L_gamma_dot, scale = consensus
        d_hat, d_hat_dot = forces
        gamma_dot_used = np.where(coordinated | (ph <= _HOLD), self.gamma_dot, 1.0)
        return tcpf_step(
            ref,
            self.plan.params,
            x,
            v,
            R,
            gamma_dot_used,
            L_gamma,
            L_gamma_dot,
            coordinated,
            self._alpha_f,
            scale,
            d_hat=d_hat,
            d_hat_dot=d_hat_dot,
            heading=heading,
            schedule_error=self.gamma - t,
            keep_apart_of=(self.active & ((ph == _COORDINATED) | (ph == _HOLD)), ph != _LOST),
        )

    def _consensus_terms(
        self, coordinated: NDArray[np.bool_], est: Estimates, t: float, t_prev: float | None
    ) -> tuple[NDArray[np.bool_], Array, Array, Array]:
        """What each agent knows of the others, restricted to live coordinated vehicles; the
        Laplacian terms (L gamma)_i and (L gamma_dot)_i of eq 29 from it; and the delay
        factor s_i of the information's age."""
        linked = est.linked & (self.active & coordinated)[:, None]
        L_gamma = laplacian_term(self.gamma, est.gamma_hat, linked)
        L_gamma_dot = laplacian_term(self.gamma_dot, est.gamma_dot_hat, linked)
        self._track_age(information_age(est.age, linked), t, t_prev)
        return linked, L_gamma, L_gamma_dot, delay_scale(self.tau_info, self.plan.params.tc)
