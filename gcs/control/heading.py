"""The desired heading psi_d(t) that fixes b1D in eq 7, and its rate for omega_D (eq 28).

The paper leaves b1D free; a heading psi_d (ENU, from +x towards +y) fixes it. A vehicle does
not start at the mission's heading: PX4 boots facing north (psi = 90 deg in ENU) whatever the
mission asks, and a vehicle placed by hand faces wherever it was put. A step in psi_d at the
start would ask the yaw loop for a half turn at once (e_R,z = 1 for a 90 deg error). Instead
the heading turns from the one measured at the start to the mission's over a window before
t = 0, along the same rest-to-rest timing law as the paths:

    psi_d(t) = psi_0 + wrap(psi_m - psi_0) s(tau),   tau = (t - t_a) / (t_b - t_a) in [0, 1]
    psi_d_dot = wrap(psi_m - psi_0) s'(tau) / (t_b - t_a)

so psi_d_dot (fed forward into omega_D) starts and ends at zero.
"""

from __future__ import annotations

import numpy as np

from gcs.control.paths import TimingLaw
from gcs.control.so3 import Array

__all__ = ["wrap_angle", "heading_of", "heading_turn"]


def wrap_angle(a: Array) -> Array:
    """Angle(s) wrapped into (-pi, pi]."""
    return np.asarray(np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi))


def heading_of(R: Array) -> Array:
    """ENU heading of the body x axis projected on the horizontal, rad; R is (N, 3, 3) ENU<-FLU."""
    return np.arctan2(R[:, 1, 0], R[:, 0, 0])


def heading_turn(
    psi_0: Array, psi_m: Array, t: float, t_a: float, t_b: float, law: TimingLaw
) -> tuple[Array, Array]:
    """psi_d(t) and psi_d_dot(t) for a rest-to-rest turn from psi_0 to psi_m over [t_a, t_b]."""
    delta = wrap_angle(np.asarray(psi_m) - np.asarray(psi_0))
    span = t_b - t_a
    if span <= 0.0:
        tau = 1.0 if t >= t_b else 0.0
        return psi_0 + delta * tau, np.zeros_like(delta)
    tau = min(max((t - t_a) / span, 0.0), 1.0)
    if tau in (0.0, 1.0):  # at rest before and after the turn: s = tau, s' = 0
        return wrap_angle(psi_0 + delta * tau), np.zeros_like(delta)
    c = law.coeffs
    s = float(np.polynomial.polynomial.polyval(tau, c))
    ds = float(np.polynomial.polynomial.polyval(tau, np.polynomial.polynomial.polyder(c)))
    return wrap_angle(psi_0 + delta * s), delta * ds / span
