"""PX4's onboard controllers for the vehicles of one host, one commander tick at a time.

At each tick (vehicle_sim.host, 100 Hz): every commander's mode logic on its estimate, the land
detector, and the setpoints of the modes PX4 flies itself: take-off, hold and land by the
position controller, an offboard attitude setpoint by the attitude loop. Their body rates and
thrust go to the fleet's inner loops. Offboard body rates do not pass here: the host hands each
SET_ATTITUDE_TARGET to the fleet the moment it arrives.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.px4_modes import TAKEOFF
from vehicle_sim.instance import VehicleInstance
from vehicle_sim.model import QuadrotorFleet
from vehicle_sim.model.rotation import quat_to_rot, quat_yaw
from vehicle_sim.px4.land_detector import LandDetector, LandDetectorParams
from vehicle_sim.px4.position_control import attitude_rates, position_control

__all__ = ["Onboard", "DESCENT_MPS", "LAND_UNWIND_S"]

Array = NDArray[np.float64]

DESCENT_MPS = 1.1 * LandDetectorParams().z_vel_max_mps
"""A commanded descent the land detector counts as one (PX4: 1.1 LNDMC_Z_VEL_MAX), m/s."""
LAND_UNWIND_S = 1.0
"""Land mode on the ground: the thrust goes to zero over this time (see _land_unwind), s."""


class EstimateView(Protocol):
    """What the autopilots' estimators report (the host's view of its fleet), NED."""

    @property
    def pos_ned(self) -> Array: ...
    @property
    def vel_ned(self) -> Array: ...
    @property
    def q(self) -> Array: ...


class Onboard:
    def __init__(self, instances: list[VehicleInstance]) -> None:
        self.instances = instances
        n = len(instances)
        self.land_detector = LandDetector(n)
        self._stall_since = np.full(n, np.nan)

    def tick(self, t: float, view: EstimateView, fleet: QuadrotorFleet) -> None:
        """One commander tick at t on the estimate ``view``: arm state and commands to
        ``fleet``."""
        n = len(self.instances)
        pos = view.pos_ned  # the onboard controllers fly on the estimate
        armed = np.zeros(n, dtype=bool)
        landed = self._detect_landing(t, fleet)
        pc: list[int] = []  # rows the position controller flies
        idle: list[int] = []  # rows idling on the ground in a position-controlled mode
        att: list[int] = []  # rows on an offboard attitude setpoint
        for inst in self.instances:
            r, cm = inst.row, inst.commander
            cm.update(t, pos[r], quat_yaw(view.q[r]), bool(landed[r]))
            armed[r] = cm.armed
            if cm.position_controlled:
                (idle if landed[r] and cm.mode != TAKEOFF else pc).append(r)
            elif cm.offboard and cm.setpoint is not None and cm.setpoint.attitude_q is not None:
                att.append(r)
        fleet.set_armed(armed)
        if not (pc or idle or att):
            return  # offboard body rates only (the usual case in flight): nothing to command
        mask = np.zeros(n, dtype=bool)
        mask[pc + idle + att] = True
        rates = np.zeros((n, 3))
        thrust = np.zeros(n)
        if pc or att:
            R = quat_to_rot(view.q)
        if pc:
            cms = [self.instances[r].commander for r in pc]
            tvel = np.zeros((n, 3))
            tvel[pc] = [cm.target_vel_ned for cm in cms]
            rates[pc], thrust[pc] = position_control(
                pos[pc],
                view.vel_ned[pc],
                R[pc],
                np.array([cm.target_ned for cm in cms]),
                tvel[pc],
                np.array([cm.yaw_target for cm in cms]),
                np.array([self.instances[r].params["MPC_THR_HOVER"] for r in pc]),
            )
            is_pc = np.zeros(n, dtype=bool)
            is_pc[pc] = True
            thrust *= self._land_unwind(t, view.vel_ned, tvel, is_pc)
        if att:
            sps = [self.instances[r].commander.setpoint for r in att]
            R_des = quat_to_rot(np.array([sp.attitude_q for sp in sps]))  # type: ignore[union-attr]
            rates[att] = attitude_rates(R[att], R_des)
            thrust[att] = [sp.thrust for sp in sps]  # type: ignore[union-attr]
        fleet.command(t, rates, thrust, mask)

    def _land_unwind(self, t: float, vel: Array, tvel: Array, pc: NDArray[np.bool_]) -> Array:
        """Factor on the thrust of a vehicle that is asked to descend but does not (it is on
        the ground): PX4's velocity controller integrates its thrust down there, which is
        what lets its land detector see low thrust; here it ramps to zero over LAND_UNWIND_S."""
        stalled = pc & (tvel[:, 2] >= DESCENT_MPS) & (np.abs(vel[:, 2]) < 0.1)
        self._stall_since = np.where(
            stalled, np.where(np.isnan(self._stall_since), t, self._stall_since), np.nan
        )
        since = np.nan_to_num(t - self._stall_since, nan=0.0)
        return np.clip(1.0 - since / LAND_UNWIND_S, 0.0, 1.0)

    def _detect_landing(self, t: float, fleet: QuadrotorFleet) -> NDArray[np.bool_]:
        """PX4's land detector on what the autopilot knows: its thrust setpoint, estimate
        and gyro (vehicle_sim.px4.land_detector)."""
        cms = [inst.commander for inst in self.instances]
        return self.land_detector.update(
            t,
            np.array([cm.armed for cm in cms]),
            fleet.cmd_thrust,
            np.array([inst.params["MPC_THR_HOVER"] for inst in self.instances]),
            fleet.est_vel_ned,
            fleet.rates_frd,
            np.array([cm.position_controlled for cm in cms]),
            np.array([cm.target_vel_ned[2] >= DESCENT_MPS for cm in cms]),
        )
