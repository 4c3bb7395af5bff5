"""What each agent last heard from each other agent, and the receive-side link emulation.

:class:`ReceiveFilter` applies, on receipt, the scripted link schedule (a message over a link
that is down is dropped), the seeded random loss and the delivery delay, as ``gcs sim`` and
``gcs run`` both do. :class:`NeighbourTable` keeps the newest message per (receiver, sender)
and turns it into the estimates that eq 29 needs: gamma_hat_ij extrapolated to now by
gamma_dot_j (the paper assumes no delay; without this, a message's age biases L gamma), and a
``linked`` mask of neighbours heard from within ``stale_after_s``.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs.network.payload import GammaMessage
from gcs.network.radio import RangeRadio
from gcs.network.schedule import LinkSchedule

__all__ = ["NeighbourTable", "ReceiveFilter", "Estimates"]


@dataclass(frozen=True)
class Estimates:
    gamma_hat: NDArray[np.float64]
    """(N, N): agent i's estimate of gamma_j now."""
    gamma_dot_hat: NDArray[np.float64]
    """(N, N): agent i's latest gamma_dot_j."""
    linked: NDArray[np.bool_]
    """(N, N): j fresh in i's table (usable in eq 29)."""
    age: NDArray[np.float64]
    """(N, N): how old agent i's information on j is (now - send time), s; 0 where unlinked."""


class NeighbourTable:
    """Newest gamma message per (receiver i, sender j) for the agents hosted here.

    Rows are the agents hosted in this process (``receivers``, all of ``names`` by default),
    columns are every vehicle of the mission (``names``), so a shard of a fleet sees all of it.
    """

    def __init__(
        self,
        names: list[str],
        extrapolate: bool,
        stale_after_s: float,
        receivers: list[str] | None = None,
    ) -> None:
        rows = list(names) if receivers is None else list(receivers)
        n, m = len(rows), len(names)
        self.index = {s: k for k, s in enumerate(names)}
        self.self_col = np.array([self.index[r] for r in rows])
        self.extrapolate = extrapolate
        self.stale_after_s = stale_after_s
        self.gamma = np.zeros((n, m))
        self.gamma_dot = np.zeros((n, m))
        self.t_sent = np.full((n, m), -np.inf)
        self.t_recv = np.full((n, m), -np.inf)
        self.seq = np.full((n, m), -1, dtype=np.int64)

    def receive(self, receiver: int, msg: GammaMessage, t_now: float) -> bool:
        """Store msg (for the hosted agent in row ``receiver``) if newer than what it has."""
        j = self.index.get(msg.sender)
        if j is None or j == self.self_col[receiver] or msg.seq <= self.seq[receiver, j]:
            return False
        self.seq[receiver, j] = msg.seq
        self.gamma[receiver, j] = msg.gamma
        self.gamma_dot[receiver, j] = msg.gamma_dot
        self.t_sent[receiver, j] = msg.t_sent
        self.t_recv[receiver, j] = t_now
        return True

    def forget(self, sender: int) -> None:
        """Drop everything heard from ``sender`` (a vehicle declared lost): it stays unlinked
        until it is heard from again."""
        self.t_recv[:, sender] = -np.inf

    def estimates(self, t: float) -> Estimates:
        linked = (t - self.t_recv) <= self.stale_after_s
        linked[np.arange(len(self.self_col)), self.self_col] = False
        age = np.where(linked, t - self.t_sent, 0.0)
        g = self.gamma + self.gamma_dot * age if self.extrapolate else self.gamma
        return Estimates(g, self.gamma_dot, linked, age)


@dataclass(order=True)
class _Pending:
    t_deliver: float
    order: int
    receiver: int = field(compare=False)
    msg: GammaMessage = field(compare=False)


class ReceiveFilter:
    """Receive-side emulation of the mission's network: schedule, loss and delay."""

    def __init__(
        self,
        schedule: LinkSchedule,
        loss_probability: float,
        delay_s: float,
        seed: int,
        radio: RangeRadio | None = None,
    ) -> None:
        self.schedule = schedule
        self.radio = radio
        """``model = "range"``: each message also gets through by its distance."""
        self.loss = loss_probability
        self.delay_s = delay_s
        self._rng = np.random.default_rng(seed)
        self._queue: list[_Pending] = []
        self._order = 0
        self.accepted = 0
        self.ignored = 0
        """Messages from vehicles that are not neighbours in the base graph (not a loss)."""
        self.dropped_link = 0
        """Messages over a link that the schedule has down."""
        self.dropped_loss = 0
        """Messages lost to the random loss."""
        self.dropped_range = 0
        """Messages lost to the distance (``model = "range"``)."""

    def offer(self, receiver: int, msg: GammaMessage, t_now: float) -> None:
        """A message for ``receiver`` has arrived at t_now; keep it (delayed) or drop it."""
        sender = self.schedule.index.get(msg.sender)
        if sender is None or not self.schedule.base[receiver, sender]:
            self.ignored += 1
            return
        if not self.schedule.up(t_now, receiver, sender):
            self.dropped_link += 1
            return
        if self.radio is not None and self._rng.random() >= self.radio.probability(
            receiver, sender, msg.gamma
        ):
            self.dropped_range += 1
            return
        if self.loss > 0.0 and self._rng.random() < self.loss:
            self.dropped_loss += 1
            return
        self.accepted += 1
        self._order += 1
        heapq.heappush(self._queue, _Pending(t_now + self.delay_s, self._order, receiver, msg))

    def due(self, t_now: float) -> list[tuple[int, GammaMessage]]:
        """Messages whose delay has elapsed, oldest first."""
        out = []
        while self._queue and self._queue[0].t_deliver <= t_now + 1e-9:
            p = heapq.heappop(self._queue)
            out.append((p.receiver, p.msg))
        return out

    @property
    def dropped(self) -> int:
        return self.dropped_link + self.dropped_loss + self.dropped_range
