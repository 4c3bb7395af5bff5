"""Coordination law (eq 29): Laplacian, per-agent (L gamma)_i, bounds, and consensus on a
switching graph that satisfies the persistency-of-excitation condition (eq 19)."""

import numpy as np
import pytest

from gcs.control.analysis import consensus_basis, persistency_of_excitation
from gcs.control.coordination import (
    TCParams,
    bound_gamma_ddot,
    bounded_gamma_dddot,
    gamma_ddot,
    integrate_gamma,
    laplacian,
    laplacian_term,
)

RING = np.array([[0, 1, 0, 1], [1, 0, 1, 0], [0, 1, 0, 1], [1, 0, 1, 0]], dtype=bool)


def test_laplacian_properties():
    L = laplacian(RING)
    assert np.allclose(L @ np.ones(4), 0)
    assert np.allclose(L, L.T)
    assert np.allclose(np.sort(np.linalg.eigvalsh(L)), [0, 2, 2, 4])
    Q = consensus_basis(4)
    assert np.allclose(Q @ np.ones(4), 0) and np.allclose(Q @ Q.T, np.eye(3))
    assert np.allclose(np.sort(np.linalg.eigvalsh(Q @ L @ Q.T)), [2, 2, 4])


def test_laplacian_term_with_perfect_information_is_L_gamma():
    g = np.array([0.1, 0.5, -0.2, 0.3])
    gamma_hat = np.tile(g, (4, 1))
    assert np.allclose(laplacian_term(g, gamma_hat, RING), laplacian(RING) @ g)
    # an agent that hears nobody has no consensus term
    assert np.allclose(laplacian_term(g, gamma_hat, np.zeros((4, 4), bool)), 0)


def test_gamma_ddot_towards_a_gamma_dot_bound_fades_out_and_away_is_kept():
    p = TCParams(gamma_dot_min=0.0, gamma_dot_max=2.0)
    gd = np.array([0.0, 2.0, 1.0, 0.0, 0.1])
    g_dd, _, _ = bound_gamma_ddot(gd, np.array([-1.0, 1.0, -1.0, 1.0, -1.0]), p)
    # on a bound and pushing out: nothing; pushing back in or far from a bound: unchanged;
    # inside the band (0.1 of 0.25): h(0.4) = 1 - 0.6^2
    assert np.allclose(g_dd, [0.0, 0.0, -1.0, 1.0, -(1.0 - 0.6**2)])
    g, gd2 = integrate_gamma(
        np.zeros(3), np.array([0.05, 1.95, 1.0]), np.array([-10, 10, 0]), 0.1, p
    )
    assert np.allclose(gd2, [0.0, 2.0, 1.0])


def test_a_gamma_dot_driven_at_its_bound_approaches_it_without_a_corner():
    p = TCParams(gamma_dot_min=0.0, gamma_dot_max=2.0, gamma_ddot_max=2.0)
    gd, dt = np.array([1.0]), 1e-3
    g_dds = []
    for _ in range(4000):
        g_dd, _, _ = bound_gamma_ddot(gd, np.array([-5.0]), p)
        _, gd = integrate_gamma(np.zeros(1), gd, g_dd, dt, p)
        g_dds.append(g_dd[0])
    assert 0.0 < gd[0] < 0.01
    # gamma_ddot goes from -2 to 0 in steps of the order of dt, not in one jump
    assert np.max(np.abs(np.diff(g_dds))) < 0.05


def switching_adjacency(t: float) -> np.ndarray:
    """Only one ring link up at a time, each for 0.25 s: never connected at any instant."""
    links = [(0, 1), (1, 2), (2, 3), (3, 0)]
    i, j = links[int(t / 0.25) % 4]
    adj = np.zeros((4, 4), dtype=bool)
    adj[i, j] = adj[j, i] = True
    return adj


