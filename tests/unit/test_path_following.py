"""The path-following law (eqs 7, 12, 27, 28): zero errors on the path, hover thrust, and the
analytic omega_D and A_dot against finite differences along a closed-loop trajectory."""

import numpy as np
import pytest

from gcs.control.coordination import TCParams
from gcs.control.path_following import GRAVITY, desired_frame, desired_frame_rate
from gcs.control.paths import PathSet, waypoints_curve
from gcs.control.so3 import expm_so3, rotation_z
from gcs.control.tcpf import FleetParams, tcpf_step


def params(reference="chain_rule", **tc) -> FleetParams:
    one = np.ones(1)
    return FleetParams(
        mass=one * 1.2,
        f_max=one * 30.0,
        k_x=one * 6.0,
        k_v=one * 4.5,
        k_R=one * 4.0,
        psi_d=one * 0.3,
        reference=reference,
        tc=TCParams(**tc),
    )


PATH = PathSet([waypoints_curve([[0, 0, 1], [2, 0, 1.5], [3, 2, 2], [1, 3, 1.5]])], 8.0)


def test_hover_on_path_needs_mg_and_has_zero_errors():
    p = params()
    ref = PATH.evaluate(np.zeros(1))  # at rest at the path start
    R = rotation_z(np.array([0.3]))
    out = tcpf_step(
        ref, p, ref.x_d, np.zeros((1, 3)), R, np.ones(1), np.zeros(1), np.zeros(1), np.ones(1, bool)
    )
    assert np.isclose(out.pf.f[0], 1.2 * GRAVITY)
    assert np.allclose(out.pf.e_x, 0) and np.allclose(out.pf.e_v, 0)
    assert np.allclose(out.pf.e_R, 0, atol=1e-12) and np.isclose(out.pf.psi[0], 0.0)
    assert np.allclose(out.pf.omega_c, 0, atol=1e-12)


def test_attitude_error_vanishes_when_R_equals_Rc():
    rng = np.random.default_rng(3)
    p = params()
    for _ in range(10):
        g = np.array([rng.uniform(0.5, 7.5)])
        ref = PATH.evaluate(g)
        x = ref.x_d + rng.normal(scale=0.3, size=(1, 3))
        v = rng.normal(scale=0.5, size=(1, 3))
        gd = np.array([rng.uniform(0.5, 1.5)])
        first = tcpf_step(
            ref, p, x, v, np.eye(3)[None], gd, np.zeros(1), np.zeros(1), np.ones(1, bool)
        )
        R_c, _ = desired_frame(first.pf.A, p.psi_d)
        out = tcpf_step(ref, p, x, v, R_c, gd, np.zeros(1), np.zeros(1), np.ones(1, bool))
        assert np.allclose(out.pf.e_R, 0.0, atol=1e-12)
        assert np.isclose(out.pf.f[0], np.linalg.norm(out.pf.A[0]))  # thrust along b3D
        assert np.allclose(out.pf.omega_c, out.pf.omega_D, atol=1e-9)


def test_omega_D_matches_finite_differences_of_R_c():
    """hat(omega_D) = R_c^T dR_c/dt for a smooth A(t) and heading psi(t)."""

    def A_of(t):
        return np.array([[2 * np.sin(t), 1.5 * np.cos(0.7 * t), 9.0 + np.sin(2 * t)]])

    def A_dot_of(t):
        return np.array([[2 * np.cos(t), -1.05 * np.sin(0.7 * t), 2 * np.cos(2 * t)]])

    for t in np.linspace(0.0, 5.0, 9):
        psi_d, psi_dot = np.array([0.2 * t]), np.array([0.2])
        R_c, omega_D, _ = desired_frame_rate(A_of(t), A_dot_of(t), psi_d, psi_dot)
        h = 1e-6
        Rp, _ = desired_frame(A_of(t + h), psi_d + 0.2 * h)
        Rm, _ = desired_frame(A_of(t - h), psi_d - 0.2 * h)
        S = R_c[0].T @ (Rp[0] - Rm[0]) / (2 * h)
        assert np.allclose(S, -S.T, atol=1e-6)
        assert np.allclose([S[2, 1], S[0, 2], S[1, 0]], omega_D[0], atol=1e-6)


