"""Touchdown: the end of a landing, no I/O. A landing vehicle that has stood still above its
descending reference for TOUCHDOWN_CONFIRM_S is on the ground while the reference goes on
down: LAND -> TOUCHDOWN, its thrust ramped from its value then to zero and its rates zero;
TOUCHDOWN -> DONE once the ramp is over and its autopilot says landed (or
LAND_DETECT_TIMEOUT_S later)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import Array
from gcs.control.tcpf import TCPFOutput
from gcs.fleet.phase import Phase

__all__ = ["Touchdown"]

_LAND, _DONE, _TOUCHDOWN = int(Phase.LAND), int(Phase.DONE), int(Phase.TOUCHDOWN)
TOUCHDOWN_GAP_M = 0.1
"""Touchdown: the vehicle is this far above its (descending) landing reference, m ..."""
TOUCHDOWN_CLIMB_MPS = -0.1
"""... and no longer descends (vertical speed above this, m/s) ..."""
TOUCHDOWN_STILL_MPS = 0.2
"""... or the landing line has ended and its speed is below this, m/s, ..."""
TOUCHDOWN_CONFIRM_S = 0.3
"""... for this long, s: it stands on the ground while the reference goes on down."""
TOUCHDOWN_RAMP_S = 1.0
"""The thrust is ramped from its value at touchdown to zero over this time, s."""
LAND_DETECT_TIMEOUT_S = 5.0
"""After the ramp, the autopilot's land detector is waited for at most this long, s."""


class Touchdown:
    def __init__(self, n: int, land_s: float) -> None:
        self.land_s = land_s
        """How long the landing line descends, s."""
        self.touchdown_s = np.full(n, np.nan)
        """Mission time at which each vehicle's touchdown began (NaN: not yet)."""
        self._stalled_since = np.full(n, np.nan)
        self._f_touchdown = np.zeros(n)

    def advance(
        self,
        t: float,
        phase: NDArray[np.int64],
        active: NDArray[np.bool_],
        x: Array,
        v: Array,
        landed: NDArray[np.bool_],
        z_ref: Callable[[], tuple[Array, Array]],
        f_prev: Array,
    ) -> None:
        """The phases (changed in place) at mission time t: ``z_ref()`` gives each vehicle's
        time on its landing line and the line's height there, ``f_prev`` the thrust it was
        last sent."""
        landing = active & (phase == _LAND)
        if landing.any():
            tau, z = z_ref()
            above = x[:, 2] - z > TOUCHDOWN_GAP_M
            # or the line has ended (an estimate whose height drifted may follow it below the
            # ground) and the vehicle stands still
            ended = (tau >= self.land_s) & (np.linalg.norm(v, axis=1) < TOUCHDOWN_STILL_MPS)
            stalled = landing & (above | ended) & (v[:, 2] > TOUCHDOWN_CLIMB_MPS)
            self._stalled_since = np.where(
                stalled, np.where(np.isnan(self._stalled_since), t, self._stalled_since), np.nan
            )
            down = stalled & (t - self._stalled_since >= TOUCHDOWN_CONFIRM_S)
            if down.any():
                phase[down] = _TOUCHDOWN
                self.touchdown_s[down] = t
                self._f_touchdown[down] = f_prev[down]
        touching = active & (phase == _TOUCHDOWN)
        if touching.any():
            since = t - self.touchdown_s
            ramped = since >= TOUCHDOWN_RAMP_S
            done = (
                touching & ramped & (landed | (since >= TOUCHDOWN_RAMP_S + LAND_DETECT_TIMEOUT_S))
            )
            phase[done] = _DONE

    def commands(self, t: float, phase: NDArray[np.int64], out: TCPFOutput) -> TCPFOutput:
        """Thrust ramped to zero and rates zero for vehicles in touchdown (or done)."""
        down = (phase == _TOUCHDOWN) | (phase == _DONE)
        if not down.any():
            return out
        since = np.nan_to_num(t - self.touchdown_s, nan=0.0)
        left = np.clip(1.0 - since / TOUCHDOWN_RAMP_S, 0.0, 1.0)
        f = np.where(down, self._f_touchdown * left, out.pf.f)
        omega_c = np.where(down[:, None], 0.0, out.pf.omega_c)
        return dataclasses.replace(out, pf=dataclasses.replace(out.pf, f=f, omega_c=omega_c))
