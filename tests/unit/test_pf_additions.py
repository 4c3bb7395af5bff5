"""What the path-following law adds to the paper, checked on its own: the yaw gain of eq 28,
the heading turn, the force estimate (observer and integral) and the velocity made consistent
with the position estimate. The drag feedforward's A_dot is checked against finite
differences in tests/unit/test_path_following.py."""

from __future__ import annotations

import numpy as np

from gcs.control.disturbance import DisturbanceParams, DisturbanceState, disturbance_step
from gcs.control.estimate import VelocityBlend, blend_velocity
from gcs.control.heading import heading_turn, wrap_angle
from gcs.control.path_following import GRAVITY, attitude_and_rates
from gcs.control.paths import timing_law
from gcs.control.so3 import expm_so3, rotation_z

E3 = np.array([0.0, 0.0, 1.0])


def test_yaw_gain_acts_on_the_body_z_component_only():
    R = expm_so3(np.array([[0.1, -0.2, 0.4]]))
    R_c = np.eye(3)[None]
    zero = np.zeros((1, 3))
    e_R, _, w_same = attitude_and_rates(R, R_c, zero, np.array([4.0]))
    _, _, w_yaw = attitude_and_rates(R, R_c, zero, np.array([4.0]), np.array([0.5]))
    assert np.allclose(w_yaw[0, :2], w_same[0, :2])
    assert np.isclose(w_yaw[0, 2], -2 * 0.5 * e_R[0, 2])
    assert np.isclose(w_same[0, 2], -2 * 4.0 * e_R[0, 2])
    # Psi_dot = e_R . omega~ = -2 e_R^T K_R e_R < 0 for the diagonal gain
    assert float(e_R[0] @ w_yaw[0]) < 0.0


def test_heading_turns_rest_to_rest_the_short_way_round():
    law = timing_law("septic")
    psi0, psim = np.array([np.pi / 2, 3.0]), np.array([0.0, -3.0])
    a, b = -3.0, 0.0
    p, r = heading_turn(psi0, psim, a, a, b, law)
    assert np.allclose(p, psi0) and np.allclose(r, 0.0)
    p, r = heading_turn(psi0, psim, b, a, b, law)
    assert np.allclose(wrap_angle(p - psim), 0.0) and np.allclose(r, 0.0)
    # the second turns through +-pi (0.28 rad), not back across zero (6 rad)
    mid, _ = heading_turn(psi0, psim, -1.5, a, b, law)
    assert abs(wrap_angle(mid[1] - np.pi)) < 0.15
    for t in np.linspace(-2.9, -0.1, 8):
        h = 1e-6
        fd = wrap_angle(
            heading_turn(psi0, psim, t + h, a, b, law)[0]
            - heading_turn(psi0, psim, t - h, a, b, law)[0]
        ) / (2 * h)
        assert np.allclose(heading_turn(psi0, psim, t, a, b, law)[1], fd, atol=1e-5)


def hover_with_force(kind: str, force: np.ndarray, seconds: float = 8.0) -> np.ndarray:
    """A point mass held by eq 27's thrust vector (ideal attitude) against a steady force;
    returns e_x at the end."""
    p = DisturbanceParams(kind=kind, tau_s=0.5, k_i=3.0, max_n=5.0)
    m, k_x, k_v, dt = 1.0, 6.0, 4.5, 0.01
    x, v = np.zeros((1, 3)), np.zeros((1, 3))
    s = DisturbanceState.zeros(1)
    f_prev, b3_prev = np.array([m * GRAVITY]), E3[None].copy()
    yes = np.ones(1, bool)
    for _ in range(int(seconds / dt)):
        e_x = -x
        s = disturbance_step(s, p, dt, yes, ~yes, np.array([m]), v, e_x, f_prev, b3_prev)
        A = k_x * e_x - k_v * v + m * GRAVITY * E3 - s.d_hat
        f_prev = np.linalg.norm(A, axis=1)
        b3_prev = A / f_prev[:, None]
        a = (A + force) / m - GRAVITY * E3
        x, v = x + v * dt + 0.5 * a * dt**2, v + a * dt
    return -x


def test_a_steady_force_leaves_no_steady_error_with_an_estimate():
    force = np.array([[1.5, -1.0, 0.5]])
    without = hover_with_force("none", force)
    assert np.allclose(without, -force / 6.0, atol=1e-3)  # e_x = -F / k_x (eq 27 alone)
    for kind in ("observer", "integral"):
        assert np.abs(hover_with_force(kind, force)).max() < 5e-3, kind


def test_the_estimate_is_bounded_reset_on_the_ground_and_frozen_in_touchdown():
    p = DisturbanceParams(kind="integral", k_i=3.0, max_n=1.0)
    s = DisturbanceState.zeros(2)
    yes, no = np.array([True, True]), np.array([False, False])
    e_x = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    args = (np.ones(2), np.zeros((2, 3)), e_x, np.full(2, GRAVITY), np.tile(E3, (2, 1)))
    for _ in range(100):
        s = disturbance_step(s, p, 0.1, yes, no, *args)
    assert np.allclose(np.linalg.norm(s.d_hat, axis=1), 1.0)  # the bound
    frozen = disturbance_step(s, p, 0.1, yes, np.array([True, False]), *args)
    assert np.allclose(frozen.d_hat[0], s.d_hat[0])
    reset = disturbance_step(s, p, 0.1, np.array([False, True]), no, *args)
    assert np.allclose(reset.d_hat[0], 0.0) and np.allclose(reset.inner[0], 0.0)


def test_blended_velocity_follows_the_position_where_the_velocity_is_biased():
    dt, tau = 0.01, 0.5
    s = VelocityBlend.start(1)
    t = np.arange(0.0, 5.0, dt)
    x_true = np.stack([np.sin(t), 0.5 * t, np.zeros_like(t)], axis=1)
    v_true = np.stack([np.cos(t), 0.5 + 0 * t, np.zeros_like(t)], axis=1)
    bias = np.array([0.2, -0.1, 0.05])
    out = []
    for k in range(len(t)):
        x = x_true[k][None]
        if k % 3 == 2:  # a sample that was not renewed: the estimator is slower than the loop
            x = x_true[k - 1][None]
        v_c, s = blend_velocity(s, x, v_true[k][None] + bias, dt, tau)
        out.append(v_c[0])
    late = np.array(out)[t > 3.0] - v_true[t > 3.0]
    assert np.abs(late).max() < 0.02  # the bias is gone
    # consistent data: nothing to correct
    s = VelocityBlend.start(1)
    for k in range(len(t)):
        v_c, s = blend_velocity(s, x_true[k][None], v_true[k][None], dt, tau)
    assert np.abs(s.b_hat).max() < 1e-4


def test_blended_velocity_forgets_its_correction_when_the_vehicle_stands_still():
    """On the ground the position repeats exactly: after RENEWAL_S that is a standstill, and
    b_hat decays instead of freezing (a frozen one would read as motion and hide the
    touchdown)."""
    s = VelocityBlend(np.array([[0.0, 0.0, -0.3]]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1))
    still = np.zeros((1, 3))
    for _ in range(300):  # 3 s at 100 Hz
        v_c, s = blend_velocity(s, still, still, 0.01, 0.5)
    assert np.abs(v_c).max() < 0.01


def test_heading_of_reads_the_body_x_axis():
    from gcs.control.heading import heading_of

    assert np.allclose(heading_of(rotation_z(np.array([0.3, -2.0]))), [0.3, -2.0])
