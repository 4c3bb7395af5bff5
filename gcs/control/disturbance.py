"""A steady force estimate d_hat for the path-following law (not in the paper), batched.

Eq 27 has no integral action: a steady force d on the vehicle (wind, the linear drag of PX4's
SIH model, a hover throttle that is not what MPC_THR_HOVER says) leaves a steady error
e_x ~ d / k_x, and eq 29 reads that error as "this vehicle is behind": alpha_bar stays > 0
and the whole fleet waits for it. With an estimate d_hat the thrust vector of eq 7 becomes

    A = k_x e_x + k_v e_v + m g e3 + m a_r - d_hat

for the translational dynamics m v_dot = f b3 - m g e3 + d (eq 1 plus the force). Two ways to
get d_hat, each a documented option (``gains.disturbance``):

* ``observer``: a first-order momentum observer on eq 1 with the drag the law knows of,
      p_hat_dot = f b3 - m g e3 - c v + d_hat,   d_hat = L (m v - p_hat),   L = 1 / tau,
  i.e. d_hat is (m v_dot - f b3 + m g e3 + c v) low-passed with time constant tau, without
  differentiating the velocity. For a constant d the estimation error obeys
  d~_dot = -L d~: it decays exponentially and feeds the PF error dynamics (eq 22) as a
  vanishing input, so the PF errors still converge (a cascade of exponentially stable
  systems; Lemma 1's rate becomes min(lambda, L)). With the autopilot's tracking bounds of
  eqs 15-18 the thrust error delta_f enters d_hat as well, so Lemma 2's bounds hold with
  delta_f measured against the observer's bandwidth rather than zero. A force that changes
  faster than 1/tau is followed with a lag.
* ``integral``: d_hat = -k_i integral(e_x) dt, a PID on position. For the linearized
  translational loop m s^3 + k_v s^2 + k_x s + k_i, Routh asks k_v k_x > m k_i (27 N/(m s)
  for the defaults); it removes a steady e_x whatever its source, including a position
  estimate that drifts against the velocity estimate, which the observer does not see.
  Conditional integration: e_x is integrated only while |e_x| <= 2 d_max / k_x, twice the
  steady error the largest force within the bound leaves (the way to it overshoots); a larger
  error is a transient (vehicle A's initial 2 m), which integrated winds the estimate up to
  its bound: on ``square_swap_wind.toml`` A then overshot to 0.55 m after t = 3 s, against
  0.30 m with the window (docs/results.md, "Steady wind").

Both are bounded, |d_hat| <= d_max (anti-windup: the observer's p_hat and the integral are
held consistent with the bound), run only while the vehicle flies its references (they are
reset on the ground, where the ground's reaction would be read as a force) and are frozen
during the touchdown (:mod:`gcs.fleet.controller`). Their effect on eq 29 is the point: once
e_x no longer carries the bias, alpha_bar no longer reads it as lag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from gcs.control.path_following import E3, GRAVITY
from gcs.control.so3 import Array, BoolArray, row_norm

__all__ = ["DisturbanceKind", "DisturbanceParams", "DisturbanceState", "disturbance_step"]

DisturbanceKind = Literal["none", "observer", "integral"]


@dataclass(frozen=True)
class DisturbanceParams:
    kind: DisturbanceKind = "none"
    tau_s: float = 0.5
    """Observer time constant 1/L, s."""
    k_i: float = 3.0
    """Integral gain, N/(m s)."""
    max_n: float = 3.0
    """Bound on |d_hat|, N."""
    window_m: float | Array = np.inf
    """integral: e_x is integrated only while |e_x| <= this, m (conditional integration);
    per vehicle (N,) in a batch of runs with different k_x."""


@dataclass(frozen=True)
class DisturbanceState:
    """Per vehicle: d_hat (N, 3) in ENU newtons and the estimator's own state (N, 3): the
    observer's momentum p_hat (kg m/s) or the integral of e_x (m s)."""

    d_hat: Array
    inner: Array

    @staticmethod
    def zeros(n: int) -> DisturbanceState:
        return DisturbanceState(np.zeros((n, 3)), np.zeros((n, 3)))


def _bounded(d: Array, max_n: float) -> tuple[Array, Array]:
    """d scaled into the ball |d| <= max_n, and the factor used (1 where inside)."""
    norm = row_norm(d)
    k = np.where(norm > max_n, max_n / np.maximum(norm, 1e-12), 1.0)
    return d * k[:, None], k


def disturbance_step(
    s: DisturbanceState,
    p: DisturbanceParams,
    dt: float,
    active: BoolArray,
    frozen: BoolArray,
    mass: Array,
    v: Array,
    e_x: Array,
    f_prev: Array,
    b3_prev: Array,
    drag: Array | None = None,
    resync: bool = False,
) -> DisturbanceState:
    """Advance the estimate over dt (ENU). ``active``: flying its references (estimate runs);
    ``frozen``: keep the estimate as it is; elsewhere (on the ground) it is reset.

    ``f_prev`` and ``b3_prev`` are the thrust commanded over the interval (eq 27, N) and the
    body z axis it acted along; ``v`` the velocity now; ``e_x`` the position error now;
    ``drag`` the linear drag coefficient the law feeds forward (N per m/s), so that the
    observer estimates what is left beside it. ``resync``: the interval is not known (the
    ground loop stalled for longer than it integrates over; the vehicle flew on with older
    commands meanwhile): the observer keeps d_hat and takes the momentum it sees now, instead
    of reading the unknown interval's momentum change as a force.
    """
    m = mass[:, None]
    if p.kind == "observer":
        L = 1.0 / p.tau_s
        known = f_prev[:, None] * b3_prev - m * GRAVITY * E3
        if drag is not None:
            known = known - drag[:, None] * v
        if resync:
            d_new = s.d_hat
        else:
            p_hat = s.inner + dt * (known + s.d_hat)
            d_new, _ = _bounded(L * (m * v - p_hat), p.max_n)
        inner_new = m * v - d_new / L  # consistent with the bound (anti-windup)
    elif p.kind == "integral":
        near = row_norm(e_x) <= p.window_m
        xi = s.inner + dt * np.where(near[:, None], e_x, 0.0)
        d_new, k = _bounded(-p.k_i * xi, p.max_n)
        inner_new = xi * k[:, None]
    else:
        return s
    run = active & ~frozen
    reset = ~active & ~frozen
    if p.kind == "observer":
        fresh = m * v  # an observer starts from the momentum it sees, with d_hat = 0
    else:
        fresh = np.zeros_like(v)
    d_hat = np.where(run[:, None], d_new, np.where(reset[:, None], 0.0, s.d_hat))
    inner = np.where(run[:, None], inner_new, np.where(reset[:, None], fresh, s.inner))
    return DisturbanceState(d_hat, inner)
