"""Disturbances acting on the rigid body over time windows (NED newtons, or a hold)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class DisturbanceWindow:
    """``wind``: a constant force ``force_ned_n`` on the body over [start_s, end_s).
    ``hold``: the vehicle is pinned where it is over the window (caught by an obstacle),
    whatever it is commanded; its mode and inner loop carry on."""

    vehicle: int
    """Row of the vehicle in the fleet."""
    kind: Literal["wind", "hold"]
    start_s: float
    """Window start in the simulator's disturbance clock, s."""
    end_s: float
    """Window end (exclusive), s."""
    force_ned_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Force in NED newtons (wind only)."""

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.end_s


def external_forces(windows: list[DisturbanceWindow], n: int, t: float) -> NDArray[np.float64]:
    """Sum of active wind forces per vehicle, NED newtons, shape (n, 3)."""
    out = np.zeros((n, 3))
    for w in windows:
        if w.kind == "wind" and w.active(t):
            out[w.vehicle] += w.force_ned_n
    return out


def held(windows: list[DisturbanceWindow], n: int, t: float) -> NDArray[np.bool_]:
    """Which vehicles are pinned at time t."""
    out = np.zeros(n, dtype=bool)
    for w in windows:
        if w.kind == "hold" and w.active(t):
            out[w.vehicle] = True
    return out
