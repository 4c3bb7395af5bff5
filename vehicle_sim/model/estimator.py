"""What the autopilot's state estimator reports, against the true state (NED), batched.

``truth``: the state itself. ``ekf2``: PX4 v1.16's EKF2 on its SIH quadrotor, as measured
against SIH's ground truth (HIL_STATE_QUATERNION) in flight, with EKF2's noise parameters
matched to SIH's sensors (``gcs run --px4`` sets them): the position estimate is off by a
slowly wandering error of 5-6 cm per axis (correlation time ~1.2 s) and the velocity estimate
by 8-12 cm/s (~1.3 s), and the two errors are not each other's derivative: the position is
pulled towards GNSS while the velocity carries the accelerometer's errors. Each is modelled
as an independent first-order Gauss-Markov process,

    e(t + dt) = phi e(t) + sigma sqrt(1 - phi^2) w,   phi = exp(-dt / tau),  w ~ N(0, 1),

which is stationary with standard deviation sigma and correlation time tau. Seeded, so that a
simulation is reproducible.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vehicle_sim.model.params import QuadParams

__all__ = ["EstimatorModel"]

Array = NDArray[np.float64]


class EstimatorModel:
    """Estimate errors of N vehicles: position (3, N) m and velocity (3, N) m/s, NED."""

    def __init__(self, params: list[QuadParams], seeds: list[int]) -> None:
        n = len(params)
        self.on = np.array([p.estimator == "ekf2" for p in params])
        self._sp = np.array([p.estimator_pos_sigma_m for p in params]).T
        self._sv = np.array([p.estimator_vel_sigma_mps for p in params]).T
        self._tp = np.array([p.estimator_pos_tau_s for p in params])
        self._tv = np.array([p.estimator_vel_tau_s for p in params])
        self._rngs = [np.random.default_rng([s, 0x45F2]) for s in seeds]
        self.e_pos = np.zeros((3, n))
        self.e_vel = np.zeros((3, n))
        if self.on.any():  # start from the stationary distribution
            w = self._draw()
            self.e_pos = self._sp * w[:3] * self.on
            self.e_vel = self._sv * w[3:] * self.on
        self._any = bool(self.on.any())

    def _draw(self) -> Array:
        return np.stack([r.standard_normal(6) for r in self._rngs], axis=1)

    def step(self, dt: float) -> None:
        if not self._any:
            return
        w = self._draw()
        fp, fv = np.exp(-dt / self._tp), np.exp(-dt / self._tv)
        self.e_pos = (fp * self.e_pos + self._sp * np.sqrt(1.0 - fp**2) * w[:3]) * self.on
        self.e_vel = (fv * self.e_vel + self._sv * np.sqrt(1.0 - fv**2) * w[3:]) * self.on

    def position(self, pos_ned: Array) -> Array:
        """Estimated positions (N, 3) from the true ones."""
        return pos_ned + self.e_pos.T if self._any else pos_ned

    def velocity(self, vel_ned: Array) -> Array:
        """Estimated velocities (N, 3) from the true ones."""
        return vel_ned + self.e_vel.T if self._any else vel_ned
