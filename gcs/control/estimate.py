"""A velocity consistent with the position estimate (not in the paper), batched.

Eqs 2 and 3 take e_v as the rate of e_x: the PD structure of A (eq 7) and the Lyapunov
function (40) assume that the velocity fed back is the derivative of the position fed back.
An autopilot's estimator need not deliver that. PX4's EKF2 corrects its position towards GNSS
between fusions while its velocity carries its own errors: on PX4 SIH the position estimate's
rate and the velocity estimate differ by 0.05-0.3 m/s for seconds at a time (docs/results.md,
"Flying PX4").
Fed back as they are, a velocity that says "moving" while the position stands still is met by
k_x e_x = k_v v: a steady offset of k_v/k_x times the inconsistency, which eq 29 then reads as
lag. The complementary estimate

    v_c = v + b_hat,   b_hat = low-pass over tau of (dx/dt - v)

keeps the velocity estimate's fast content and takes the slow content from the position, so
that v_c integrates to x. With consistent data (``gcs sim``) b_hat is of the order of a dt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.control.so3 import Array

__all__ = ["VelocityBlend", "blend_velocity", "RENEWAL_S"]

RENEWAL_S = 0.2
"""A position unchanged for longer than this is a standstill, not a sample yet to be renewed
(estimators publish at 30 Hz or more), s."""


@dataclass(frozen=True)
class VelocityBlend:
    """Per vehicle: the correction b_hat (N, 3), m/s, the last position and velocity samples it
    saw and the time accumulated since that sample changed."""

    b_hat: Array
    x_prev: Array | None
    v_prev: Array | None
    dt_acc: Array

    @staticmethod
    def start(n: int) -> VelocityBlend:
        return VelocityBlend(np.zeros((n, 3)), None, None, np.zeros(n))


def blend_velocity(
    s: VelocityBlend, x: Array, v: Array, dt: float, tau_s: float
) -> tuple[Array, VelocityBlend]:
    """v_c and the new state after one control interval dt. ``tau_s`` <= 0: v as it is.

    A position that did not change since the previous step is a sample that has not been
    renewed (the estimator publishes at its own rate): its interval is carried to the next
    new sample rather than read as a standstill, for up to RENEWAL_S: a vehicle standing on
    the ground reports the very same position for ever, and must not keep a stale b_hat (it
    would read as motion and hide the touchdown). The position's rate over an interval is
    compared with the mean of the velocities at its ends (the trapezoid), which agree to
    O(dt^2) for consistent data, where the end velocity alone is off by a dt / 2.
    """
    if tau_s <= 0.0:
        return v, s
    if s.x_prev is None or s.v_prev is None:
        return v, VelocityBlend(s.b_hat, x.copy(), v.copy(), np.zeros(len(x)))
    dt_acc = s.dt_acc + dt
    new = ((x != s.x_prev).any(axis=1) | (dt_acc >= RENEWAL_S)) & (dt_acc > 0.0)
    rate = (x - s.x_prev) / np.maximum(dt_acc, 1e-9)[:, None]
    k = 1.0 - np.exp(-dt_acc / tau_s)
    innovation = rate - 0.5 * (v + s.v_prev) - s.b_hat
    b_hat = np.where(new[:, None], s.b_hat + k[:, None] * innovation, s.b_hat)
    x_prev = np.where(new[:, None], x, s.x_prev)
    v_prev = np.where(new[:, None], v, s.v_prev)
    return v + b_hat, VelocityBlend(b_hat, x_prev, v_prev, np.where(new, 0.0, dt_acc))
