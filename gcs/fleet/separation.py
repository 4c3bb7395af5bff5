"""Live separation watch: pairs of vehicles that come closer than the mission allows.

``gcs run`` asks it every control period with the vehicles' positions; it answers with a line
when a pair comes within ``mission.min_separation_m`` and another when the pair is apart again
(beyond the limit times ``rearm``, so that a pair hovering at the limit does not chatter),
with the closest distance reached. The summary's ``warnings`` say the same after the flight;
this is for whoever watches the flight while it happens. No I/O, no clock of its own.
"""

from __future__ import annotations

import numpy as np

from gcs.control.so3 import Array

__all__ = ["SeparationWatch"]


class SeparationWatch:
    def __init__(self, names: list[str], limit_m: float, rearm: float = 1.1) -> None:
        self.names = list(names)
        self.limit_m = limit_m
        self.rearm = rearm
        self._close: dict[tuple[int, int], tuple[float, float]] = {}
        """Pair -> (mission time it came within the limit, closest distance so far)."""
        self.events = 0
        """Approaches seen (pairs that came within the limit)."""

    def update(self, t: float, x: Array) -> list[str]:
        """Lines for the pairs that came within the limit or got apart again at time t; x is
        (N, 3) positions (a NaN row: unknown, left out)."""
        n = len(self.names)
        if self.limit_m <= 0.0 or n < 2:
            return []
        iu = np.triu_indices(n, 1)
        d = np.linalg.norm(x[iu[0]] - x[iu[1]], axis=1)
        lines = []
        for i, j, dist in zip(iu[0].tolist(), iu[1].tolist(), d.tolist(), strict=True):
            if not np.isfinite(dist):
                continue
            key = (i, j)
            a, b = self.names[i], self.names[j]
            if key in self._close:
                since, closest = self._close[key]
                if dist > self.limit_m * self.rearm:
                    del self._close[key]
                    lines.append(
                        f"separation: vehicles {a} and {b} apart again at mission t = {t:.2f} s "
                        f"after {t - since:.2f} s, closest {closest:.2f} m"
                    )
                else:
                    self._close[key] = (since, min(closest, dist))
            elif dist < self.limit_m:
                self._close[key] = (t, dist)
                self.events += 1
                lines.append(
                    f"separation: vehicles {a} and {b} within {dist:.2f} m at mission "
                    f"t = {t:.2f} s (mission.min_separation_m = {self.limit_m:g})"
                )
        return lines