def test_consensus_on_a_switching_graph_converges_exponentially():
    pe = persistency_of_excitation(switching_adjacency, 4, 10.0, [0.5, 1.0, 2.0])
    mu = {r.T_s: r.mu for r in pe}
    assert mu[0.5] == 0.0 and mu[1.0] > 0.0  # PE holds over 1 s windows only
    p = TCParams(a=4.0, b=2.0, d=2.0)
    gamma = np.array([0.0, 0.8, -0.6, 0.3])
    gd = np.ones(4)
    dt = 0.005
    spreads = []
    for k in range(int(20.0 / dt)):
        adj = switching_adjacency(k * dt)
        est = np.tile(gamma, (4, 1))
        est_d = np.tile(gd, (4, 1))
        g_dd = gamma_ddot(
            gd, laplacian_term(gamma, est, adj), laplacian_term(gd, est_d, adj), np.zeros(4), p
        )
        gamma, gd = integrate_gamma(gamma, gd, g_dd, dt, p)
        spreads.append(gamma.max() - gamma.min())
    s = np.array(spreads)
    assert s[-1] < 1e-3 * s[0]
    assert np.allclose(gd, 1.0, atol=1e-3)
    # exponential: log spread falls roughly linearly (fit over the first 12 s)
    t = np.arange(len(s)) * dt
    k = t < 12.0
    rate = -np.polyfit(t[k], np.log(s[k]), 1)[0]
    assert rate > 0.3


def test_delay_scale_keeps_the_consensus_mode_frequency_times_age_fixed():
    from gcs.control.coordination import delay_scale, information_age

    p = TCParams(a=20.0, d=4.0, delay_ref_s=0.2)  # any tau_ref: the law, not the default
    age = np.array([[0.0, 0.1, 0.3], [0.4, 0.0, 0.4], [0.9, 0.9, 0.0]])
    linked = np.array([[False, True, True], [True, False, False], [False, False, False]])
    tau = information_age(age, linked)
    assert tau == pytest.approx([0.2, 0.4, 0.0])  # mean over linked only; 0 with none
    s = delay_scale(tau, p)
    assert s == pytest.approx([1.0, 0.5, 1.0])
    # w = sqrt(a s^2 lambda): w * tau stays at its tau_ref value once tau > tau_ref
    w_tau = np.sqrt(p.a * s**2) * np.maximum(tau, p.delay_ref_s)
    assert w_tau[0] == pytest.approx(w_tau[1])
    g = gamma_ddot(np.ones(3), np.ones(3), np.ones(3), np.zeros(3), p, s)
    assert g == pytest.approx(-(20.0 * s**2 + 4.0 * s))
    assert np.all(delay_scale(tau, TCParams(delay_ref_s=0.0)) == 1.0)  # the paper's law


def test_gamma_ddot_is_bent_below_its_bound_and_untouched_below_half_of_it():
    p = TCParams(gamma_dot_min=0.0, gamma_dot_max=2.0, gamma_ddot_max=2.0)
    raw = np.array([5.0, -0.5, -9.0, 0.99, 1e6])
    g, dS_dg, _ = bound_gamma_ddot(np.ones(5), raw, p)
    assert g[1] == -0.5 and g[3] == 0.99 and dS_dg[1] == 1.0
    assert np.all(np.abs(g) <= 2.0) and g[4] == pytest.approx(2.0)
    assert 1.9 < g[0] < 2.0 and -2.0 < g[2] < -1.99
    unbounded = TCParams()
    g_u, slope_u, _ = bound_gamma_ddot(np.ones(5), raw, unbounded)
    assert np.array_equal(g_u, raw) and np.all(slope_u == 1.0)


