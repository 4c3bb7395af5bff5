"""The state at the control instant from the newest sample, which is some time old.

The control law (eqs 7, 27-29) is written for the state x, v, R at the instant it runs. The
ground service has instead each vehicle's newest ODOMETRY, taken some milliseconds before: the
autopilot's estimator publishes on its own grid (PX4 SITL's EKF2 on SIH every 8 ms, its
ODOMETRY stream then 8 or 16 ms apart; vehicle-sim every 8 or 12 ms), and the sample waits on
the ground until the next control period. An age that alternates from one period to the next
reads as a tracking error that alternates: eq 29's alpha_bar then swings by a tenth from
period to period, and its mean slows gamma (measured in-process, square_swap at 250 Hz
physics: every vehicle 0.35 s late, against 0.00-0.01 s with the age accounted for).

Over that age the state is carried forward at constant velocity and body rates:

    x(t) = x_s + v_s a,    v(t) = v_s,    R(t) = R_s exp(S(omega_s) a)

with a the sample's age (bounded: an old sample is a lost link, not something to extrapolate).
"""

from __future__ import annotations

import numpy as np

from gcs.control.so3 import Array, clip, expm_so3

__all__ = ["predict_state", "MAX_PREDICTION_S"]

MAX_PREDICTION_S = 0.05
"""The longest age carried forward, s: a few estimator periods. Older samples are used as
they are (the real-time gate and the ODOMETRY-age hold deal with a late link)."""


def predict_state(x: Array, v: Array, R: Array, omega: Array, age_s: Array) -> tuple[Array, Array]:
    """x and R (ENU, body FLU) carried forward by age_s (N,) at the sample's velocity v (N, 3)
    and body rates omega (N, 3); returns (x, R) at the control instant."""
    a = clip(np.asarray(age_s, dtype=float), 0.0, MAX_PREDICTION_S)
    return x + v * a[:, None], R @ expm_so3(omega * a[:, None])
