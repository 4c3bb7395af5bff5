"""Path-following law on SO(3): eqs 2, 3, 7, 11, 12, 27 and 28 of the paper, batched.

All vectors are ENU (inertial, z up) and body FLU; shapes are (N, 3) and (N, 3, 3).

The desired frame D (eq 7) has b3D = A / |A| with

    A = k_x e_x + k_v e_v + m g e3 + m a_r,

and, since the paper only asks b1D to be orthonormal to b3D, a heading psi_d fixes it:
h = [cos psi_d, sin psi_d, 0], b2D = (b3D x h) / |b3D x h|, b1D = b2D x b3D.

Two references are offered (the paper's text is the ``literal`` one):

* ``literal``:    e_v = x_d' - v,         a_r = x_d''
* ``chain_rule``: e_v = x_d' gamma_dot - v,  a_r = x_d'' gamma_dot^2 + x_d' gamma_ddot

The literal e_v asks for full path speed even while gamma_dot < 1, so a vehicle whose virtual
time is slowed by coordination is still pushed at nominal speed; the chain-rule reference is the
true time derivative of x_d(gamma(t)). omega_D (eq 28, hat(omega_D) = R_c^T dR_c/dt) is computed
analytically from A_dot (DESIGN section 2) and tested against finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from gcs.control.paths import PathDerivatives
from gcs.control.so3 import Array, BoolArray, attitude_error, cross, dot, psi
from gcs.vehicle_spec import GRAVITY  # (one definition, shared with the vehicle model)

__all__ = [
    "Reference",
    "GRAVITY",
    "E3",
    "reference_velocity",
    "reference_acceleration",
    "thrust_vector",
    "desired_frame",
    "desired_frame_rate",
    "PFOutput",
]

Reference = Literal["literal", "chain_rule"]
E3 = np.array([0.0, 0.0, 1.0])
A_MIN = 1e-6  # below this |A| (assumption 8 violated), b3D falls back to e3


def reference_velocity(ref: PathDerivatives, gamma_dot: Array, variant: Reference) -> Array:
    """v_r of eq 3: x_d' (literal) or x_d' gamma_dot (chain rule); needs no gamma_ddot, so
    e_v is known before eq 29 gives it."""
    return ref.x_d1 if variant == "literal" else ref.x_d1 * gamma_dot[:, None]


def reference_acceleration(
    ref: PathDerivatives, gamma_dot: Array, gamma_ddot: Array, variant: Reference
) -> Array:
    """a_r of eq 7: x_d'' (literal) or x_d'' gamma_dot^2 + x_d' gamma_ddot (chain rule)."""
    if variant == "literal":
        return ref.x_d2
    return ref.x_d2 * gamma_dot[:, None] ** 2 + ref.x_d1 * gamma_ddot[:, None]


def reference_jerk(
    ref: PathDerivatives,
    gamma_dot: Array,
    gamma_ddot: Array,
    gamma_dddot: Array,
    variant: Reference,
) -> Array:
    """d a_r / dt for the chosen reference."""
    gd = gamma_dot[:, None]
    if variant == "literal":
        return ref.x_d3 * gd
    gdd = gamma_ddot[:, None]
    return ref.x_d3 * gd**3 + 3.0 * ref.x_d2 * gd * gdd + ref.x_d1 * gamma_dddot[:, None]


def thrust_vector(
    e_x: Array,
    e_v: Array,
    a_r: Array,
    mass: Array,
    k_x: Array,
    k_v: Array,
    drag: Array | None = None,
    v_r: Array | None = None,
) -> Array:
    """A = k_x e_x + k_v e_v + m g e3 + m a_r  (numerator of eq 7, bracket of eq 27).

    With a linear drag coefficient c (N per m/s; not in the paper) the term c v_r is added:
    the thrust that moves the vehicle along its reference against a drag -c v. Without it
    the drag of a vehicle at path speed is a force the law reads as an error (e_x ~ c v / k_x).
    """
    m = mass[:, None]
    A = k_x[:, None] * e_x + k_v[:, None] * e_v + m * GRAVITY * E3 + m * a_r
    if drag is not None and v_r is not None:
        A = A + drag[:, None] * v_r
    return A


def _heading(psi_d: Array) -> tuple[Array, Array]:
    """h = [cos psi_d, sin psi_d, 0] and dh/dpsi_d = [-sin psi_d, cos psi_d, 0]."""
    c, s = np.cos(psi_d), np.sin(psi_d)
    h = np.zeros(psi_d.shape + (3,))
    dh = np.zeros(psi_d.shape + (3,))
    h[..., 0] = dh[..., 1] = c
    h[..., 1] = s
    dh[..., 0] = -s
    return h, dh


