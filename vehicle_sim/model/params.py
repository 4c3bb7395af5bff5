"""Constants of one simulated quadrotor. Defaults follow PX4's SIH quadx airframe."""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs.vehicle_spec import (
    AUTOPILOTS,
    DEFAULT_AUTOPILOT,
    DEFAULT_ESTIMATOR,
    ESTIMATORS,
    FACT,
    GRAVITY,
    MOTORS,
    Autopilot,
    Estimator,
)

__all__ = ["AUTOPILOTS", "ESTIMATORS", "GRAVITY", "QuadParams", "BOOT_YAW_NED_RAD"]

BOOT_YAW_NED_RAD = 0.0
"""Heading at boot: PX4 SIH starts facing north whatever the mission (the take-off turns)."""


@dataclass(frozen=True)
class QuadParams:
    """One vehicle. Units are SI; frames are NED / FRD."""

    mass_kg: float = float(FACT["mass_kg"].default)  # total mass, kg (gcs.vehicle_spec)
    inertia_kg_m2: tuple[float, float, float] = (0.025, 0.025, 0.030)  # diag(Ixx, Iyy, Izz), kg m^2
    roll_arm_m: float = 0.2  # roll moment arm of each rotor's thrust, m (SIH_L_ROLL)
    pitch_arm_m: float = 0.2  # pitch moment arm, m (SIH_L_PITCH)
    motor_max_thrust_n: float = float(FACT["max_thrust_n"].default) / MOTORS  # one rotor, N
    motor_tau_s: float = 0.05  # rotor thrust first-order time constant, s
    yaw_moment_coeff_m: float = (
        0.02  # reaction torque / thrust of one rotor, m (SIH: 0.1 N m / 5 N)
    )
    # the keys a mission and vehicle-sim set, with gcs.vehicle_spec's defaults:
    autopilot: Autopilot = DEFAULT_AUTOPILOT  # inner loop model, see vehicle_sim.model.quadrotor
    autopilot_tau_s: float = float(FACT["autopilot_tau_s"].default)  # first_order, s
    command_delay_s: float = float(FACT["command_delay_s"].default)  # before the inner loop, s
    drag_n_s_per_m: float = float(FACT["drag_n_s_per_m"].default)  # F = -c v (SIH_KDV)
    angular_damping_n_m_s: float = 0.025  # aerodynamic moment -k omega, N m/(rad/s) (SIH_KDW)
    # PX4 v1.16's multicopter rate controller, in its normalized torque units (1 = the
    # allocator's full differential), with PX4's default gains:
    rate_p: tuple[float, float, float] = (0.15, 0.15, 0.2)  # MC_ROLLRATE_P, PITCHRATE_P, YAWRATE_P
    rate_i: tuple[float, float, float] = (0.2, 0.2, 0.1)  # MC_*RATE_I, 1/s
    rate_d: tuple[float, float, float] = (0.003, 0.003, 0.0)  # MC_*RATE_D, s
    rate_i_limit: tuple[float, float, float] = field(default=(0.3, 0.3, 0.3))  # MC_*_INT_LIM
    yaw_torque_cutoff_hz: float = 2.0  # low-pass on the yaw torque setpoint (MC_YAW_TQ_CUTOFF)
    gyro_cutoff_hz: float = 40.0  # gyro low-pass before the rate controller (IMU_GYRO_CUTOFF)
    dgyro_cutoff_hz: float = 30.0  # low-pass on the angular acceleration for D (IMU_DGYRO_CUTOFF)
    mpc_thr_hover: float = 0.5  # the hover throttle the autopilot reports (PX4's default), 0..1
    # the state estimate the autopilot reports (vehicle_sim.model.estimator), NED axes:
    estimator: Estimator = DEFAULT_ESTIMATOR  # "truth", or errors like PX4 EKF2's on SIH
    estimator_pos_sigma_m: tuple[float, float, float] = (0.06, 0.05, 0.06)  # position error, m
    estimator_pos_tau_s: float = 1.2  # its correlation time, s
    estimator_vel_sigma_mps: tuple[float, float, float] = (0.10, 0.07, 0.08)  # velocity error
    estimator_vel_tau_s: float = 1.3  # its correlation time, s

    @property
    def max_thrust_n(self) -> float:
        """All four rotors at full command, N."""
        return MOTORS * self.motor_max_thrust_n

    @property
    def hover_throttle(self) -> float:
        """Normalized thrust that truly holds the weight (thrust is linear in u, as SIH's with
        THR_MDL_FAC 0): 0.490 for SIH's 1 kg and 20 N, where PX4 reports MPC_THR_HOVER 0.5."""
        return self.mass_kg * GRAVITY / self.max_thrust_n
