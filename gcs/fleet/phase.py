"""A vehicle's phase of flight, and what one control step of the fleet gives
(gcs.fleet.controller): the record that the logs, the viewer and the monitor are made of."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import Array
from gcs.control.tcpf import TCPFOutput

__all__ = ["Phase", "ControlStep"]


class Phase(IntEnum):
    TAKEOFF = 0
    COORDINATED = 1
    HOLD = 2
    LAND = 3
    DONE = 4
    LOST = 5
    """Stopped answering: out of the graph, no commands."""
    HELD = 6
    """Came back (restarted, or answering again after a loss): reported, kept out of the graph
    and given no commands; never taken back into the coordinated phase silently."""
    TOUCHDOWN = 7
    """On the ground at the end of the landing: thrust ramped down to zero, rates zero, until
    the autopilot's land detector says landed (then DONE and disarm)."""


@dataclass(frozen=True)
class ControlStep:
    t: float
    phase: NDArray[np.int64]
    gamma: Array
    gamma_dot: Array
    x_d: Array
    out: TCPFOutput
    linked: NDArray[np.bool_]
    """(N, N) neighbours used in eq 29 at this step."""
    L_gamma: Array
    armed: NDArray[np.bool_]
    """False once a vehicle has landed and is to be disarmed."""
    d_hat: Array
    """The steady force estimate subtracted from A, ENU N, (N, 3)."""
    psi_d: Array
    """The desired heading, ENU rad, (N,)."""
