"""PX4's commander for one simulated vehicle: arming, flight modes, offboard and its failsafe.

Pure logic with time passed in. Command results are MAV_RESULT values. Semantics follow PX4:

* the pre-arm checks pass SIM_PREARM_T after boot (PX4's EKF2 aligning), except in OFFBOARD
  without a setpoint stream; arming is accepted on the ground when they pass, else
  TEMPORARILY_REJECTED ("resolve system health failures first"); disarming in the air is
  denied unless forced (21196);
* OFFBOARD while disarmed is ACCEPTED even without a setpoint stream (PX4 v1.16 shows OFFBOARD
  in its heartbeat then, and refuses to arm until setpoints stream); while armed it is entered
  only while a stream is running (the newest setpoint under 0.5 s old, as a > 2 Hz stream
  keeps it), else TEMPORARILY_REJECTED;
* every SET_ATTITUDE_TARGET counts as proof of life, but acts only in OFFBOARD;
* setpoints absent for COM_OF_LOSS_T in OFFBOARD: failsafe to Hold (COM_OBL_ACT = 1; then Land
  after SIM_OBL_LAND_T) or straight to Land (COM_OBL_ACT = 0);
* Takeoff climbs to MIS_TAKEOFF_ALT above home, then holds; Land descends at MPC_LAND_SPEED;
  an armed vehicle on the ground disarms COM_DISARM_LAND after a landing, or COM_DISARM_PRFLT
  after arming if it never took off.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.px4_modes import HOLD, LAND, OFFBOARD, SUPPORTED, TAKEOFF, FlightMode
from vehicle_sim.px4.params import ParamTable

__all__ = ["Commander", "Result", "FORCE_DISARM"]

FORCE_DISARM = 21196.0


class Result:
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


@dataclass
class Setpoint:
    t: float
    rates_frd: NDArray[np.float64]
    thrust: float
    attitude_q: NDArray[np.float64] | None = None  # attitude setpoint (w, x, y, z) if used


@dataclass
class Commander:
    params: ParamTable
    home_ned: NDArray[np.float64]
    armed: bool = False
    mode: FlightMode = HOLD
    setpoint: Setpoint | None = None
    target_ned: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    target_vel_ned: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    yaw_target: float = 0.0
    failsafe: str = ""
    """Why the commander last left OFFBOARD on its own ("" if it has not)."""
    events: list[str] = field(default_factory=list)
    """What PX4's console would say, each at its time (s of this simulator's clock)."""
    _recent: deque[float] = field(default_factory=lambda: deque(maxlen=8))
    _failsafe_hold_since: float | None = None
    _landed_since: float | None = None
    _airborne: bool = False

    # ------------------------------------------------------------------ commands
    def ready_to_arm(self, t: float) -> bool:
        """PX4's pre-arm checks: the estimator has aligned, and OFFBOARD has its setpoints."""
        if t < self.params["SIM_PREARM_T"]:
            return False
        return not (self.mode == OFFBOARD and not self.stream_running(t))

    def arm(self, arm: bool, force: bool, landed: bool, t: float) -> int:
        if arm:
            if self.armed:
                return Result.ACCEPTED
            if not landed:
                return Result.DENIED
            if not self.ready_to_arm(t):
                return Result.TEMPORARILY_REJECTED
            self.armed = True
            self._landed_since = t
            self.events.append(f"armed at {t:.2f} s")
            return Result.ACCEPTED
        if not self.armed:
            return Result.ACCEPTED
        if not landed and not force:
            return Result.DENIED
        self.armed = False
        self.events.append(f"disarmed at {t:.2f} s")
        return Result.ACCEPTED

    def set_mode(self, mode: FlightMode, t: float, pos_ned: NDArray[np.float64], yaw: float) -> int:
        if mode not in SUPPORTED:
            return Result.UNSUPPORTED
        if mode == OFFBOARD and self.armed and not self.stream_running(t):
            return Result.TEMPORARILY_REJECTED
        self._enter(mode, t, pos_ned, yaw)
        return Result.ACCEPTED

    def _enter(self, mode: FlightMode, t: float, pos_ned: NDArray[np.float64], yaw: float) -> None:
        if mode != self.mode:
            self.events.append(f"mode {self.mode.name} -> {mode.name} at {t:.2f} s")
        self.mode = mode
        self.target_vel_ned = np.zeros(3)
        self.yaw_target = yaw
        if mode == HOLD:
            self.target_ned = pos_ned.copy()
        elif mode == TAKEOFF:
            self.target_ned = np.array(
                [pos_ned[0], pos_ned[1], self.home_ned[2] - self.params["MIS_TAKEOFF_ALT"]]
            )
        elif mode == LAND:
            self.target_ned = pos_ned.copy()
        if mode != OFFBOARD:
            self._failsafe_hold_since = None

    def on_setpoint(self, sp: Setpoint) -> None:
        """A valid SET_ATTITUDE_TARGET: proof of life, and the command while in OFFBOARD."""
        self.setpoint = sp
        self._recent.append(sp.t)

    def stream_running(self, t: float) -> bool:
        return bool(self._recent) and t - self._recent[-1] <= 0.5

    # ---------------------------------------------------------------- the clock
    @property
    def timer_running(self) -> bool:
        """Whether :meth:`update` can change anything while the vehicle is disarmed on the
        ground: only the failsafe Hold's timer (which lands) runs there."""
        return self.armed or self._failsafe_hold_since is not None

    def update(self, t: float, pos_ned: NDArray[np.float64], yaw: float, landed: bool) -> None:
        """Timers: offboard loss, failsafe hold -> land, takeoff done, land -> disarm."""
        p = self.params
        if self.mode == OFFBOARD and self.armed:  # disarmed, OFFBOARD just waits for setpoints
            last = self.setpoint.t if self.setpoint else -np.inf
            if t - last > p["COM_OF_LOSS_T"]:
                self.failsafe = "offboard setpoints lost"
                self.events.append(f"failsafe: no setpoint for {t - last:.3f} s, at {t:.2f} s")
                if int(p["COM_OBL_ACT"]) == 1:
                    self._enter(HOLD, t, pos_ned, yaw)
                    self._failsafe_hold_since = t
                else:
                    self._enter(LAND, t, pos_ned, yaw)
        elif self.mode == HOLD and self._failsafe_hold_since is not None:
            if t - self._failsafe_hold_since >= p["SIM_OBL_LAND_T"]:
                self._enter(LAND, t, pos_ned, yaw)
        elif self.mode == TAKEOFF and abs(pos_ned[2] - self.target_ned[2]) < 0.1:
            self._enter(HOLD, t, pos_ned, yaw)
        if self.mode == LAND and not landed:
            # descend at MPC_LAND_SPEED, the target moving with the vehicle
            self.target_ned = np.array([self.target_ned[0], self.target_ned[1], pos_ned[2] + 0.5])
            self.target_vel_ned = np.array([0.0, 0.0, p["MPC_LAND_SPEED"]])
        if not landed:
            self._airborne = True
            self._landed_since = None
        elif self.armed:
            if self._landed_since is None:
                self._landed_since = t
            # PX4: COM_DISARM_LAND after a landing, COM_DISARM_PRFLT if it never took off
            delay = p["COM_DISARM_LAND"] if self._airborne else p["COM_DISARM_PRFLT"]
            if delay >= 0 and t - self._landed_since >= delay:
                self.armed = False
                self._airborne = False
                self.events.append(f"auto-disarmed on the ground at {t:.2f} s")

    @property
    def offboard(self) -> bool:
        return self.mode == OFFBOARD

    @property
    def position_controlled(self) -> bool:
        """Hold, Takeoff and Land fly on the onboard position controller."""
        return self.mode in (HOLD, TAKEOFF, LAND)
