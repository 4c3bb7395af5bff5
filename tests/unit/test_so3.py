"""SO(3) helpers: algebraic properties checked on random inputs."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gcs.control.so3 import (
    attitude_error,
    cross,
    expm_so3,
    hat,
    psi,
    quat_to_rot,
    rot_to_quat,
    vee,
)

vec = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0))


@given(vec, vec)
def test_hat_is_cross_product_and_vee_inverts_it(w, u):
    assert np.allclose(hat(w) @ u, np.cross(w, u))
    assert np.allclose(cross(w, u), np.cross(w, u))
    assert np.allclose(vee(hat(w)), w)
    assert np.allclose(hat(w), -hat(w).T)


@given(vec)
def test_exponential_is_a_rotation(w):
    R = expm_so3(w)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R @ w, w, atol=1e-9)  # the axis is fixed


@given(vec)
def test_attitude_error_and_psi(w):
    R = expm_so3(w)
    theta = min(np.linalg.norm(w) % (2 * np.pi), 2 * np.pi - np.linalg.norm(w) % (2 * np.pi))
    # Psi = 1 - cos(theta) in [0, 2]; |e_R| = sin(theta) (eqs 11, 12)
    assert np.isclose(psi(R), 1.0 - np.cos(theta), atol=1e-9)
    assert np.isclose(np.linalg.norm(attitude_error(R)), abs(np.sin(theta)), atol=1e-9)
    assert 0.0 <= psi(R) <= 2.0 + 1e-12


def test_zero_error_at_identity():
    assert np.allclose(attitude_error(np.eye(3)), 0.0)
    assert psi(np.eye(3)) == 0.0


@settings(max_examples=200)
@given(vec)
def test_quaternion_round_trip(w):
    R = expm_so3(w)
    q = rot_to_quat(R)
    assert np.isclose(np.linalg.norm(q), 1.0)
    assert q[0] >= 0.0
    assert np.allclose(quat_to_rot(q), R, atol=1e-12)


def test_psi_derivative_identity():
    """d/dt Psi(R~) = e_R . omega~ for R~' = R~ hat(omega~) (eq 13 up to the paper's factor)."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        R = expm_so3(rng.normal(size=3))
        w = rng.normal(size=3)
        h = 1e-6
        d = (psi(R @ expm_so3(w * h)) - psi(R @ expm_so3(-w * h))) / (2 * h)
        assert np.isclose(d, attitude_error(R) @ w, atol=1e-6)


def test_a_vehicles_numbers_are_the_same_bits_alone_and_in_any_batch():
    """gcs sweep flies runs side by side and reproduces each run alone bit for bit: the
    batched kernels must not round a row differently with the batch's size (BLAS's matrix
    products do, by an ulp, for some sizes)."""
    from gcs.control.so3 import dot

    rng = np.random.default_rng(3)
    q = rng.normal(size=(1024, 4))
    a, b = rng.normal(size=(1024, 3)), rng.normal(size=(1024, 3))
    R = quat_to_rot(q)
    whole = [quat_to_rot(q), rot_to_quat(R), cross(a, b), dot(a, b)]
    for n in (1, 2, 3, 5, 7, 9, 17, 100):
        rows = rng.choice(1024, size=n, replace=False)
        alone = [quat_to_rot(q[rows]), rot_to_quat(R[rows]), cross(a[rows], b[rows])]
        alone.append(dot(a[rows], b[rows]))
        for got, want in zip(alone, whole, strict=True):
            assert np.array_equal(got, want[rows]), n
