"""The fleet's steps on one time grid, from the batches each vehicle's agent publishes.

Each agent ticks on its own clock from the common start, so its tick k is due at mission time
t = k dt - T_pre and comes a little later. A row goes to the grid step of its tick (it says
which: rounding its time put a tick more than half a period late, common on a loaded machine,
on the next step), its gamma carried to the grid's instant at its gamma_dot (the ticks'
lateness is not the consensus's spread). A grid step is complete when every vehicle has
reported it or a later one; it is also given out once the newest step heard is ``lag_s`` past
it, with the rows that did not come (a lost batch, a skipped tick, a silent agent) filled from
the vehicle's last row (before its first, from that) and counted. The first step is given out
when every vehicle has been heard, or ``join_s`` after the first was; a vehicle not heard by
then has no rows (NaN, phase ``lost``) until it is. So the monitor's view and summary run
behind the fleet by at most ``lag_s``, and say how much of them is filled. No I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gcs.fleet.phase import Phase
from gcs.flightlog import NUMERIC, StepFrame
from gcs.network.state_payload import StateBatch

__all__ = ["FrameAssembler", "Row"]

_GAMMA, _GAMMA_DOT = NUMERIC.index("gamma"), NUMERIC.index("gamma_dot")


@dataclass(frozen=True)
class Row:
    t: float
    phase: int
    numbers: np.ndarray
    R: np.ndarray
    links_up: np.ndarray
    linked: np.ndarray


@dataclass
class _Vehicle:
    last: Row | None = None
    newest: int = -(2**62)
    rows: dict[int, Row] = field(default_factory=dict)
    received: int = 0
    filled: int = 0
    late: int = 0
    """Rows for grid steps already given out (arrived after ``lag_s``): dropped."""


class FrameAssembler:
    def __init__(
        self,
        names: list[str],
        fleet: int,
        dt: float,
        pre_s: float,
        lag_s: float,
        join_s: float = 5.0,
    ) -> None:
        self.names, self.fleet, self.dt, self.pre_s = names, fleet, dt, pre_s
        self.lag = max(1, math.ceil(lag_s / dt))
        self.join = max(1, math.ceil(join_s / dt))
        self._v = {n: _Vehicle() for n in names}
        self._next: int | None = None
        """The next grid step to give out."""

    def add(self, batch: StateBatch) -> None:
        v = self._v[batch.sender]
        for r in range(len(batch.t)):
            k = int(batch.tick[r])
            if self._next is not None and k < self._next:
                v.late += 1
                continue
            v.rows[k] = Row(
                float(batch.t[r]),
                int(batch.phase[r]),
                batch.table[r],
                batch.R[r],
                batch.links_up[r],
                batch.linked[r],
            )
            v.received += 1
            v.newest = max(v.newest, k)

    def frames(self, final: bool = False) -> list[StepFrame]:
        """The grid steps that are complete now (``final``: every one heard), in order."""
        heard = [v for v in self._v.values() if v.rows or v.last is not None]
        if not heard:
            return []
        newest = max(v.newest for v in heard)
        if self._next is None:
            first = min(min(v.rows) for v in heard if v.rows)
            if len(heard) < len(self._v) and newest - first < self.join and not final:
                return []  # until every vehicle has been heard, or join_s
            self._next = first
        upto = newest if final else newest - self.lag
        # complete when every vehicle reported it or later
        every = min(v.newest for v in self._v.values())
        upto = max(upto, every)
        out = []
        while self._next <= upto:
            out.append(self._frame(self._next))
            self._next += 1
        return out

    def _frame(self, k: int) -> StepFrame:
        t = k * self.dt - self.pre_s
        n, cols = len(self.names), len(NUMERIC)
        phase = np.full(n, Phase.LOST.value, dtype=np.int64)
        table = np.full((n, cols), np.nan)
        R = np.tile(np.eye(3), (n, 1, 1))
        up = np.zeros((n, self.fleet), dtype=bool)
        linked = np.zeros((n, self.fleet), dtype=bool)
        for i, v in enumerate(self._v.values()):
            row = v.rows.pop(k, None)
            if row is not None and row.t != t:
                # gamma at the grid's instant, from the row's own (its tick's lateness): the
                # fleet's gamma spread is then its consensus, not the ticks' jitter
                numbers = row.numbers.copy()
                numbers[_GAMMA] += numbers[_GAMMA_DOT] * (t - row.t)
                row = Row(t, row.phase, numbers, row.R, row.links_up, row.linked)
            if row is None:
                # the last row; before the first one heard (a monitor that connected late),
                # that first one: on the ground, or hovering, as it was
                row = v.last if v.last is not None else v.rows[min(v.rows)] if v.rows else None
                if row is not None:
                    v.filled += 1
            if row is None:
                continue
            v.last = row
            phase[i], table[i], R[i] = row.phase, row.numbers, row.R
            up[i], linked[i] = row.links_up, row.linked
        return StepFrame(t, phase, table, R, up, linked)

    def figures(self) -> dict[str, dict[str, int]]:
        """Per vehicle: rows received, grid steps filled from the last row, rows too late."""
        return {
            n: {"rows": v.received, "filled": v.filled, "late": v.late} for n, v in self._v.items()
        }