def _unit_and_rate(n: Array, n_dot: Array) -> tuple[Array, Array, Array]:
    """n/|n| and its time derivative (n_dot - u (u . n_dot)) / |n|; also |n|."""
    norm = np.sqrt(dot(n, n))
    safe = np.maximum(norm, A_MIN)[:, None]
    u = n / safe
    u_dot = (n_dot - u * dot(u, n_dot)[:, None]) / safe
    return u, u_dot, norm


def desired_frame(A: Array, psi_d: Array) -> tuple[Array, BoolArray]:
    """R_c = [b1D, b2D, b3D] (eq 7 with the heading choice above) and a mask of |A| guards."""
    R_c, _, guarded = _frame_and_rate(A, np.zeros_like(A), psi_d, np.zeros_like(psi_d))
    return R_c, guarded


def desired_frame_rate(
    A: Array, A_dot: Array, psi_d: Array, psi_d_dot: Array
) -> tuple[Array, Array, BoolArray]:
    """R_c, omega_D with hat(omega_D) = R_c^T dR_c/dt (eq 28), and the |A| guard mask."""
    return _frame_and_rate(A, A_dot, psi_d, psi_d_dot)


def _frame_and_rate(
    A: Array, A_dot: Array, psi_d: Array, psi_d_dot: Array
) -> tuple[Array, Array, BoolArray]:
    b3, b3_dot, normA = _unit_and_rate(A, A_dot)
    guarded = normA < A_MIN
    if np.count_nonzero(guarded):
        b3 = np.where(guarded[:, None], E3, b3)
        b3_dot = np.where(guarded[:, None], 0.0, b3_dot)
    h, dh = _heading(psi_d)
    n = cross(b3, h)
    n_dot = cross(b3_dot, h) + cross(b3, dh * psi_d_dot[:, None])
    b2, b2_dot, _ = _unit_and_rate(n, n_dot)
    b1 = cross(b2, b3)
    b1_dot = cross(b2_dot, b3) + cross(b2, b3_dot)
    R_c = np.empty(b3.shape + (3,))
    R_c[..., 0], R_c[..., 1], R_c[..., 2] = b1, b2, b3
    # (R_c^T R_c_dot)_ij = b_i . b_j_dot ; vee reads entries (3,2), (1,3), (2,1)
    omega_D = np.empty_like(b3)
    omega_D[:, 0], omega_D[:, 1], omega_D[:, 2] = dot(b3, b2_dot), dot(b1, b3_dot), dot(b2, b1_dot)
    return R_c, omega_D, guarded


@dataclass(frozen=True)
class PFOutput:
    """One path-following step for N vehicles (ENU / FLU, SI units)."""

    f: Array
    """Total thrust command after clipping to [0, f_max] (eq 27), N; shape (N,)."""
    omega_c: Array
    """Body-rate command (eq 28), rad/s, body FLU; shape (N, 3)."""
    e_x: Array
    """Position error x_d - x (eq 2), m."""
    e_v: Array
    """Velocity error v_r - v (eq 3, per the reference variant), m/s."""
    e_R: Array
    """Attitude error 1/2 vee(R~ - R~^T) (eq 12)."""
    psi: Array
    """Psi(R~) (eq 11); shape (N,)."""
    A: Array
    """Thrust vector of eq 7 before normalization, N."""
    A_dot: Array
    """Its time derivative along the closed loop (used for omega_D), N/s."""
    omega_D: Array
    """Angular velocity of the desired frame in D (eq 28), rad/s."""
    thrust_clipped: BoolArray
    """True where eq 27 was outside [0, f_max]; shape (N,)."""
    a_guarded: BoolArray
    """True where |A| was below A_MIN (assumption 8); shape (N,)."""


def attitude_and_rates(
    R: Array, R_c: Array, omega_D: Array, k_R: Array, k_R_yaw: Array | None = None
) -> tuple[Array, Array, Array]:
    """R~ = R_c^T R, e_R (eq 12), Psi (eq 11), and omega_c = R~^T omega_D - 2 K_R e_R (eq 28).

    K_R = diag(k_R, k_R, k_R_yaw) in the body frame (k_R_yaw = k_R when not given: the paper's
    scalar gain). A yaw gain of its own matches the yaw loop to the autopilot's yaw-rate
    bandwidth, which on a quadrotor (yaw by rotor drag torque) is several times lower than that
    of roll and pitch. Psi_dot = e_R . omega~ = -2 e_R^T K_R e_R stays negative definite for any
    positive diagonal K_R, so the attitude part of the Lyapunov function (40) still decays, at
    a rate set by the smallest gain.
    """
    R_t = np.swapaxes(R_c, -1, -2) @ R
    e_R = attitude_error(R_t)
    gain = np.empty((len(k_R), 3))
    gain[:, :2] = k_R[:, None]
    gain[:, 2] = k_R if k_R_yaw is None else k_R_yaw
    omega_c = np.einsum("nji,nj->ni", R_t, omega_D) - 2.0 * gain * e_R
    return e_R, psi(R_t), omega_c
