"""Quantities of the paper's analysis, computed for a given mission (``gcs check``).

* persistency of excitation (eq 19): mu(T) = min over windows [t, t+T] of the smallest eigenvalue
  of the integral of L_bar = Q L Q^T, with Q (n-1 x n) orthonormal rows orthogonal to 1;
* the rate bound lambda_TC < mu / (T (1 + n^2 T)^2) (eq 33);
* path bounds b1,i = max |x_d'|, b2,i = max |x_d''| (eqs 5, 6) and the thrust that the path
  needs, |m g e3 + m x_d''| < f_max (eq 9);
* the attitude domain Psi(R~(0)) < 1 (eq 34) for a vehicle hovering level at its take-off point;
* the closest approach of two paths at equal gamma;
* when a fleet that waited for a vehicle held back arrives, under the relative or the on-time
  schedule (:func:`schedule_prediction`);
* how fast the consensus of eq 29 settles on the mission's graph (:func:`consensus_settling`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.control.coordination import (
    TCParams,
    bound_gamma_ddot,
    gamma_ddot,
    integrate_gamma,
    laplacian,
)
from gcs.control.path_following import GRAVITY, desired_frame
from gcs.control.paths import PathSet
from gcs.control.so3 import Array, psi, rotation_z

__all__ = [
    "consensus_basis",
    "PEResult",
    "persistency_of_excitation",
    "lambda_tc_bound",
    "PathBounds",
    "path_bounds",
    "closest_approach",
    "initial_attitude_psi",
    "SchedulePrediction",
    "schedule_prediction",
    "ConsensusSettling",
    "consensus_settling",
]


def consensus_basis(n: int) -> Array:
    """Q in R^{(n-1) x n} with Q 1 = 0 and Q Q^T = I (an orthonormal complement of 1)."""
    M = np.eye(n) - np.full((n, n), 1.0 / n)
    u, _, _ = np.linalg.svd(M)
    return u[:, : n - 1].T


@dataclass(frozen=True)
class PEResult:
    T_s: float
    mu: float
    """min over windows of lambda_min(integral of L_bar over the window)."""
    worst_window_start_s: float
    lambda_tc_bound: float
    """mu / (T (1 + n^2 T)^2), eq 33."""


def lambda_tc_bound(mu: float, T: float, n: int) -> float:
    return mu / (T * (1.0 + n**2 * T) ** 2)


def persistency_of_excitation(
    adjacency: Callable[[float], NDArray[np.bool_]],
    n: int,
    horizon_s: float,
    windows_s: list[float],
    dt: float = 0.01,
) -> list[PEResult]:
    """mu(T) of eq 19 for each window length T, over windows starting in [0, horizon - T]."""
    if n < 2:
        return [PEResult(T, np.inf, 0.0, np.inf) for T in windows_s]
    Q = consensus_basis(n)
    times = np.arange(0.0, horizon_s, dt)
    Lbar = np.stack([Q @ laplacian(adjacency(float(t))) @ Q.T for t in times]) * dt
    cum = np.concatenate([np.zeros((1, n - 1, n - 1)), np.cumsum(Lbar, axis=0)])
    out = []
    for T in windows_s:
        w = int(round(T / dt))
        if w < 1 or w > len(times):
            continue
        integrals = cum[w:] - cum[:-w]
        eig = np.linalg.eigvalsh(integrals)[:, 0]
        k = int(np.argmin(eig))
        mu = max(float(eig[k]), 0.0)
        out.append(PEResult(T, mu, float(times[k]), lambda_tc_bound(mu, T, n)))
    return out


@dataclass(frozen=True)
class PathBounds:
    b1: Array
    """max |x_d'| per path (eq 5), m/s."""
    b2: Array
    """max |x_d''| per path (eq 6), m/s^2."""
    thrust_needed_n: Array
    """max |m g e3 + m x_d''| per path (eq 9), N."""
    thrust_needed_at_gamma: Array
    length_m: Array
    """Arc length of each path, m."""


def path_bounds(
    paths: PathSet,
    mass: Array,
    samples: int = 2001,
    gamma_dot: float = 1.0,
    gamma_ddot_max: float = 0.0,
) -> PathBounds:
    """The bounds of eqs 5, 6 and 9 along gamma = t; with ``gamma_dot`` and ``gamma_ddot_max``
    the thrust is the largest of |m (x_d'' gamma_dot^2 +- x_d' gamma_ddot_max) + m g e3|: what a
    vehicle needs at that speed-up (the chain rule's reference acceleration)."""
    grid = np.linspace(0.0, paths.duration_s, samples)
    d = paths.sample_derivatives(grid)
    speed = np.linalg.norm(d.x_d1, axis=2)
    acc = np.linalg.norm(d.x_d2, axis=2)
    up = GRAVITY * np.array([0, 0, 1.0])
    need = np.maximum(
        *(
            np.linalg.norm(
                mass[:, None, None] * (d.x_d2 * gamma_dot**2 + sign * gamma_ddot_max * d.x_d1 + up),
                axis=2,
            )
            for sign in (1.0, -1.0)
        )
    )
    k = np.argmax(need, axis=1)
    length = np.linalg.norm(np.diff(d.x_d, axis=1), axis=2).sum(axis=1)
    return PathBounds(speed.max(axis=1), acc.max(axis=1), need.max(axis=1), grid[k], length)


