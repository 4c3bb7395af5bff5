"""Desired paths x_d(gamma) with exact first, second and third derivatives in gamma.

A path is a geometric curve p(u), u in [0, 1], stored as a piecewise polynomial in the power
basis, composed with a rest-to-rest timing law u = s(gamma / t_f):

    x_d(gamma)    = p(u)
    x_d'(gamma)   = p_u u1
    x_d''(gamma)  = p_uu u1^2 + p_u u2
    x_d'''(gamma) = p_uuu u1^3 + 3 p_uu u1 u2 + p_u u3

with u1, u2, u3 the derivatives of u in gamma. The timing law has zero first and second (and,
for the default septic, third) derivatives at both ends, so every path starts and ends at rest
whatever its geometry, and for gamma outside [0, t_f] the reference stays at the end point with
zero derivatives (DESIGN section 2). ``'`` denotes d/dgamma throughout, as in the paper.

Three geometries are provided: ``line``, ``bezier`` (any degree) and ``waypoints`` (a natural
quintic spline through the points with chord-length knots, C^4 inside, so x_d''' is continuous).
:class:`PathSet` evaluates a fleet of paths in one batched call.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import comb
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import Array, clip

__all__ = [
    "Curve",
    "line_curve",
    "bezier_curve",
    "waypoints_curve",
    "TimingLaw",
    "timing_law",
    "PathSet",
    "PathDerivatives",
]

DEGREE = 7  # highest power kept in the padded coefficient arrays


@dataclass(frozen=True)
class Curve:
    """A piecewise polynomial p(u) in R^3 over u in [0, 1].

    Segment k covers [knots[k], knots[k+1]] and is p(u) = sum_j coeffs[k, j] (u - knots[k])^j.
    """

    knots: Array
    """Breakpoints, shape (S+1,), from 0 to 1, increasing."""
    coeffs: Array
    """Power-basis coefficients, shape (S, DEGREE+1, 3), metres per unit u^j."""

    def __call__(self, u: Array | float) -> Array:
        """p(u) for scalar or 1-D u (values clipped to [0, 1])."""
        u_arr = np.clip(np.atleast_1d(np.asarray(u, dtype=float)), 0.0, 1.0)
        k = np.clip(np.searchsorted(self.knots, u_arr, side="right") - 1, 0, len(self.knots) - 2)
        w = u_arr - self.knots[k]
        powers = w[:, None] ** np.arange(DEGREE + 1)[None, :]
        return np.einsum("nj,njd->nd", powers, self.coeffs[k])


def _pad(c: Array) -> Array:
    """Pad a (S, d+1, 3) coefficient array to DEGREE+1 powers."""
    out = np.zeros((c.shape[0], DEGREE + 1, 3))
    out[:, : c.shape[1], :] = c
    return out


def line_curve(from_m: Array, to_m: Array) -> Curve:
    """Straight segment from ``from_m`` to ``to_m`` (ENU metres)."""
    p0 = np.asarray(from_m, dtype=float)
    p1 = np.asarray(to_m, dtype=float)
    return Curve(np.array([0.0, 1.0]), _pad(np.stack([p0, p1 - p0])[None]))


def bezier_curve(control_points_m: Array) -> Curve:
    """Bezier curve of degree len(points) - 1 (at most DEGREE), converted to the power basis."""
    P = np.asarray(control_points_m, dtype=float)
    k = P.shape[0] - 1
    if k > DEGREE:
        raise ValueError(f"a Bezier path has at most {DEGREE + 1} control points, got {k + 1}")
    c = np.zeros((k + 1, 3))
    for j in range(k + 1):
        acc = np.zeros(3)
        for i in range(j + 1):
            acc += (-1) ** (j - i) * comb(j, i) * P[i]
        c[j] = comb(k, j) * acc
    return Curve(np.array([0.0, 1.0]), _pad(c[None]))


def waypoints_curve(points_m: Array) -> Curve:
    """Natural quintic spline through the points (p''' = p'''' = 0 at both ends).

    Knots are proportional to chord length. Value and derivatives 1 to 4 are continuous at
    every interior knot, so the curve is C^4 and x_d''' (which feeds omega_D) is continuous.
    """
    P = np.asarray(points_m, dtype=float)
    n = P.shape[0] - 1
    chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if np.any(chords <= 1e-9):
        raise ValueError("consecutive waypoints must differ")
    knots = np.concatenate([[0.0], np.cumsum(chords)]) / chords.sum()
    h = np.diff(knots)

    def row(hk: float, order: int) -> Array:
        """Coefficients of d^order/dw^order of sum_j a_j w^j, evaluated at w = hk."""
        r = np.zeros(6)
        for j in range(order, 6):
            r[j] = (np.prod(np.arange(j - order + 1, j + 1)) if order else 1.0) * hk ** (j - order)
        return r

    M = np.zeros((6 * n, 6 * n))
    rhs = np.zeros((6 * n, 3))
    eq = 0
    for k in range(n):
        M[eq, 6 * k : 6 * k + 6] = row(0.0, 0)
        rhs[eq] = P[k]
        eq += 1
        M[eq, 6 * k : 6 * k + 6] = row(h[k], 0)
        rhs[eq] = P[k + 1]
        eq += 1
    for k in range(n - 1):
        for order in range(1, 5):
            M[eq, 6 * k : 6 * k + 6] = row(h[k], order)
            M[eq, 6 * (k + 1) : 6 * (k + 1) + 6] = -row(0.0, order)
            eq += 1
    for order in (3, 4):
        M[eq, 0:6] = row(0.0, order)
        eq += 1
        M[eq, 6 * (n - 1) : 6 * n] = row(h[-1], order)
        eq += 1
    coeffs = np.linalg.solve(M, rhs).reshape(n, 6, 3)
    return Curve(knots, _pad(coeffs))


TimingKind = Literal["quintic", "septic"]


@dataclass(frozen=True)
class TimingLaw:
    """Rest-to-rest timing law u = s(tau), tau = gamma / t_f, as power-basis coefficients."""

    kind: TimingKind
    coeffs: Array  # s(tau) = sum_j coeffs[j] tau^j

    @property
    def peak_rate(self) -> float:
        """max ds/dtau (the peak of the path speed relative to its mean)."""
        tau = np.linspace(0.0, 1.0, 2001)
        d = np.polynomial.polynomial.polyder(self.coeffs)
        return float(np.max(np.polynomial.polynomial.polyval(tau, d)))


def timing_law(kind: TimingKind = "septic") -> TimingLaw:
    """quintic: s', s'' vanish at both ends; septic: s', s'', s''' vanish (jerk-continuous)."""
    if kind == "quintic":
        return TimingLaw(kind, np.array([0, 0, 0, 10.0, -15.0, 6.0]))
    if kind == "septic":
        return TimingLaw(kind, np.array([0, 0, 0, 0, 35.0, -84.0, 70.0, -20.0]))
    raise ValueError(f"unknown timing law {kind!r}")


@dataclass(frozen=True)
class PathDerivatives:
    """x_d and its first three gamma-derivatives for every vehicle, each (N, 3), ENU metres."""

    x_d: Array
    x_d1: Array
    x_d2: Array
    x_d3: Array


class PathSet:
    """A fleet of paths sharing the nominal duration t_f, evaluated in one batched call."""

    def __init__(self, curves: list[Curve], duration_s: float, timing: TimingKind = "septic"):
        if duration_s <= 0:
            raise ValueError("duration_s must be positive")
        self.curves = list(curves)
        self.duration_s = float(duration_s)
        self.timing = timing_law(timing)
        n = len(curves)
        s_max = max(len(c.knots) - 1 for c in curves)
        self._starts = np.zeros((n, s_max))
        self._interior = np.full((n, max(s_max - 1, 1)), np.inf)
        self._coeffs = np.zeros((DEGREE + 1, 4, n, s_max, 3))
        """Power j of the u-derivative d of piece s of path i: [j, d, i, s] (xyz last)."""
        for i, c in enumerate(curves):
            s = len(c.knots) - 1
            self._starts[i, :s] = c.knots[:-1]
            self._interior[i, : s - 1] = c.knots[1:-1]
            base = c.coeffs
            for order in range(4):
                self._coeffs[:, order, i, :s] = base.transpose(1, 0, 2)
                base = _differentiate(base)
        self._rows = np.arange(n, dtype=np.intp)
        # the timing law and its three derivatives as rows of one padded coefficient matrix
        tl = self.timing.coeffs
        laws = [np.asarray(tl, dtype=float)]
        for _ in range(3):
            laws.append(np.asarray(np.polynomial.polynomial.polyder(laws[-1]), dtype=float))
        self._laws = np.zeros((4, len(tl)))
        for j, law in enumerate(laws):
            self._laws[j, : len(law)] = law
        scale = 1.0 / self.duration_s ** np.arange(4.0)[:, None]
        self._laws_per_gamma = self._laws * scale
        """Row k: the coefficients in tau of d^k u / d gamma^k (d^k s / d tau^k over T^k)."""
        self._law_powers = np.arange(float(len(tl)))[:, None]
        self._piece_powers = np.arange(DEGREE + 1.0)[:, None]
        """The powers of tau (0..7 for the septic law) and of w (0..DEGREE), for the sums of
        :func:`_sum_in_order`."""

    def __len__(self) -> int:
        return len(self.curves)

    def evaluate(self, gamma: Array) -> PathDerivatives:
        """x_d and its gamma-derivatives at gamma (N,); derivatives vanish outside [0, t_f]."""
        return self._evaluate(self._rows, np.asarray(gamma, dtype=float))

    def _evaluate(self, rows: NDArray[np.intp], gamma: Array) -> PathDerivatives:
        """Evaluate path ``rows[k]`` at ``gamma[k]`` for every k."""
        tau = gamma / self.duration_s
        inside = (tau > 0.0) & (tau < 1.0)
        # u = s(tau) and its gamma-derivatives: the four laws at once, on tau's powers
        tau_c = clip(tau, 0.0, 1.0)
        s = _sum_in_order(self._laws_per_gamma[:, :, None] * (tau_c**self._law_powers), 1)
        s[1:] *= inside  # the derivatives vanish outside [0, t_f]
        u = s[0]
        u1, u2, u3 = s[1][:, None], s[2][:, None], s[3][:, None]
        k = np.add.reduce(self._interior[rows] <= u[:, None], axis=1)  # (count_nonzero: 2x slower)
        w = u - self._starts[rows, k]
        # the piece's polynomial and its three u-derivatives, on w's powers
        c = self._coeffs[:, :, rows, k]  # (DEGREE+1, 4, K, 3), one power a contiguous block
        p = _sum_in_order(c * (w**self._piece_powers)[:, None, :, None], 0)
        p0, p1, p2, p3 = p[0], p[1], p[2], p[3]
        return PathDerivatives(
            x_d=p0,
            x_d1=p1 * u1,
            x_d2=p2 * u1**2 + p1 * u2,
            x_d3=p3 * u1**3 + 3.0 * p2 * u1 * u2 + p1 * u3,
        )

    def sample(self, gamma_grid: Array, rows: Sequence[int] | None = None) -> Array:
        """x_d at every gamma of a 1-D grid for every vehicle (or those of ``rows``): shape
        (N, G, 3)."""
        return self.sample_derivatives(gamma_grid, rows).x_d

    def sample_derivatives(
        self, gamma_grid: Array, rows: Sequence[int] | None = None
    ) -> PathDerivatives:
        """All derivatives on a 1-D grid for every vehicle (or those of ``rows``), each of
        shape (N, G, 3)."""
        grid = np.asarray(gamma_grid, dtype=float)
        which = self._rows if rows is None else np.asarray(rows, dtype=np.intp)
        n, g = len(which), len(grid)
        d = self._evaluate(np.repeat(which, g), np.tile(grid, n))
        return PathDerivatives(*(a.reshape(n, g, 3) for a in (d.x_d, d.x_d1, d.x_d2, d.x_d3)))

    def start_points(self) -> Array:
        return self.evaluate(np.zeros(len(self))).x_d

    def end_points(self) -> Array:
        return self.evaluate(np.full(len(self), self.duration_s)).x_d


def _sum_in_order(terms: Array, axis: int) -> Array:
    """The sum of up to 14 terms along ``axis`` as two sums of at most seven, each added in
    order: the same bits for a vehicle whatever the batch (numpy adds eight or more terms in
    an order that depends on the array's layout, and a matrix product goes through BLAS)."""
    half = terms.shape[axis] // 2
    lead = (slice(None),) * axis
    lo, hi = terms[(*lead, slice(0, half))], terms[(*lead, slice(half, None))]
    # add.reduce: ndarray.sum without its Python wrapper, the same bits (np.split costs more)
    out: Array = np.add.reduce(lo, axis=axis) + np.add.reduce(hi, axis=axis)
    return out


def _differentiate(c: Array) -> Array:
    """d/dw of power-basis coefficients (S, DEGREE+1, 3), keeping the padded shape."""
    out = np.zeros_like(c)
    j = np.arange(1, DEGREE + 1)[None, :, None]
    out[:, :-1] = c[:, 1:] * j
    return out