def test_bounded_gamma_dddot_is_the_time_derivative_of_the_bounded_gamma_ddot():
    """Along any (g(t), gamma_dot(t)), d/dt S = dS/dg g' + dS/dgamma_dot gamma_dot', checked
    against central differences through the bend, the fade band and the switch of sign."""
    p = TCParams(gamma_dot_min=0.0, gamma_dot_max=2.0, gamma_ddot_max=2.0)
    t = np.linspace(0.0, 6.0, 601)
    g = 3.0 * np.sin(1.3 * t)
    g_dot = 3.9 * np.cos(1.3 * t)
    gd = 1.0 + 0.99 * np.sin(0.7 * t + 0.3)
    gd_dot = 0.693 * np.cos(0.7 * t + 0.3)
    _, dS_dg, dS_dgd = bound_gamma_ddot(gd, g, p)
    # the derivative along the curve, with gamma_dot' given (not the bounded gamma_ddot here)
    rate = bounded_gamma_dddot(g_dot, gd_dot, dS_dg, dS_dgd)
    h = 1e-6
    S_p, _, _ = bound_gamma_ddot(
        1.0 + 0.99 * np.sin(0.7 * (t + h) + 0.3), 3.0 * np.sin(1.3 * (t + h)), p
    )
    S_m, _, _ = bound_gamma_ddot(
        1.0 + 0.99 * np.sin(0.7 * (t - h) + 0.3), 3.0 * np.sin(1.3 * (t - h)), p
    )
    fd = (S_p - S_m) / (2 * h)
    smooth = np.abs(g) > 1e-3  # the fade switches sides where g changes sign
    assert np.allclose(rate[smooth], fd[smooth], atol=1e-4)


def test_on_time_term_pulls_gamma_to_the_clock_and_its_rate_is_in_gamma_dddot():
    """schedule = "on_time": gamma_ddot = -b (gamma_dot - 1 + sigma(gamma - t)); a lone agent
    2 s behind the clock catches up at no more than 1 + catch_up_max, without overshoot
    (k_t = b / 4: critically damped), and tcpf_step's gamma_dddot is the time derivative of
    its gamma_ddot (checked by central differences along the way)."""
    from gcs.control.paths import PathSet, waypoints_curve
    from gcs.control.tcpf import FleetParams, tcpf_step

    one = np.ones(1)
    tc = TCParams(b=2.0, alpha_scale=0.0, schedule_gain=0.5, catch_up_max=1.0)
    p = FleetParams(
        mass=one, f_max=one * 30, k_x=one * 6, k_v=one * 4.5, k_R=one * 4, psi_d=one * 0, tc=tc
    )
    path = PathSet([waypoints_curve([[0, 0, 1], [2, 0, 1.5], [3, 2, 2]])], 20.0)
    x, v, R = np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3)), np.eye(3)[None]
    dt, gamma, gd = 1e-3, np.array([0.0]), np.array([1.0])
    t0 = 2.0
    rows = []
    for k in range(12000):
        t = t0 + k * dt
        out = tcpf_step(
            path.evaluate(gamma),
            p,
            x,
            v,
            R,
            gd,
            np.zeros(1),
            np.zeros(1),
            np.ones(1, bool),
            schedule_error=gamma - t,
        )
        rows.append((float(gamma[0] - t), float(gd[0]), out.gamma_ddot[0], out.gamma_dddot[0]))
        gamma, gd = integrate_gamma(gamma, gd, out.gamma_ddot, dt, tc)
    lag, speed, g_dd, g_ddd = map(np.array, zip(*rows, strict=True))
    assert lag[0] == -2.0 and abs(lag[-1]) < 0.02  # back on the clock within 12 s
    assert lag.max() < 1e-3  # no overshoot: never ahead of the clock
    assert speed.max() <= 2.0 + 1e-9  # at most 1 + catch_up_max
    fd = (g_dd[2:] - g_dd[:-2]) / (2 * dt)
    assert np.allclose(g_ddd[1:-1], fd, rtol=5e-3, atol=1e-4)
    # relative (the paper): no pull to the clock at all
    rel = gamma_ddot(np.ones(1), np.zeros(1), np.zeros(1), np.zeros(1), TCParams(), 1.0, -2 * one)
    assert rel[0] == 0.0