@pytest.mark.parametrize("forces", [False, True])
@pytest.mark.parametrize("reference", ["literal", "chain_rule"])
def test_A_dot_matches_finite_differences_along_closed_loop(reference, forces):
    """Fly one ideal vehicle with eq 29 running (no neighbours) and compare dA/dt. With
    ``forces`` the vehicle also feels a linear drag -c v and a steady force d, and the law
    feeds c v_r forward and knows d_hat = d (gcs.control.disturbance)."""
    import dataclasses

    p = params(reference, a=0.0, b=2.0, c1=0.5, alpha_scale=2.0)
    c, d = (1.0, np.array([[0.4, -0.3, 0.2]])) if forces else (0.0, np.zeros((1, 3)))
    if forces:
        p = dataclasses.replace(p, drag=np.array([c]))
    dt = 2e-5
    x = np.array([[0.5, -0.4, 1.3]])
    v = np.array([[0.2, 0.1, 0.0]])
    R = expm_so3(np.array([[0.1, -0.05, 0.3]]))
    gamma, gd = np.array([1.0]), np.array([1.0])
    As, Adots = [], []
    for _ in range(400):
        ref = PATH.evaluate(gamma)
        out = tcpf_step(ref, p, x, v, R, gd, np.zeros(1), np.zeros(1), np.ones(1, bool), d_hat=d)
        As.append(out.pf.A[0])
        Adots.append(out.pf.A_dot[0])
        f, w = out.pf.f, out.pf.omega_c
        v_dot = (f[:, None] * R[:, :, 2] - c * v + d) / p.mass[:, None] - GRAVITY * np.array(
            [0, 0, 1.0]
        )
        x = x + v * dt + 0.5 * v_dot * dt**2
        v = v + v_dot * dt
        R = R @ expm_so3(w * dt)
        gamma = gamma + gd * dt + 0.5 * out.gamma_ddot * dt**2
        gd = gd + out.gamma_ddot * dt
    A = np.array(As)
    fd = (A[2:] - A[:-2]) / (2 * dt)
    Ad = np.array(Adots)[1:-1]
    assert np.max(np.abs(fd - Ad)) < 1e-2 * (1 + np.abs(Ad).max())


def test_commanded_v_dot_agrees_with_the_attitude_one_on_the_desired_frame():
    """v_dot = A/m - g e3 ("commanded") equals (f/m) b3 - g e3 ("attitude") when b3 = b3c,
    so dA/dt and omega_D agree there; off it, only "attitude" feeds the measured b3 back."""
    import dataclasses

    p_att = params("chain_rule", a=0.0, b=2.0, c1=0.5, alpha_scale=2.0)
    p_cmd = dataclasses.replace(p_att, v_dot="commanded")
    x, v = np.array([[0.5, -0.4, 1.3]]), np.array([[0.2, 0.1, 0.0]])
    gd, ref = np.array([1.0]), PATH.evaluate(np.array([1.0]))

    def step(p, R):
        return tcpf_step(ref, p, x, v, R, gd, np.zeros(1), np.zeros(1), np.ones(1, bool))

    R_c, _ = desired_frame(step(p_att, np.eye(3)[None]).pf.A, p_att.psi_d)
    on_att, on_cmd = step(p_att, R_c), step(p_cmd, R_c)
    assert np.allclose(on_att.pf.A_dot, on_cmd.pf.A_dot, atol=1e-9)
    assert np.allclose(on_att.pf.omega_c, on_cmd.pf.omega_c, atol=1e-9)
    tilted = R_c @ expm_so3(np.array([[0.2, 0.0, 0.0]]))
    off_att, off_cmd = step(p_att, tilted), step(p_cmd, tilted)
    assert np.allclose(off_cmd.pf.A_dot, on_cmd.pf.A_dot, atol=1e-9)  # b3 does not enter
    assert not np.allclose(off_att.pf.A_dot, on_att.pf.A_dot, atol=1e-3)