def closest_approach(paths: PathSet, samples: int = 2001) -> tuple[float, int, int, float]:
    """Smallest |x_d,i(gamma) - x_d,j(gamma)| over gamma and pairs: (distance, i, j, gamma)."""
    grid = np.linspace(0.0, paths.duration_s, samples)
    P = paths.sample(grid)
    n = len(paths)
    best = (np.inf, -1, -1, 0.0)
    for i in range(n):
        for j in range(i + 1, n):
            d = np.linalg.norm(P[i] - P[j], axis=1)
            k = int(np.argmin(d))
            if d[k] < best[0]:
                best = (float(d[k]), i, j, float(grid[k]))
    return best


def initial_attitude_psi(
    paths: PathSet, start_enu: Array, k_x: Array, mass: Array, psi_d: Array
) -> Array:
    """Psi(R~(0)) (eq 34) for vehicles hovering level (heading psi_d) at ``start_enu`` at t = 0."""
    e_x = paths.start_points() - start_enu
    A = k_x[:, None] * e_x + (mass * GRAVITY)[:, None] * np.array([0.0, 0.0, 1.0])
    R_c, _ = desired_frame(A, psi_d)
    R = rotation_z(psi_d)
    return psi(np.swapaxes(R_c, -1, -2) @ R)


@dataclass(frozen=True)
class SchedulePrediction:
    arrival_s: float
    """When gamma reaches the arrival gamma (inf: not before the end of the prediction), s."""
    lateness_s: float
    """arrival_s less the arrival of a fleet that keeps the schedule, s."""
    back_on_clock_s: float | None
    """First time after the last hold at which gamma is within 0.05 s of t (None: never)."""


def schedule_prediction(
    tc: TCParams,
    holds: list[tuple[float, float]],
    arrival_gamma: float,
    horizon_s: float,
    dt: float = 0.005,
) -> SchedulePrediction:
    """Eq 29 on one agent that stands for the fleet waiting for a vehicle held back: gamma is
    frozen over each hold window [start, end) (the fleet waits for the held vehicle, which
    alpha_bar stops), and in between follows the law with its bounds, L gamma = 0 and
    alpha_bar = 0 (the held vehicle's own lag after its release is left out, so the arrival
    is a lower bound). Relative schedule (k_t = 0): gamma_dot returns to 1 and the fleet is late
    by the holds; on time: it catches up at up to 1 + catch_up_max as the bounds allow."""
    gamma, gamma_dot, t = np.zeros(1), np.ones(1), 0.0
    zero = np.zeros(1)
    last_end = max((e for _, e in holds), default=0.0)
    back: float | None = None if holds else 0.0
    arrival = math.inf
    while t < horizon_s:
        if any(s <= t < e for s, e in holds):
            gamma_dot = zero
        else:
            g_raw = gamma_ddot(gamma_dot, zero, zero, zero, tc, schedule_error=gamma - t)
            g_dd = bound_gamma_ddot(gamma_dot, g_raw, tc)[0]
            gamma, gamma_dot = integrate_gamma(gamma, gamma_dot, g_dd, dt, tc)
        t += dt
        if back is None and t >= last_end and abs(float(gamma[0]) - t) <= 0.05:
            back = t
        if gamma[0] >= arrival_gamma:
            arrival = t
            break
    return SchedulePrediction(arrival, arrival - arrival_gamma, back)


@dataclass(frozen=True)
class ConsensusSettling:
    lambda_2: float
    """Second-smallest eigenvalue of the graph's Laplacian (time-averaged over the dropouts)."""
    rate: float
    """Decay rate of the slowest disagreement mode, 1/s."""
    settling_s: float
    """4 / rate: the time for a disagreement to fall to 2 % of itself, s."""


def consensus_settling(L_mean: Array, tc: TCParams, scale: float = 1.0) -> ConsensusSettling:
    """The disagreement modes of eq 29 on a graph with Laplacian ``L_mean``: per eigenvalue
    lambda > 0, s^2 + (b + d' lambda) s + a' lambda = 0 with a' = a scale^2 and d' = d scale
    (``scale``: the delay scaling s_i of the consensus gains). The slowest decay over the
    modes sets the settling time; on a ring of n, lambda_2 = 2 (1 - cos 2 pi / n) is 0.15 at
    16 and 0.0096 at 64, so there the lambda_2 mode is overdamped and decays at about
    a lambda_2 / b."""
    lam = np.sort(np.linalg.eigvalsh(L_mean))[1:]
    a, d = tc.a * scale**2, tc.d * scale
    c1 = tc.b + d * lam
    disc = c1**2 - 4.0 * a * lam
    slow = np.where(disc >= 0.0, 0.5 * (c1 - np.sqrt(np.maximum(disc, 0.0))), 0.5 * c1)
    rate = float(slow.min()) if lam.size else math.inf
    return ConsensusSettling(
        lambda_2=float(lam[0]) if lam.size else 0.0,
        rate=rate,
        settling_s=4.0 / rate if rate > 0 else math.inf,
    )
