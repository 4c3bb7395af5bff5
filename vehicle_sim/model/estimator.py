"""What the autopilot's state estimator reports, against the true state (NED), batched.

``truth``: the state itself. ``ekf2``: PX4 v1.16's EKF2 on its SIH quadrotor, as measured
against SIH's ground truth (HIL_STATE_QUATERNION) in flight, with EKF2's noise parameters
matched to SIH's sensors (``gcs run --px4`` sets them): the position estimate is off by a
slowly wandering error of 5-6 cm per axis (correlation time ~1.2 s) and the velocity estimate
by 7-12 cm/s (~1.3 s), and the two errors are not each other's derivative (the position is
pulled towards GNSS while the velocity carries the accelerometer's errors): on PX4 the rate of
the position estimate and the velocity estimate differ by 0.08-0.14 m/s (std over 0.5 s).
The velocity error is a first-order Gauss-Markov process,

    e(t + dt) = phi e(t) + sigma sqrt(1 - phi^2) w,   phi = exp(-dt / tau),  w ~ N(0, 1),

stationary with standard deviation sigma and correlation time tau. The position error is
smooth, as EKF2's output predictor makes it: a first-order lag (tau_p) of such a process u of
correlation time tau_u, d e_p / dt = (u - e_p) / tau_p, whose variance sigma_u^2 tau_u /
(tau_u + tau_p) sets sigma_u for the sigma_p asked. Seeded, so that a simulation is
reproducible.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vehicle_sim.model.params import QuadParams

__all__ = ["EstimatorModel", "POS_DRIVE_TAU_S"]

POS_DRIVE_TAU_S = 0.3
"""Correlation time of the process that drives the position error, s (its smoothness)."""
DRAWS_AHEAD = 64
"""Steps of noise each vehicle's generator draws at once: the same numbers as one draw a step
(a generator's normals come in order whatever the size asked), at a tenth of the calls."""

Array = NDArray[np.float64]


class EstimatorModel:
    """Estimate errors of N vehicles: position (3, N) m and velocity (3, N) m/s, NED."""

    def __init__(self, params: list[QuadParams], seeds: list[int]) -> None:
        n = len(params)
        self.on = np.array([p.estimator == "ekf2" for p in params])
        self._tp = np.array([p.estimator_pos_tau_s for p in params])
        self._tu = np.full(n, POS_DRIVE_TAU_S)
        sp = np.array([p.estimator_pos_sigma_m for p in params]).T
        # the drive u whose first-order lag has the standard deviation asked for
        self._su = sp * np.sqrt((self._tu + self._tp) / self._tu)
        self._sv = np.array([p.estimator_vel_sigma_mps for p in params]).T
        self._tv = np.array([p.estimator_vel_tau_s for p in params])
        self._rngs = [np.random.default_rng([s, 0x45F2]) for s in seeds]
        self._ahead = np.empty((0, 6, n))
        """The next steps' normals (steps, 6, N), drawn DRAWS_AHEAD at a time."""
        self._used = 0
        self.e_pos = np.zeros((3, n))
        self.e_vel = np.zeros((3, n))
        self._u = np.zeros((3, n))
        self._any = bool(self.on.any())
        self._factor_cache: dict[float, tuple[Array, Array, Array, Array, Array]] = {}
        if self._any:  # start from (about) the stationary distribution
            for _ in range(int(5 * max(self._tp.max(), self._tv.max()) / 0.01)):
                self.step(0.01)

    def _draw(self) -> Array:
        """The step's six normals of each vehicle (6, N), in each generator's order."""
        if self._used == len(self._ahead):
            self._ahead = np.stack([r.standard_normal((DRAWS_AHEAD, 6)) for r in self._rngs], 2)
            self._used = 0
        self._used += 1
        return self._ahead[self._used - 1]

    def _factors(self, dt: float) -> tuple[Array, Array, Array, Array, Array]:
        """phi and the drive's scale of each process for a step dt (made once per step size:
        gcs sim steps at one dt, vehicle-sim at multiples of its tick)."""
        f = self._factor_cache.get(dt)
        if f is None:
            fu, fv = np.exp(-dt / self._tu), np.exp(-dt / self._tv)
            fp = np.exp(-dt / self._tp)
            f = (fu, self._su * np.sqrt(1.0 - fu**2), fp, fv, self._sv * np.sqrt(1.0 - fv**2))
            self._factor_cache[dt] = f
        return f

    def step(self, dt: float) -> None:
        if not self._any:
            return
        w = self._draw()
        fu, su, fp, fv, sv = self._factors(dt)
        self._u = fu * self._u + su * w[:3]
        self.e_pos = (fp * self.e_pos + (1.0 - fp) * self._u) * self.on
        self.e_vel = (fv * self.e_vel + sv * w[3:]) * self.on

    def position(self, pos_ned: Array) -> Array:
        """Estimated positions (N, 3) from the true ones."""
        return pos_ned + self.e_pos.T if self._any else pos_ned

    def velocity(self, vel_ned: Array) -> Array:
        """Estimated velocities (N, 3) from the true ones."""
        return vel_ned + self.e_vel.T if self._any else vel_ned
