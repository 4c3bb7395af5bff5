"""Keep apart: a braking barrier on each vehicle's commanded acceleration (not in the paper).

Eq 29 slows a vehicle's gamma for its own lag, not for the vehicle ahead of it: when a
vehicle on a shared corridor is held, its follower follows its own reference, which the
consensus only slows, and closes in (the 16-ring with V00 held 2 s: 2.2 m -> 0.61 m). This
filter acts where the closing happens, on the acceleration that eq 27's thrust vector A asks
for, with the positions and velocities of the other vehicles that the caller knows.

For vehicle i and another vehicle j, with r = x_j - x_i, rho = |r|, n = r / rho, the closing
speed v_c = (v_i - v_j) . n and the gap g = rho - d_s to the distance ``d_s`` to keep, the
barrier h = g has relative degree two (rho_dot = -v_c, v_c_dot = (a_i - a_j) . n -
|dv_perp|^2 / rho, dv_perp the part of v_i - v_j across n). Its second-order condition with
both class-K gains equal to ``omega`` (psi = h_dot + omega h >= 0 kept by
psi_dot >= -omega psi) is a half-space of a_i:

    a_i . n <= omega^2 g - 2 omega v_c + |dv_perp|^2 / rho + min(0, a_j . n)

(a_j: j's expected acceleration, of which only its braking towards i is counted; a held or
lost vehicle's is taken as zero). Where it binds, the gap closes as a critically damped
spring of natural frequency omega: a vehicle closing at v_c with v_c <= omega g stops short of
d_s, and the deceleration asked for is at most 2 omega v_c - omega^2 g. The bound is smooth in
the state, so nothing switches at the boundary (a braking barrier h = g - v_c^2 / (2 a_b),
tried first, loses its hold on a_i as v_c -> 0 and chattered against eq 27's pull on the
follower: speeds of 0.1-0.45 m/s back and forth at the boundary). A vehicle that is not itself
moving towards j at least as fast as j moves towards it leaves the constraint to j, so a
vehicle being caught up is not pushed (both keep it when neither moves). Where the commanded
acceleration leaves a half-space it is projected back onto it, the most violated constraint
first, in ``PASSES`` passes. Away from other vehicles the bound is far above any command: the
law is eq 27 unchanged. A follower pushed on by eq 27 comes to rest at d_s.

What it does to the paper's guarantees: the filter changes A only while a constraint binds;
there the vehicle lags its reference, which eq 29 reads as lag (alpha_bar) and answers by
slowing that vehicle's gamma, and through the consensus the fleet's. Lemma 1's exponential
convergence holds on the intervals where no constraint binds; while one binds, e_x is bounded
by the distance the reference runs ahead (itself bounded through eq 29's alpha_bar term). dA/dt
in omega_D (eq 28) leaves out the filter's own rate: the attitude error term takes it up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import Array

__all__ = ["KeepApartParams", "keep_apart", "PASSES"]

PASSES = 2
"""Projections per step: the most violated constraint, then the most violated after it."""


@dataclass(frozen=True)
class KeepApartParams:
    d_s_m: float = 0.0
    """The distance to keep from every other vehicle, m (0: the filter is off)."""
    omega: float = 3.0
    """The barrier's rate, 1/s (both class-K gains): a closing of v m/s stops within v/omega m."""

    @property
    def on(self) -> bool:
        return self.d_s_m > 0.0


