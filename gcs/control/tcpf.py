"""One TCPF control step for a whole fleet: eqs 27, 28 and 29 composed, batched.

The order of computation makes every term analytic:

1. tracking errors e_x, e_v from the reference at gamma (eqs 2, 3);
2. gamma_ddot from eq 29 (needs e_x, e_v only), smoothly bounded;
3. the reference acceleration a_r (uses gamma_ddot for the chain-rule reference), A (eq 7,
   less the force estimate d_hat of :mod:`gcs.control.disturbance`), the thrust f (eq 27,
   clipped) and the predicted acceleration v_dot = (f/m) b3 - g e3;
4. e_x_dot, e_v_dot and gamma_dddot (time derivative of eq 29 along the closed loop);
5. A_dot, omega_D (with the heading psi_d and its rate, :mod:`gcs.control.heading`) and the
   rate command omega_c (eq 28, yaw with a gain of its own).

Vehicles not in the coordinated phase (``coordinated`` False) keep gamma_ddot = 0: their gamma
runs as a clock, as during take-off and landing or in the ``clock`` baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gcs.control.coordination import (
    TCParams,
    alpha_bar,
    alpha_bar_rate,
    bound_gamma_ddot,
    bounded_gamma_dddot,
    gamma_ddot,
    schedule_term,
)
from gcs.control.keep_apart import KeepApartParams, keep_apart
from gcs.control.path_following import (
    E3,
    GRAVITY,
    PFOutput,
    Reference,
    attitude_and_rates,
    desired_frame_rate,
    reference_acceleration,
    reference_jerk,
    reference_velocity,
    thrust_vector,
)
from gcs.control.paths import PathDerivatives
from gcs.control.so3 import Array, clip

__all__ = ["FleetParams", "TCPFOutput", "tcpf_step", "VDotSource"]

VDotSource = Literal["attitude", "commanded"]


@dataclass(frozen=True)
class FleetParams:
    """Per-vehicle constants of the laws, each of shape (N,)."""

    mass: Array
    """m, kg."""
    f_max: Array
    """Largest total thrust, N."""
    k_x: Array
    """Position gain, N/m."""
    k_v: Array
    """Velocity gain, N s/m."""
    k_R: Array
    """Attitude gain of eq 28, 1/s (roll and pitch)."""
    psi_d: Array
    """Desired heading, rad, ENU (from +x towards +y)."""
    k_R_yaw: Array | None = None
    """Attitude gain of eq 28 about body z, 1/s (None: k_R, the paper's scalar gain)."""
    drag: Array | None = None
    """Linear drag coefficient fed forward in A, N per m/s (None: none, the paper's law)."""
    reference: Reference = "chain_rule"
    tc: TCParams = TCParams()
    keep_apart: KeepApartParams = KeepApartParams()
    """The braking barrier between vehicles (:mod:`gcs.control.keep_apart`; d_s 0: none)."""
    runs: int = 1
    """The arrays hold this many fleets of one mission laid end to end (gcs sweep's batch);
    only the keep-apart barrier looks across vehicles, and only within a fleet."""
    v_dot: VDotSource = "attitude"
    """Which v_dot enters e_v_dot in dA/dt (eq 28's omega_D): "attitude", (f/m) b3 - g e3
    with the measured b3 (DESIGN.md, exact along the true dynamics), or "commanded",
    A/m - g e3 (the acceleration A asks for; equal when b3 = b3c). The measured b3 closes a
    second attitude loop of gain k_v/m through omega_D, which a delay of 30 ms between state
    and command already destabilizes with a PX4-like rate loop; "commanded" keeps it out and
    flies through 50 ms (docs/results.md)."""


@dataclass(frozen=True)
class TCPFOutput:
    pf: PFOutput
    gamma_ddot: Array
    """Eq 29 (after bounds), 1/s; zero for uncoordinated vehicles."""
    gamma_dddot: Array
    """Its time derivative along the closed loop, used for the chain-rule feedforward."""
    alpha_bar: Array
    """alpha_bar_i of eq 29 (before the scale s_alpha)."""
    kept_apart: NDArray[np.bool_]
    """(N,) bool: the keep-apart barrier changed this vehicle's A at this step."""


@dataclass(frozen=True)
class _Eq29:
    """Eq 29 at one step: alpha_bar_i, the value it uses (low-passed or not), the bounded
    gamma_ddot with its bound's partials, and the consensus terms, which its rate along the
    closed loop (gamma_dddot, for the chain-rule feedforward of eq 28) needs again."""

    tc: TCParams
    a_bar: Array
    a_used: Array
    filtered: bool
    g_dd: Array
    dS_dg: Array
    dS_dgd: Array
    L_gamma_dot: Array
    coord: NDArray[np.bool_]
    consensus_scale: Array | float
    schedule_error: Array | None

    @classmethod
    def of(
        cls,
        ref: PathDerivatives,
        p: FleetParams,
        e_x: Array,
        e_v: Array,
        gamma_dot: Array,
        L_gamma: Array,
        L_gamma_dot: Array,
        coord: NDArray[np.bool_],
        alpha_filtered: Array | None,
        consensus_scale: Array | float,
        schedule_error: Array | None,
    ) -> _Eq29:
        """gamma_ddot, smoothly bounded (0 for vehicles not in the coordinated phase)."""
        tc = p.tc
        a_bar = alpha_bar(ref, e_x, e_v, p.k_x, p.mass, tc.c1)
        filtered = tc.alpha_filter_s > 0.0 and alpha_filtered is not None
        a_used = alpha_filtered if filtered and alpha_filtered is not None else a_bar
        g = gamma_ddot(gamma_dot, L_gamma, L_gamma_dot, a_used, tc, consensus_scale, schedule_error)
        g_dd, dS_dg, dS_dgd = bound_gamma_ddot(gamma_dot, np.where(coord, g, 0.0), tc)
        return cls(
            tc, a_bar, a_used, filtered, g_dd, dS_dg, dS_dgd, L_gamma_dot, coord,
            consensus_scale, schedule_error,
        )  # fmt: skip

    def gamma_dddot(
        self,
        ref: PathDerivatives,
        p: FleetParams,
        gamma_dot: Array,
        e_x: Array,
        e_v: Array,
        e_x_dot: Array,
        e_v_dot: Array,
    ) -> Array:
        """d/dt of the bounded gamma_ddot along the closed loop, with the rate of the
        alpha_bar it used (of the low-passed one, or along the loop). The -d (L gamma_ddot)
        part is left out: neighbours do not share their gamma_ddot."""
        tc = self.tc
        if self.filtered:
            a_bar_dot = (self.a_bar - self.a_used) / tc.alpha_filter_s
        else:
            a_bar_dot = alpha_bar_rate(
                ref, gamma_dot, e_x, e_v, e_x_dot, e_v_dot, p.k_x, p.mass, tc.c1
            )
        _, sigma_rate = schedule_term(self.schedule_error, tc)
        g_raw_dot = (
            -tc.b * (self.g_dd + sigma_rate * (gamma_dot - 1.0))
            - tc.a * self.consensus_scale**2 * self.L_gamma_dot
            - tc.alpha_scale * a_bar_dot
        )
        g_ddd = bounded_gamma_dddot(g_raw_dot, self.g_dd, self.dS_dg, self.dS_dgd)
        return np.where(self.coord, g_ddd, 0.0)


def tcpf_step(
    ref: PathDerivatives,
    p: FleetParams,
    x: Array,
    v: Array,
    R: Array,
    gamma_dot: Array,
    L_gamma: Array,
    L_gamma_dot: Array,
    coordinated: NDArray[np.bool_] | Array,
    alpha_filtered: Array | None = None,
    consensus_scale: Array | float = 1.0,
    d_hat: Array | None = None,
    d_hat_dot: Array | None = None,
    heading: tuple[Array, Array] | None = None,
    schedule_error: Array | None = None,
    keep_apart_of: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None,
) -> TCPFOutput:
    """Thrust and body-rate commands and gamma_ddot for N vehicles (ENU / FLU).

    ``L_gamma`` and ``L_gamma_dot`` are (L gamma)_i and (L gamma_dot)_i from each agent's view
    (:func:`gcs.control.coordination.laplacian_term`). With ``tc.alpha_filter_s`` > 0,
    ``alpha_filtered`` is the low-passed alpha_bar that eq 29 uses (state kept by the caller,
    advanced with :func:`gcs.control.coordination.filter_alpha`). ``consensus_scale`` is the
    delay factor s_i of :func:`gcs.control.coordination.delay_scale` (1: none). ``d_hat``
    (N, 3) is the steady force estimate, N, and ``d_hat_dot`` its rate where it is known
    (the integral's -k_i e_x; None: taken as constant in A_dot). ``heading`` = (psi_d,
    psi_d_dot) overrides the constant ``p.psi_d``. ``schedule_error`` is gamma - t for the
    on-time schedule (:func:`gcs.control.coordination.schedule_term`; None: relative).
    ``keep_apart_of`` = (filtered, present) turns on the keep-apart barrier of
    ``p.keep_apart`` for the ``filtered`` vehicles against every ``present`` one (None: off):
    the fleet controller keeps away from every vehicle but the lost, whose position it no
    longer knows (a held one, out of the graph but answering, is kept away from).
    """
    coord = np.asarray(coordinated, dtype=bool)
    # 1. tracking errors (the velocity error needs only gamma_dot)
    v_r = reference_velocity(ref, gamma_dot, p.reference)
    e_x = ref.x_d - x
    e_v = v_r - v
    # 2. eq 29
    eq29 = _Eq29.of(
        ref, p, e_x, e_v, gamma_dot, L_gamma, L_gamma_dot, coord, alpha_filtered,
        consensus_scale, schedule_error,
    )  # fmt: skip
    g_dd = eq29.g_dd
    # 3. eq 7 and eq 27
    a_r = reference_acceleration(ref, gamma_dot, g_dd, p.reference)
    thrust = _Thrust.of(e_x, e_v, a_r, v_r, x, v, R, p, d_hat, keep_apart_of)
    A = thrust.A
    # 4. error rates and the rate of eq 29
    e_x_dot = ref.x_d1 * gamma_dot[:, None] - v
    if p.reference == "literal":
        e_v_dot = ref.x_d2 * gamma_dot[:, None] - thrust.v_dot
    else:
        e_v_dot = a_r - thrust.v_dot
    g_ddd = eq29.gamma_dddot(ref, p, gamma_dot, e_x, e_v, e_x_dot, e_v_dot)
    # 5. eq 28
    a_r_dot = reference_jerk(ref, gamma_dot, g_dd, g_ddd, p.reference)
    A_dot = _thrust_vector_rate(ref, p, gamma_dot, a_r, a_r_dot, e_x_dot, e_v_dot, d_hat_dot)
    psi_d, psi_d_dot = heading if heading is not None else (p.psi_d, np.zeros_like(p.psi_d))
    R_c, omega_D, guarded = desired_frame_rate(A, A_dot, psi_d, psi_d_dot)
    e_R, psi_val, omega_c = attitude_and_rates(R, R_c, omega_D, p.k_R, p.k_R_yaw)
    pf = PFOutput(
        f=thrust.f,
        omega_c=omega_c,
        e_x=e_x,
        e_v=e_v,
        e_R=e_R,
        psi=psi_val,
        A=A,
        A_dot=A_dot,
        omega_D=omega_D,
        thrust_clipped=thrust.clipped,
        a_guarded=guarded,
    )
    return TCPFOutput(
        pf=pf, gamma_ddot=g_dd, gamma_dddot=g_ddd, alpha_bar=eq29.a_bar, kept_apart=thrust.kept
    )


@dataclass(frozen=True)
class _Thrust:
    """Eq 7 and eq 27 at one step: the thrust vector A (the force estimate taken off, the
    keep-apart barrier applied), the thrust f along the body's b3 within [0, f_max], and the
    acceleration v_dot that the error rates take."""

    A: Array
    f: Array
    clipped: NDArray[np.bool_]
    kept: NDArray[np.bool_]
    v_dot: Array

    @classmethod
    def of(
        cls,
        e_x: Array,
        e_v: Array,
        a_r: Array,
        v_r: Array,
        x: Array,
        v: Array,
        R: Array,
        p: FleetParams,
        d_hat: Array | None,
        keep_apart_of: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None,
    ) -> _Thrust:
        A = thrust_vector(e_x, e_v, a_r, p.mass, p.k_x, p.k_v, p.drag, v_r)
        if d_hat is not None:
            A = A - d_hat
        kept = np.zeros(len(A), dtype=bool)
        if keep_apart_of is not None and p.keep_apart.on:
            A, kept = _keep_apart(A, x, v, p, d_hat, *keep_apart_of)
        b3 = R[:, :, 2]
        f_raw = np.einsum("ni,ni->n", A, b3)
        f = clip(f_raw, 0.0, p.f_max)
        clipped = (f_raw < 0.0) | (f_raw > p.f_max)
        return cls(A, f, clipped, kept, _acceleration(A, f, b3, v, p, d_hat))


def _acceleration(
    A: Array, f: Array, b3: Array, v: Array, p: FleetParams, d_hat: Array | None
) -> Array:
    """v_dot for the error rates: the commanded A / m - g e3, or the thrust f b3 actually sent;
    the forces beside thrust and gravity act on the vehicle too: the drag (-c v, of which A
    holds the feedforward c v_r) and the estimate d_hat."""
    if p.v_dot == "commanded":
        v_dot = A / p.mass[:, None] - GRAVITY * E3
    else:
        v_dot = (f / p.mass)[:, None] * b3 - GRAVITY * E3
    if p.drag is not None:
        v_dot = v_dot - (p.drag / p.mass)[:, None] * v
    if d_hat is not None:
        v_dot = v_dot + d_hat / p.mass[:, None]
    return v_dot


def _thrust_vector_rate(
    ref: PathDerivatives,
    p: FleetParams,
    gamma_dot: Array,
    a_r: Array,
    a_r_dot: Array,
    e_x_dot: Array,
    e_v_dot: Array,
    d_hat_dot: Array | None,
) -> Array:
    """A_dot of eq 28: k_x e_x' + k_v e_v' + m a_r', the drag feedforward's rate, less the
    force estimate's rate where it is known."""
    A_dot = p.k_x[:, None] * e_x_dot + p.k_v[:, None] * e_v_dot + p.mass[:, None] * a_r_dot
    if p.drag is not None:
        # d(c v_r)/dt: a_r for the chain rule (v_r = x_d' gamma_dot), x_d'' gamma_dot for literal
        v_r_dot = ref.x_d2 * gamma_dot[:, None] if p.reference == "literal" else a_r
        A_dot = A_dot + p.drag[:, None] * v_r_dot
    if d_hat_dot is not None:
        A_dot = A_dot - d_hat_dot
    return A_dot


def _keep_apart(
    A: Array,
    x: Array,
    v: Array,
    p: FleetParams,
    d_hat: Array | None,
    filtered: NDArray[np.bool_],
    present: NDArray[np.bool_],
) -> tuple[Array, NDArray[np.bool_]]:
    """A with the keep-apart barrier applied to the acceleration it asks for:
    m a = A + d_hat - m g e3 - c v (the forces of eq 27's model, d_hat the force taken up)."""
    m = p.mass[:, None]
    force = A if d_hat is None else A + d_hat
    if p.drag is not None:
        force = force - p.drag[:, None] * v
    a_c = force / m - GRAVITY * E3
    expected = np.where(filtered[:, None], a_c, 0.0)
    a_kept, kept = keep_apart(a_c, x, v, p.keep_apart, filtered, present, expected, p.runs)
    return A + m * (a_kept - a_c), kept
