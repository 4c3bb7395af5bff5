"""Live separation watch: pairs of vehicles that come closer than the mission allows.

``gcs run`` asks it every control period with the vehicles' positions; it answers with a line
when a pair comes within ``mission.min_separation_m`` and another when the pair is apart again
(beyond the limit times ``rearm``, so that a pair hovering at the limit does not chatter),
with the closest distance reached. The summary's ``warnings`` say the same after the flight;
this is for whoever watches the flight while it happens. A pair closer than ``hold_m``
(``mission.hold_separation_m``) is a breach: said once, and kept in ``breach`` for the service,
which holds the fleet. No I/O, no clock of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import Array, row_norm

__all__ = ["Breach", "SeparationWatch"]


@dataclass(frozen=True)
class Breach:
    """The first pair closer than the hold limit."""

    t: float
    """Mission time, s."""
    pair: tuple[str, str]
    distance_m: float
    limit_m: float

    def line(self) -> str:
        a, b = self.pair
        return (
            f"separation: vehicles {a} and {b} {self.distance_m:.3f} m apart at mission "
            f"t = {self.t:.2f} s, below mission.hold_separation_m = {self.limit_m:g}: "
            "holding the fleet"
        )


class SeparationWatch:
    def __init__(
        self,
        names: list[str],
        limit_m: float,
        rearm: float = 1.1,
        hold_m: float = 0.0,
        groups: int = 1,
    ) -> None:
        """``names``: one per row of the positions; with ``groups`` > 1 the rows are that many
        fleets laid end to end (a batch of runs, gcs.sim.lockstep) and only pairs within one
        fleet are watched."""
        self.names = list(names)
        self.groups = groups
        self.limit_m = limit_m
        self.hold_m = hold_m
        self.breach: Breach | None = None
        self.rearm = rearm
        self._close: dict[int, tuple[float, float]] = {}
        """Pair (its index in the upper triangle) -> (mission time it came within the limit,
        closest distance so far)."""
        self._iu: tuple[NDArray[np.intp], NDArray[np.intp]] | None = None
        self.events = 0
        """Approaches seen (pairs that came within the limit)."""

    def update(self, t: float, x: Array) -> list[str]:
        """Lines for the pairs that came within the limit or got apart again at time t; x is
        (N, 3) positions (a NaN row: unknown, left out)."""
        n = len(self.names)
        if (self.limit_m <= 0.0 and self.hold_m <= 0.0) or n < 2:
            return []
        iu = self._pairs(n)
        d = row_norm(x[iu[0]] - x[iu[1]])
        lines = []
        if self.breach is None and self.hold_m > 0.0:
            below = np.flatnonzero(d < self.hold_m)
            if below.size:
                k = int(below[np.argmin(d[below])])
                pair = (self.names[iu[0][k]], self.names[iu[1][k]])
                self.breach = Breach(t, pair, float(d[k]), self.hold_m)
                lines.append(self.breach.line())
        if self.limit_m <= 0.0:
            return lines
        # only the pairs near the limit, or being watched, are looked at one by one
        near = np.flatnonzero(d <= self.limit_m * self.rearm).tolist()
        for k in sorted(set(near) | set(self._close)):
            dist = float(d[k])
            if not np.isfinite(dist):
                continue
            a, b = self.names[iu[0][k]], self.names[iu[1][k]]
            if k in self._close:
                since, closest = self._close[k]
                if dist > self.limit_m * self.rearm:
                    del self._close[k]
                    lines.append(
                        f"separation: vehicles {a} and {b} apart again at mission t = {t:.2f} s "
                        f"after {t - since:.2f} s, closest {closest:.2f} m"
                    )
                else:
                    self._close[k] = (since, min(closest, dist))
            elif dist < self.limit_m:
                self._close[k] = (t, dist)
                self.events += 1
                lines.append(
                    f"separation: vehicles {a} and {b} within {dist:.2f} m at mission "
                    f"t = {t:.2f} s (mission.min_separation_m = {self.limit_m:g})"
                )
        return lines

    def _pairs(self, n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        if self._iu is None:
            size = n // self.groups
            i, j = np.triu_indices(size, 1)
            offsets = np.repeat(np.arange(self.groups) * size, len(i))
            self._iu = (np.tile(i, self.groups) + offsets, np.tile(j, self.groups) + offsets)
        return self._iu
