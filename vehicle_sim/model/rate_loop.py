"""PX4 v1.16's multicopter rate controller and control allocator, batched over N vehicles
(the ``rate_loop`` inner loop of vehicle_sim.model.quadrotor), FRD body.

The rate controller (MC_*RATE_P/I/D on gyro rates low-passed at IMU_GYRO_CUTOFF, D on the
angular acceleration low-passed at IMU_DGYRO_CUTOFF, PX4's integral anti-windup and limit, the
yaw torque low-passed at MC_YAW_TQ_CUTOFF) gives normalized torques; the control allocator's
normalized quad-X matrix turns them and the collective thrust into motor commands u_i in
[0, 1] (torque scaled down when the motors saturate, collective giving way first). I/O-free:
the step size is passed in.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vehicle_sim.model.params import QuadParams
from vehicle_sim.model.rotation import mat_rows

Array = NDArray[np.float64]

__all__ = ["RateLoop", "sih_allocation"]

# PX4's control allocator for its quad-X airframe (CA_ROTOR* of airframe 10040), normalized as
# ControlAllocationPseudoInverse does (roll and pitch by the same scale, yaw by its largest
# entry, thrust by the mean): u_i = T + sum_k _PX4_MIX[i, k] tau_k for normalized torques.
_PX4_MIX = np.array(
    [
        [-np.sqrt(0.5), np.sqrt(0.5), 1.0],
        [np.sqrt(0.5), -np.sqrt(0.5), 1.0],
        [np.sqrt(0.5), np.sqrt(0.5), -1.0],
        [-np.sqrt(0.5), -np.sqrt(0.5), -1.0],
    ]
)

_INV_400_DEG = 1.0 / np.deg2rad(400.0)
"""PX4's integral anti-windup scale: the rate error at which the integral stops, 1/(rad/s)."""


def _lowpass_gain(cutoff_hz: Array, dt: float) -> Array:
    """The gain k of one step y += k (x - y) of a first-order low-pass at cutoff_hz (PX4's are
    second order at these cutoffs; the phase lag at the loop's frequencies is what matters)."""
    return np.asarray(1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt))


class RateLoop:
    """The rate controllers of N vehicles: their gains, filters and integrals."""

    def __init__(self, params: list[QuadParams]) -> None:
        n = len(params)
        self.t_rotor_max = np.array([p.motor_max_thrust_n for p in params])
        self.kp = np.array([p.rate_p for p in params]).T
        self.ki = np.array([p.rate_i for p in params]).T
        self.kd = np.array([p.rate_d for p in params]).T
        self.i_lim = np.array([p.rate_i_limit for p in params]).T
        self._f_yaw_tq = np.array([p.yaw_torque_cutoff_hz for p in params])
        self._f_gyro = np.array([p.gyro_cutoff_hz for p in params])
        self._f_dgyro = np.array([p.dgyro_cutoff_hz for p in params])
        self.integral = np.zeros((3, n))
        """The rate integral, normalized torque (frozen and reset on the ground)."""
        self.gyro_f = np.zeros((3, n))
        """Gyro rates low-passed as PX4's IMU_GYRO_CUTOFF, rad/s."""
        self.dgyro_f = np.zeros((3, n))
        """Angular acceleration low-passed as IMU_DGYRO_CUTOFF, rad/s^2."""
        self.yaw_tq = np.zeros(n)
        """Yaw torque setpoint after MC_YAW_TQ_CUTOFF's low-pass, normalized."""
        self._lp_cache: dict[float, tuple[Array, Array, Array]] = {}

    def residual(self) -> float:
        """The largest magnitude left in the filters and the integral (0 once run down)."""
        return max(
            float(np.abs(self.gyro_f).max()),
            float(np.abs(self.dgyro_f).max()),
            float(np.abs(self.yaw_tq).max()),
            float(np.abs(self.integral).max()),
        )

    def _gains(self, dt: float) -> tuple[Array, Array, Array]:
        """Gyro, angular-acceleration and yaw-torque low-pass gains for a step dt (computed once
        per step size: the physics steps at a fixed dt)."""
        cached = self._lp_cache.get(dt)
        if cached is None:
            cached = (
                _lowpass_gain(self._f_gyro, dt),
                _lowpass_gain(self._f_dgyro, dt),
                _lowpass_gain(self._f_yaw_tq, dt),
            )
            self._lp_cache[dt] = cached
        return cached

    def rotor_thrusts(
        self,
        rates_c: Array,
        thrust: Array,
        omega: Array,
        flying: NDArray[np.bool_],
        dt: float,
    ) -> Array:
        """One step of the rate controller and the allocator: rotor thrust targets (4, N), N,
        for commanded rates (3, N; rad/s FRD), collective thrust 0..1 (N,) and body rates.

        tau = P e + I - D domega_f/dt on the filtered gyro (normalized torque), the integral with
        PX4's anti-windup factor max(0, 1 - (e / 400 deg/s)^2) and limit, frozen on the ground
        (``flying`` false); the yaw torque low-passed; u = T + MIX tau; when u leaves [0, 1]
        the torque is scaled down to fit and the collective gives way first; rotor thrust
        T_MAX u.
        """
        k_gyro, k_dgyro, k_yaw = self._gains(dt)
        gyro_prev = self.gyro_f
        self.gyro_f = gyro_prev + k_gyro * (omega - gyro_prev)
        accel = (self.gyro_f - gyro_prev) / dt
        self.dgyro_f = self.dgyro_f + k_dgyro * (accel - self.dgyro_f)
        err = rates_c - self.gyro_f
        i_factor = np.maximum(0.0, 1.0 - (err * _INV_400_DEG) ** 2)
        integral = self.integral + i_factor * self.ki * err * dt
        integral = np.minimum(np.maximum(integral, -self.i_lim), self.i_lim)
        self.integral = np.where(flying, integral, 0.0)
        tau = self.kp * err + self.integral - self.kd * self.dgyro_f
        self.yaw_tq = self.yaw_tq + k_yaw * (tau[2] - self.yaw_tq)
        tau[2] = self.yaw_tq
        diff = mat_rows(_PX4_MIX, tau)  # (4, N): the torque part of the motor commands
        lo, hi = diff.min(axis=0), diff.max(axis=0)
        span = hi - lo
        scale = np.where(span > 1.0, 1.0 / np.maximum(span, 1e-9), 1.0)
        diff *= scale
        lo, hi = lo * scale, hi * scale
        base = np.minimum(np.maximum(thrust, -lo), 1.0 - hi)
        base = np.where(thrust <= 0.0, 0.0, base)
        u = np.minimum(np.maximum(base + diff, 0.0), 1.0)
        return u * self.t_rotor_max


def sih_allocation(p: QuadParams) -> Array:
    """[T, tau_x, tau_y, tau_z] = B [T1..T4] of SIH's quadrotor (FRD body, rotor thrusts in N).

    PX4's quad-X order: rotor 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right
    CW; roll L_ROLL (-T1 + T2 + T3 - T4), pitch L_PITCH (T1 - T2 + T3 - T4), yaw
    (Q_MAX / T_MAX) (T1 + T2 - T3 - T4).
    """
    roll = p.roll_arm_m * np.array([-1.0, 1.0, 1.0, -1.0])
    pitch = p.pitch_arm_m * np.array([1.0, -1.0, 1.0, -1.0])
    yaw = p.yaw_moment_coeff_m * np.array([1.0, 1.0, -1.0, -1.0])
    return np.stack([np.ones(4), roll, pitch, yaw])
