"""The one conversion module: round trips and consistency between vectors and attitudes."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gcs.control.so3 import expm_so3, quat_to_rot, rot_to_quat
from gcs.frames import (
    GRAVITY,
    body_frd_to_ned,
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_ned_frd_to_enu_flu,
    rot_enu_flu_to_ned_frd,
    rot_ned_frd_to_enu_flu,
    thrust_newtons_to_normalized,
    thrust_normalized_to_newtons,
    yaw_enu_to_ned,
)

vec = arrays(np.float64, 3, elements=st.floats(-100.0, 100.0))
rotvec = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0))


@given(vec)
def test_position_round_trip(p):
    assert np.array_equal(ned_to_enu(enu_to_ned(p)), p)
    assert np.array_equal(enu_to_ned(np.array([1.0, 2.0, 3.0])), [2.0, 1.0, -3.0])


@given(vec)
def test_body_rates_round_trip(w):
    assert np.array_equal(frd_to_flu(flu_to_frd(w)), w)
    assert np.array_equal(flu_to_frd(np.array([1.0, 2.0, 3.0])), [1.0, -2.0, -3.0])


@given(rotvec, vec)
def test_attitude_conversion_agrees_with_vector_conversion(w, b_flu):
    R = expm_so3(w)
    Rn = rot_enu_flu_to_ned_frd(R)
    # a body vector mapped to the world gives the same world vector in either convention
    assert np.allclose(enu_to_ned(R @ b_flu), Rn @ flu_to_frd(b_flu), atol=1e-9)
    assert np.allclose(rot_ned_frd_to_enu_flu(Rn), R, atol=1e-12)
    q = rot_to_quat(R)
    qn = quat_enu_flu_to_ned_frd(q)
    assert np.allclose(quat_to_rot(qn), Rn, atol=1e-12)
    assert np.allclose(quat_to_rot(quat_ned_frd_to_enu_flu(qn)), R, atol=1e-12)


def test_level_north_facing_vehicle():
    """Facing north is yaw 90 deg in ENU and 0 in NED; level attitude maps to level."""
    R_enu = expm_so3(np.array([0.0, 0.0, np.pi / 2]))
    Rn = rot_enu_flu_to_ned_frd(R_enu)
    assert np.allclose(Rn, np.eye(3), atol=1e-12)
    assert np.isclose(yaw_enu_to_ned(np.pi / 2), 0.0)


def test_hover_thrust_is_mg():
    """With MPC_THR_HOVER = m g / f_max the hover command is m g newtons (and back)."""
    m, f_max = 1.0, 20.0
    hover = m * GRAVITY / f_max
    assert np.isclose(thrust_newtons_to_normalized(m * GRAVITY, m, hover), hover)
    assert np.isclose(thrust_normalized_to_newtons(hover, m, hover), m * GRAVITY)
    assert thrust_newtons_to_normalized(1e3, m, hover) == 1.0
    assert thrust_newtons_to_normalized(-1.0, m, hover) == 0.0


@given(rotvec, vec, vec)
def test_state_conversion_matches_the_general_maps(w, p, v):
    from gcs.frames import state_ned_to_enu

    R = expm_so3(w)
    q_ned = quat_enu_flu_to_ned_frd(rot_to_quat(R))
    x, vel, R_enu = state_ned_to_enu(enu_to_ned(p)[None], enu_to_ned(v)[None], q_ned[None])
    assert np.allclose(x[0], p) and np.allclose(vel[0], v)
    assert np.allclose(R_enu[0], R, atol=1e-12)


@given(rotvec, vec)
def test_one_body_vector_in_plain_floats_matches_the_rotation_matrix(w, v_frd):
    """The ground's per-sample FRD -> NED rotation (plain floats) against R(q) v."""
    q = rot_to_quat(expm_so3(w))
    got = body_frd_to_ned(tuple(q.tolist()), tuple(v_frd.tolist()))
    assert np.allclose(got, quat_to_rot(q) @ v_frd, rtol=0.0, atol=1e-12)
