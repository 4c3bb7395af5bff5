"""Constants of one simulated quadrotor. Defaults follow PX4's SIH quadx airframe."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

GRAVITY = 9.80665  # m/s^2, as PX4's CONSTANTS_ONE_G

Autopilot = Literal["ideal", "first_order", "rate_loop"]
AUTOPILOTS: tuple[str, ...] = ("ideal", "first_order", "rate_loop")


@dataclass(frozen=True)
class QuadParams:
    """One vehicle. Units are SI; frames are NED / FRD."""

    mass_kg: float = 1.0  # total mass, kg
    inertia_kg_m2: tuple[float, float, float] = (0.025, 0.025, 0.030)  # diag(Ixx, Iyy, Izz), kg m^2
    arm_length_m: float = 0.17  # centre to rotor, m (X layout, 45 deg arms)
    motor_max_thrust_n: float = 5.0  # one rotor at full command, N
    motor_tau_s: float = 0.05  # rotor thrust first-order time constant, s
    yaw_moment_coeff_m: float = (
        0.02  # reaction torque / thrust of one rotor, m (SIH: 0.1 N m / 5 N)
    )
    autopilot: Autopilot = "rate_loop"  # inner loop model, see vehicle_sim.model.quadrotor
    autopilot_tau_s: float = 0.05  # first_order: time constant of rates and thrust, s
    command_delay_s: float = 0.0  # pure delay of every command before the inner loop, s
    drag_n_s_per_m: float = 1.0  # linear drag F = -c v on the body, N/(m/s) (SIH_KDV)
    rate_p: tuple[float, float, float] = (20.0, 20.0, 8.0)  # rate loop P, (rad/s^2)/(rad/s)
    rate_i: tuple[float, float, float] = (8.0, 8.0, 4.0)  # rate loop I, (rad/s^2)/rad
    rate_d: tuple[float, float, float] = (0.25, 0.25, 0.0)  # rate loop D on measurement, s
    rate_i_limit: tuple[float, float, float] = field(default=(3.0, 3.0, 3.0))  # |integral|, rad/s

    @property
    def max_thrust_n(self) -> float:
        """All four rotors at full command, N."""
        return 4.0 * self.motor_max_thrust_n

    @property
    def hover_throttle(self) -> float:
        """Normalized thrust that holds the weight (PX4's MPC_THR_HOVER); thrust is linear in u."""
        return self.mass_kg * GRAVITY / self.max_thrust_n