def keep_apart(
    a_c: Array,
    x: Array,
    v: Array,
    p: KeepApartParams,
    filtered: NDArray[np.bool_],
    present: NDArray[np.bool_],
    a_others: Array | None = None,
    runs: int = 1,
) -> tuple[Array, NDArray[np.bool_]]:
    """The commanded accelerations a_c (N, 3; ENU m/s^2) of the ``filtered`` vehicles kept in
    the half-spaces of every ``present`` other vehicle, and which of them were changed.

    x, v: (N, 3) positions and velocities; ``a_others`` (N, 3) the accelerations expected of
    the others (None: zero). With ``runs`` > 1 the vehicles are that many fleets of N / runs
    laid end to end, which do not see each other.
    """
    n = x.shape[0]
    m = n // runs
    out = np.array(a_c, dtype=float)
    changed = np.zeros(n, dtype=bool)
    if m < 2 or not p.on or not filtered.any():
        return out, changed
    pairs = _pairs(out, x, v, p, filtered, present, a_others, runs)
    if pairs is None:
        return out, changed
    i, nrm, bound = pairs
    for _ in range(PASSES):
        excess = np.einsum("pk,pk->p", out[i], nrm) - bound
        if not (excess > 0.0).any():
            break
        # the most violated constraint of each vehicle: pairs by vehicle, then by excess
        order = np.lexsort((-excess, i))
        first = order[np.r_[True, i[order][1:] != i[order][:-1]]]
        worst = first[excess[first] > 0.0]
        out[i[worst]] -= excess[worst, None] * nrm[worst]
        changed[i[worst]] = True
    return out, changed


def _reach(
    a: Array, v: Array, p: KeepApartParams, a_others: Array | None, runs: int
) -> NDArray[np.float64]:
    """Per fleet, the distance beyond which no pair can bind: the bound is at least
    w^2 (rho - d_s) - 2 w |dv| - |a_j| and a_i . n at most |a_i|, so farther than d_s + reach
    nothing binds (before any pass); the largest speeds and accelerations are each fleet's."""
    w = p.omega

    def largest(u: Array) -> NDArray[np.float64]:
        return np.sqrt(np.einsum("ik,ik->i", u, u)).reshape(runs, -1).max(axis=1)

    accel_others = largest(a_others) if a_others is not None else np.zeros(runs)
    return p.d_s_m + (4.0 * w * largest(v) + largest(a) + accel_others) / (w * w)


def _pairs(
    a: Array,
    x: Array,
    v: Array,
    p: KeepApartParams,
    filtered: NDArray[np.bool_],
    present: NDArray[np.bool_],
    a_others: Array | None,
    runs: int,
) -> tuple[NDArray[np.intp], Array, Array] | None:
    """The constraints that can bind: for each pair (i filtered, j present, within reach, i
    moving towards j at least as fast as j towards i), i's row, the unit normal from i to j
    and the bound on a_i . n (None: no pair)."""
    m = x.shape[0] // runs
    w = p.omega
    reach = _reach(a, v, p, a_others, runs)
    xr = x.reshape(runs, m, 3)
    r = xr[:, None, :, :] - xr[:, :, None, :]  # r[g, i, j] = x_j - x_i in fleet g
    rho2 = np.einsum("gijk,gijk->gij", r, r)
    near = (
        filtered.reshape(runs, m, 1)
        & present.reshape(runs, 1, m)
        & (rho2 < (reach * reach)[:, None, None])
        & (rho2 > 1e-12)
    )
    g, i, j = np.nonzero(near)
    if i.size == 0:
        return None
    rho = np.sqrt(rho2[g, i, j])
    nrm = r[g, i, j] / rho[:, None]
    i, j = g * m + i, g * m + j  # rows of the whole array
    dv = v[i] - v[j]
    v_c = np.einsum("pk,pk->p", dv, nrm)
    own = np.einsum("pk,pk->p", v[i], nrm)  # how fast i moves towards j
    keep = own >= -np.einsum("pk,pk->p", v[j], nrm)  # ... at least as fast as j towards i
    i, j, rho, nrm, dv, v_c = i[keep], j[keep], rho[keep], nrm[keep], dv[keep], v_c[keep]
    if i.size == 0:
        return None
    perp_sq = np.maximum(np.einsum("pk,pk->p", dv, dv) - v_c**2, 0.0)
    bound = w * w * (rho - p.d_s_m) - 2.0 * w * v_c + perp_sq / rho
    if a_others is not None:
        bound = bound + np.minimum(np.einsum("pk,pk->p", a_others[j], nrm), 0.0)
    return i, nrm, bound
