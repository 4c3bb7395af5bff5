"""The keep-apart barrier (gcs.control.keep_apart): its half-spaces, and what it guarantees on
a double integrator (ideal inner loop), where the second-order barrier condition is exact."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control.keep_apart import KeepApartParams, keep_apart

P = KeepApartParams(d_s_m=1.5, omega=3.0)
ALL = np.ones(2, dtype=bool)


def test_no_change_when_apart_or_not_closing():
    x = np.array([[0.0, 0.0, 2.0], [2.2, 0.0, 2.0]])
    a_c = np.array([[1.0, 0.0, 0.0], [0.5, 0.2, 0.0]])
    # both at the same speed along the line: nothing closes
    v = np.array([[1.6, 0.0, 0.0], [1.6, 0.0, 0.0]])
    out, changed = keep_apart(a_c, x, v, P, ALL, ALL)
    assert not changed.any() and np.array_equal(out, a_c)
    # far apart and closing: the bound is far above the command
    x_far = np.array([[0.0, 0.0, 2.0], [20.0, 0.0, 2.0]])
    v_close = np.array([[1.6, 0.0, 0.0], [0.0, 0.0, 0.0]])
    out, changed = keep_apart(a_c, x_far, v_close, P, ALL, ALL)
    assert not changed.any()
    # off: d_s = 0
    out, changed = keep_apart(a_c, x, v_close, KeepApartParams(), ALL, ALL)
    assert not changed.any()


def test_a_follower_closing_on_a_stopped_vehicle_is_braked_and_only_it():
    x = np.array([[0.0, 0.0, 2.0], [2.2, 0.0, 2.0]])
    v = np.array([[1.6, 0.0, 0.0], [0.0, 0.0, 0.0]])
    a_c = np.array([[0.5, 0.3, 0.0], [2.0, 0.0, 0.0]])
    out, changed = keep_apart(a_c, x, v, P, ALL, ALL)
    assert changed.tolist() == [True, False]
    # omega^2 g - 2 omega v_c along +x, the rest untouched
    bound = 9.0 * (2.2 - 1.5) - 6.0 * 1.6
    assert out[0, 0] == pytest.approx(bound)
    assert out[0, 1:] == pytest.approx(a_c[0, 1:])
    # the vehicle being caught up is not pushed (it does not move towards the other)
    assert np.array_equal(out[1], a_c[1])
    # a vehicle not filtered keeps its command; one not present is no obstacle
    out, changed = keep_apart(a_c, x, v, P, np.array([False, True]), ALL)
    assert not changed.any()
    out, changed = keep_apart(a_c, x, v, P, ALL, np.array([True, False]))
    assert not changed.any()


def test_the_braking_of_the_vehicle_ahead_counts():
    x = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 2.0]])
    v = np.array([[1.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    a_c = np.zeros((2, 3))
    ahead_brakes = np.array([[0.0, 0.0, 0.0], [-2.0, 0.0, 0.0]])
    ahead_speeds_up = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    base = 9.0 * 1.5 - 6.0 * 0.5
    out, _ = keep_apart(a_c + [[base + 1.0, 0, 0], [0, 0, 0]], x, v, P, ALL, ALL, ahead_brakes)
    assert out[0, 0] == pytest.approx(base - 2.0)
    out, changed = keep_apart(a_c + [[base, 0, 0], [0, 0, 0]], x, v, P, ALL, ALL, ahead_speeds_up)
    assert not changed.any()  # only its braking is counted, never its speeding up


def _fly_1d(a_push: float, v0: float, gap0: float, dt: float = 1e-3, t_end: float = 6.0):
    """A double integrator pushed towards a standing vehicle by a constant command."""
    x = np.array([[0.0, 0.0, 2.0], [gap0, 0.0, 2.0]])
    v = np.array([[v0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    closest = gap0
    for _ in range(int(t_end / dt)):
        a_c = np.array([[a_push, 0.0, 0.0], [0.0, 0.0, 0.0]])
        a, _ = keep_apart(a_c, x, v, P, np.array([True, False]), ALL)
        v = v + a * dt
        x = x + v * dt
        closest = min(closest, float(np.linalg.norm(x[1] - x[0])))
    return closest, float(v[0, 0])


@pytest.mark.parametrize(("v0", "gap0"), [(1.6, 2.2), (0.5, 1.8), (0.0, 1.6)])
def test_on_a_double_integrator_the_distance_never_falls_below_d_s(v0, gap0):
    """psi = h_dot + omega h >= 0 at the start (v_c <= omega g) keeps h >= 0 for ever: the
    follower pushed on at 3 m/s^2 (more than the bound allows near d_s) moves as the critically
    damped spring of the bound and comes to rest at d_s, never closer."""
    assert v0 <= P.omega * (gap0 - P.d_s_m) + 1e-12
    closest, v_end = _fly_1d(3.0, v0, gap0)
    assert closest >= P.d_s_m - 1e-6
    assert closest == pytest.approx(P.d_s_m, abs=1e-3)
    assert abs(v_end) < 1e-3


def test_a_pair_seen_from_both_sides_of_a_crossing_passes_unchanged():
    """Two vehicles whose straight lines pass 2.3 m apart (square_swap's geometry) are never
    braked: the part of their relative velocity across the line of sight carries them by."""
    dt = 0.01
    x = np.array([[-5.0, -1.15, 2.0], [5.0, 1.15, 2.0]])
    v = np.array([[1.5, 0.0, 0.0], [-1.5, 0.0, 0.0]])
    for _ in range(int(8.0 / dt)):
        _, changed = keep_apart(np.zeros((2, 3)), x, v, P, ALL, ALL)
        assert not changed.any()
        x = x + v * dt


def test_gcs_check_reports_the_barrier_and_warns_where_the_paths_come_closer(tmp_path):
    """gcs check: the distance flown (min_separation_m + 0.1 m unless given), and a warning
    when the paths at equal gamma come closer than it but not closer than min_separation_m
    (there the min_separation_m warning says it)."""
    from gcs.check import check_report, format_report
    from gcs.mission import load_mission
    from gcs.mission.generate import RingSpec, ring_mission

    f = tmp_path / "ring.toml"
    f.write_text(ring_mission(RingSpec(count=8)))
    r = check_report(load_mission(f))
    assert r["keep_apart"] == {"distance_m": pytest.approx(1.6), "rate": 3.0}
    assert "keep-apart barrier: every vehicle brakes to stay 1.6 m" in format_report(r)
    assert not any("keep-apart" in w for w in r["warnings"])
    f.write_text(f.read_text().replace("[mission]\n", "[mission]\nkeep_apart_m = 2.5\n"))
    r = check_report(load_mission(f))
    assert any("below the keep-apart distance 2.5 m" in w for w in r["warnings"])
    f.write_text(f.read_text().replace("keep_apart_m = 2.5\n", "keep_apart_m = 0\n"))
    assert "keep-apart barrier: off" in format_report(check_report(load_mission(f)))


def test_fleets_laid_end_to_end_keep_apart_each_within_its_own():
    """gcs sweep's batch: fleets of one mission side by side, at the same places, do not see
    each other, and each is kept apart bit for bit as it is alone."""
    rng = np.random.default_rng(3)
    x = rng.uniform(-1.5, 1.5, (4, 3))
    v = rng.normal(0.0, 1.5, (4, 3))
    a_c = rng.normal(0.0, 2.0, (4, 3))
    on = np.ones(4, dtype=bool)
    alone, changed_alone = keep_apart(a_c, x, v, P, on, on, a_c)
    assert changed_alone.any()  # the case binds
    # the second fleet is the first one moved a little, with a faster vehicle that raises
    # its own reach (not the first fleet's)
    x2, v2 = x + 0.01, v.copy()
    v2[0] *= 3.0
    other, changed_other = keep_apart(a_c, x2, v2, P, on, on, a_c)
    both, changed = keep_apart(
        np.vstack([a_c, a_c]),
        np.vstack([x, x2]),
        np.vstack([v, v2]),
        P,
        np.ones(8, dtype=bool),
        np.ones(8, dtype=bool),
        np.vstack([a_c, a_c]),
        runs=2,
    )
    assert np.array_equal(both[:4], alone) and np.array_equal(both[4:], other)
    assert changed.tolist() == changed_alone.tolist() + changed_other.tolist()
