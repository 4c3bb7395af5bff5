"""Paths: exact derivatives against finite differences, rest at both ends, interpolation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.control.paths import PathSet, bezier_curve, line_curve, waypoints_curve

CURVES = {
    "line": line_curve([0, 0, 1], [3, -2, 2]),
    "bezier": bezier_curve([[0, 0, 1], [2, 0, 1], [2, 2, 3], [0, 3, 1], [-1, 1, 2]]),
    "waypoints": waypoints_curve([[0, 0, 1], [1, 0, 1.2], [2, 1, 1.5], [2, 2, 1], [1, 3, 1]]),
}
T_F = 10.0


@pytest.fixture(scope="module")
def paths() -> PathSet:
    return PathSet(list(CURVES.values()), T_F)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, T_F - 0.05))
def test_derivatives_match_finite_differences(gamma):
    ps = PathSet(list(CURVES.values()), T_F)
    g = np.full(3, gamma)
    h = 1e-4
    d, dp, dm = ps.evaluate(g), ps.evaluate(g + h), ps.evaluate(g - h)
    scale = 1.0 + np.abs(d.x_d3).max()
    assert np.allclose((dp.x_d - dm.x_d) / (2 * h), d.x_d1, atol=1e-6)
    assert np.allclose((dp.x_d1 - dm.x_d1) / (2 * h), d.x_d2, atol=1e-6)
    assert np.allclose((dp.x_d2 - dm.x_d2) / (2 * h), d.x_d3, atol=1e-5 * scale)


@pytest.mark.parametrize("timing", ["quintic", "septic"])
def test_rest_to_rest_and_constant_outside(timing):
    ps = PathSet(list(CURVES.values()), T_F, timing)
    for g in (0.0, T_F, -1.0, T_F + 3.0):
        d = ps.evaluate(np.full(3, g))
        assert np.allclose(d.x_d1, 0.0) and np.allclose(d.x_d2, 0.0)
    assert np.allclose(ps.evaluate(np.full(3, T_F + 5)).x_d, ps.end_points())
    assert np.allclose(ps.evaluate(np.full(3, -2.0)).x_d, ps.start_points())
    assert np.allclose(ps.end_points()[0], [3, -2, 2])


def test_waypoints_pass_through_points_and_are_c3():
    pts = np.array([[0, 0, 1], [1, 0, 1.2], [2, 1, 1.5], [2, 2, 1], [1, 3, 1]], dtype=float)
    c = waypoints_curve(pts)
    assert np.allclose(c(c.knots), pts, atol=1e-9)
    ps = PathSet([c], T_F)
    # find gamma of each interior knot by bisection on the timing law, check continuity there
    s = ps.timing.coeffs
    for u_k in c.knots[1:-1]:
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.polynomial.polynomial.polyval(mid, s) < u_k else (lo, mid)
        g = lo * T_F
        a, b = ps.evaluate(np.array([g - 1e-7])), ps.evaluate(np.array([g + 1e-7]))
        for k in ("x_d", "x_d1", "x_d2", "x_d3"):
            assert np.allclose(getattr(a, k), getattr(b, k), atol=1e-4), k


def test_bezier_matches_de_casteljau():
    P = np.array([[0, 0, 1], [2, 0, 1], [2, 2, 3], [0, 3, 1]], dtype=float)
    c = bezier_curve(P)
    for u in np.linspace(0, 1, 7):
        Q = P.copy()
        while len(Q) > 1:
            Q = (1 - u) * Q[:-1] + u * Q[1:]
        assert np.allclose(c(u)[0], Q[0])


def test_sample_agrees_with_evaluate(paths):
    grid = np.linspace(0, T_F, 11)
    S = paths.sample(grid)
    for k, g in enumerate(grid):
        assert np.allclose(S[:, k], paths.evaluate(np.full(3, g)).x_d)


@pytest.mark.parametrize("timing", ["septic", "quintic"])
def test_a_paths_point_is_the_same_bits_alone_and_in_any_batch(timing):
    """As the SO(3) kernels (test_so3): path i at gamma is the same in any batch."""
    ps = PathSet(list(CURVES.values()) * 40, T_F, timing)
    rng = np.random.default_rng(5)
    gamma = rng.uniform(-1.0, T_F + 1.0, size=len(ps))
    whole = ps.evaluate(gamma)
    for n in (1, 2, 3, 7, 9, 64):
        rows = rng.choice(len(ps), size=n, replace=False)
        alone = ps._evaluate(rows.astype(np.intp), gamma[rows])
        for k in ("x_d", "x_d1", "x_d2", "x_d3"):
            assert np.array_equal(getattr(alone, k), getattr(whole, k)[rows]), (n, k)
