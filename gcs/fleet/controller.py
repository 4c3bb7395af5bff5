"""The batched fleet controller: phases, virtual times and one TCPF step for every vehicle.

No I/O and no clock of its own: the caller passes mission time t, the vehicles' states (ENU,
from :func:`gcs.frames.state_ned_to_enu`) and the neighbour estimates, and gets the commands
(ENU / FLU) and a record for the log. ``gcs sim`` and ``gcs run`` call exactly this.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from gcs.control.coordination import (
    delay_scale,
    filter_alpha,
    information_age,
    integrate_gamma,
    laplacian_term,
)
from gcs.control.paths import PathDerivatives, PathSet
from gcs.control.so3 import Array
from gcs.control.tcpf import TCPFOutput, tcpf_step
from gcs.fleet.plan import FlightPlan
from gcs.network.neighbours import Estimates

__all__ = ["Phase", "FleetController", "ControlStep"]


class Phase(IntEnum):
    TAKEOFF = 0
    COORDINATED = 1
    HOLD = 2
    LAND = 3
    DONE = 4
    LOST = 5
    """Stopped answering: out of the graph, no commands."""
    HELD = 6
    """Came back (restarted, or answering again after a loss): reported, kept out of the graph
    and given no commands; never taken back into the coordinated phase silently."""


@dataclass(frozen=True)
class ControlStep:
    t: float
    phase: NDArray[np.int64]
    gamma: Array
    gamma_dot: Array
    x_d: Array
    out: TCPFOutput
    linked: NDArray[np.bool_]
    """(N, N) neighbours used in eq 29 at this step."""
    L_gamma: Array
    armed: NDArray[np.bool_]
    """False once a vehicle has landed and is to be disarmed."""


_TAKEOFF, _COORDINATED, _HOLD, _LAND, _DONE, _LOST, _HELD = (int(p) for p in Phase)
AGE_FILTER_S = 1.0
"""Time constant of the low-pass on the information age, s (delay scaling)."""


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
    """Holds gamma_i, gamma_dot_i and the phase of every vehicle of one plan."""

    def __init__(self, plan: FlightPlan) -> None:
        self.plan = plan
        n = len(plan.names)
        self.n = n
        self.gamma = np.zeros(n)
        self.gamma_dot = np.ones(n)
        self.phase = np.full(n, int(Phase.TAKEOFF), dtype=np.int64)
        self.active = np.ones(n, dtype=bool)
        """False for vehicles declared lost: they leave the graph and get no commands."""
        self.coordination_end_s: float | None = None
        self.land_start_s: float | None = None
        self._land: PathSet | None = None
        self._t_prev: float | None = None
        self._g_ddot = np.zeros(n)
        self._alpha_f = np.zeros(n)
        self._alpha_bar = np.zeros(n)
        self._clock = plan.mission.coordination.mode == "clock"
        self.arrival_s = np.full(n, np.nan)
        self.tau_info = np.zeros(n)
        """Filtered age of each agent's information on its neighbours, s (delay scaling)."""

    @property
    def duration_s(self) -> float:
        return self.plan.paths.duration_s

    def _track_age(self, tau: Array, t: float, t_prev: float | None) -> None:
        """tau_i for the delay scaling: the mean age, low-passed over AGE_FILTER_S, so that
        the gains follow the network's delay and not the sawtooth between two messages."""
        dt = 0.0 if t_prev is None else max(t - t_prev, 0.0)
        self.tau_info = self.tau_info + (1.0 - np.exp(-dt / AGE_FILTER_S)) * (tau - self.tau_info)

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
        if self.coordination_end_s is None and t >= 0.0:
            if np.all(self.gamma[act] >= self.duration_s) and act.any():
                self.coordination_end_s = t
                self.phase[act & (self.phase == _COORDINATED)] = _HOLD
        if self.coordination_end_s is not None and self.land_start_s is None:
            if t >= self.coordination_end_s + sec.hold_s and sec.end == "land":
                self.land_start_s = t
                self._land = self.plan.land_paths(self.plan.paths.end_points())
                self.phase[act & (self.phase == _HOLD)] = _LAND

    @property
    def finished(self) -> bool:
        """All live vehicles are done (landed), or the hover hold is over."""
        sec = self.plan.mission.mission
        act = self.active
        if not act.any():
            return True
        if sec.end == "hover":
            return (
                self.coordination_end_s is not None
                and self._t_prev is not None
                and (self._t_prev >= self.coordination_end_s + sec.hold_s)
            )
        return bool(np.all(self.phase[act] == _DONE))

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
        plan = self.plan
        n = self.n
        t_prev = self._t_prev
        self._t_prev = t
        # virtual time: a clock before t = 0 and for the clock baseline; eq 29 integrated
        # over the elapsed interval with the gamma_ddot of the previous step otherwise
        if self._clock or t < 0.0 or t_prev is None or t_prev < 0.0:
            self.gamma = np.full(n, max(t, 0.0))
            self.gamma_dot = np.ones(n)
        else:
            dt = min(max(t - t_prev, 0.0), 0.1)
            moving = self.phase <= _HOLD
            g, gd = integrate_gamma(self.gamma, self.gamma_dot, self._g_ddot, dt, plan.params.tc)
            self.gamma = np.where(moving, g, self.gamma)
            self.gamma_dot = np.where(moving, gd, self.gamma_dot)
            tau_f = plan.params.tc.alpha_filter_s
            self._alpha_f = filter_alpha(self._alpha_f, self._alpha_bar, dt, tau_f)
        self._advance_phases(t)
        ph = self.phase
        # landing detected: done, disarm
        self.phase[(ph == _LAND) & landed & (t - (self.land_start_s or t) > 0.5)] = _DONE
        coordinated = (ph == _COORDINATED) & self.active & (not self._clock)
        # references per phase
        refs = [(ph <= _HOLD, plan.paths.evaluate(self.gamma))]
        if np.any(ph == _TAKEOFF):
            tau = np.full(n, t + plan.pre_s)
            refs.append((ph == _TAKEOFF, plan.takeoff.evaluate(tau)))
        if np.any(ph >= _LAND) and self._land is not None:
            tau = np.full(n, t - (self.land_start_s or t))
            refs.append((ph >= _LAND, self._land.evaluate(tau)))
        ref = _select(refs, n)
        # what each agent knows of the others, restricted to live vehicles
        linked = est.linked & (self.active & coordinated)[:, None]
        L_gamma = laplacian_term(self.gamma, est.gamma_hat, linked)
        L_gamma_dot = laplacian_term(self.gamma_dot, est.gamma_dot_hat, linked)
        self._track_age(information_age(est.age, linked), t, t_prev)
        scale = delay_scale(self.tau_info, plan.params.tc)
        # the TC law keeps gamma_dot = 1 outside the coordinated phase
        gamma_dot_used = np.where(coordinated | (ph <= _HOLD), self.gamma_dot, 1.0)
        out = tcpf_step(
            ref,
            plan.params,
            x,
            v,
            R,
            gamma_dot_used,
            L_gamma,
            L_gamma_dot,
            coordinated,
            self._alpha_f,
            scale,
        )
        armed = self.active & (self.phase != _DONE)
        step = ControlStep(
            t=t,
            phase=self.phase.copy(),
            gamma=self.gamma.copy(),
            gamma_dot=self.gamma_dot.copy(),
            x_d=ref.x_d,
            out=out,
            linked=linked,
            L_gamma=L_gamma,
            armed=armed,
        )
        self._g_ddot = out.gamma_ddot
        self._alpha_bar = np.where(coordinated, out.alpha_bar, 0.0)
        return step
