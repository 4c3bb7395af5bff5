"""Which undirected links are up at mission time t: the base graph minus scripted dropouts and
minus every link of a vehicle whose zenoh session a scripted outage has closed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.mission.schema import NetworkConfig

__all__ = ["LinkSchedule"]


@dataclass(frozen=True)
class _Drop:
    i: int
    j: int
    start_s: float
    end_s: float
    every_s: float | None

    def active(self, t: float) -> bool:
        if self.every_s is None:
            return self.start_s <= t < self.end_s
        if t < self.start_s:
            return False
        phase = (t - self.start_s) % self.every_s
        return phase < self.end_s - self.start_s


class LinkSchedule:
    """Base graph and dropout windows; ``adjacency(t)`` is the graph Gamma(t) of the paper."""

    def __init__(self, names: list[str], net: NetworkConfig) -> None:
        self.names = list(names)
        self.index = {n: k for k, n in enumerate(names)}
        n = len(names)
        self.base = np.zeros((n, n), dtype=bool)
        for a, b in net.links:
            i, j = self.index[a], self.index[b]
            self.base[i, j] = self.base[j, i] = True
        self._drops: list[_Drop] = []
        for d in net.dropouts:
            if d.link is None:
                self._drops.append(_Drop(-1, -1, d.start_s, d.end_s, d.every_s))
            else:
                self._drops.append(
                    _Drop(
                        self.index[d.link[0]], self.index[d.link[1]], d.start_s, d.end_s, d.every_s
                    )
                )
        self._outages = [(self.index[o.vehicle], o.start_s, o.end_s) for o in net.session_outages]

    def session_down(self, t: float) -> NDArray[np.bool_]:
        """(N,): vehicles whose zenoh session is scripted to be closed at time t."""
        down = np.zeros(len(self.names), dtype=bool)
        for i, start, end in self._outages:
            if start <= t < end:
                down[i] = True
        return down

    def adjacency(self, t: float) -> NDArray[np.bool_]:
        """Links up at time t (symmetric, False on the diagonal)."""
        adj = self.base.copy()
        for d in self._drops:
            if d.active(t):
                if d.i < 0:
                    adj[:] = False
                else:
                    adj[d.i, d.j] = adj[d.j, d.i] = False
        down = self.session_down(t)
        adj[down, :] = False
        adj[:, down] = False
        return adj

    def up(self, t: float, i: int, j: int) -> bool:
        """Is the link between vehicles i and j up at time t?"""
        if not self.base[i, j]:
            return False
        down = self.session_down(t)
        if down[i] or down[j]:
            return False
        for d in self._drops:
            if d.active(t) and (d.i < 0 or {d.i, d.j} == {i, j}):
                return False
        return True
