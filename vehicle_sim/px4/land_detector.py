"""PX4 v1.16's multicopter land detector, batched over vehicles, time passed in.

What EXTENDED_SYS_STATE's landed state says, and what the commander's auto-disarm and the
onboard position controller's idling on the ground act on. As PX4 decides it (no distance
sensor, so the close-to-ground check is skipped):

* ground contact: low thrust (the thrust setpoint at most MPC_THR_MIN + 0.3 (MPC_THR_HOVER -
  MPC_THR_MIN)), no horizontal movement (|v_xy| <= LNDMC_XY_VEL_MAX) and no vertical movement
  (|v_z| < LNDMC_Z_VEL_MAX, 2.5 times that once landed); with climb-rate control (Hold, Land,
  Takeoff) only while a descent is commanded;
* maybe landed: ground contact held for its hysteresis, minimum thrust (at most
  MPC_MANTHR_MIN + 0.01 without climb-rate control, MPC_THR_MIN + 0.1 (hover - min) with it)
  and no rotation (|omega_xy| <= LNDMC_ROT_MAX, 2.5 times that once landed);
* landed: maybe landed held for its hysteresis. Each hysteresis is LNDMC_TRIG_TIME / 3 from
  false to true and immediate back; a disarmed vehicle is always landed.

A vehicle that sits on the ground while its controller still asks for most of the hover
thrust is therefore never detected landed, on PX4 as here: the ground service ramps the thrust
to zero at touchdown (gcs.fleet.controller).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["LandDetectorParams", "LandDetector"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class LandDetectorParams:
    thr_min: float = 0.12  # MPC_THR_MIN
    manthr_min: float = 0.08  # MPC_MANTHR_MIN
    z_vel_max_mps: float = 0.25  # LNDMC_Z_VEL_MAX
    xy_vel_max_mps: float = 1.5  # LNDMC_XY_VEL_MAX
    rot_max_deg_s: float = 20.0  # LNDMC_ROT_MAX
    trig_time_s: float = 1.0  # LNDMC_TRIG_TIME


class _Hysteresis:
    """PX4's systemlib::Hysteresis with a delay from false to true only."""

    def __init__(self, n: int, delay_s: float) -> None:
        self.delay = delay_s
        self.state = np.ones(n, dtype=bool)  # PX4 starts landed
        self._since = np.full(n, np.nan)
        """When the input turned true while the state was false (NaN: not pending)."""

    def clear(self) -> None:
        """An update with every input false while no state is true: nothing pending."""
        self._since.fill(np.nan)

    def update(self, value: BoolArray, t: float) -> BoolArray:
        start = value & ~self.state & np.isnan(self._since)
        since = np.where(start, t, self._since)
        since = np.where(value, since, np.nan)
        self.state = np.where(value, self.state | (t - since >= self.delay), False)
        self._since = np.where(self.state, np.nan, since)
        return self.state


class LandDetector:
    def __init__(self, n: int, p: LandDetectorParams = LandDetectorParams()) -> None:
        self.p = p
        h = p.trig_time_s / 3.0
        self._contact = _Hysteresis(n, h)
        self._maybe = _Hysteresis(n, h)
        self._landed = _Hysteresis(n, h)
        self.landed = np.ones(n, dtype=bool)

    def update(
        self,
        t: float,
        armed: BoolArray,
        thrust_sp: Array,
        hover: Array,
        vel_ned: Array,
        rates_frd: Array,
        climb_rate_control: BoolArray,
        descending: BoolArray,
    ) -> BoolArray:
        """One update from the thrust setpoint (0..1), the estimated velocity (N, 3) and body
        rates (N, 3); returns the landed state. PX4 v1.16 runs it at each vehicle_local_position
        (EKF2's rate, with a 50 ms backup schedule), as the commander tick does here."""
        p = self.p
        landed = self._landed.state
        low = thrust_sp <= p.thr_min + (hover - p.thr_min) * 0.3
        if (
            np.count_nonzero(armed) == len(armed)
            and not np.count_nonzero(low)
            and not (np.count_nonzero(self._contact.state) or np.count_nonzero(self._maybe.state))
            and not np.count_nonzero(landed)
        ):
            # the usual case in flight: armed, no thrust low enough for ground contact, none
            # of the three states true; every input below is then false
            for h in (self._contact, self._maybe, self._landed):
                h.clear()
            return self.landed
        widen = np.where(landed, 2.5, 1.0)
        vz_ok = np.abs(vel_ned[:, 2]) < p.z_vel_max_mps * widen
        vxy_ok = np.hypot(vel_ned[:, 0], vel_ned[:, 1]) <= p.xy_vel_max_mps
        contact_now = low & np.where(climb_rate_control, descending | landed, True)
        contact = self._contact.update(~armed | (contact_now & vxy_ok & vz_ok), t)
        min_thr = np.where(
            climb_rate_control,
            p.thr_min + (hover - p.thr_min) * 0.1,
            p.manthr_min + 0.01,
        )
        still = np.hypot(rates_frd[:, 0], rates_frd[:, 1]) <= np.deg2rad(p.rot_max_deg_s) * widen
        maybe = self._maybe.update(~armed | ((thrust_sp <= min_thr) & still & contact), t)
        self.landed = self._landed.update(~armed | maybe, t)
        return self.landed
