"""An impaired MAVLink link, as a radio makes it: loss, latency, jitter and a bandwidth with a
small buffer, applied to what vehicle-sim sends and to what it receives on its API link.

No I/O here: :class:`Impairer` decides for each frame whether it is lost and when it arrives,
on an injected clock; the host schedules the delivery. Frames are never reordered (a radio
does not reorder): a frame arrives no earlier than the one before it. With a bandwidth, a frame
takes len / bytes_per_s on the wire after the one before it is through, and a frame that would
wait longer than the buffer holds is dropped, as a radio drops what it cannot carry.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

__all__ = ["LinkImpairment", "Impairer"]

ORDER_EPS_S = 1e-6


@dataclass(frozen=True)
class LinkImpairment:
    loss: float = 0.0
    """Probability that a frame is lost, 0..1."""
    latency_s: float = 0.0
    jitter_s: float = 0.0
    """Each frame's latency is latency_s plus a uniform draw in [0, jitter_s]."""
    bytes_per_s: float | None = None
    """The link's bandwidth (a 57,600-baud radio: 5,760); None: unlimited."""
    buffer_s: float = 0.35
    """How long a frame may wait for the wire before it is dropped, s (a radio's buffer:
    2 kB at 57,600 baud)."""
    seed: int = 0

    @property
    def on(self) -> bool:
        return bool(self.loss or self.latency_s or self.jitter_s or self.bytes_per_s)


@dataclass
class ImpairStats:
    passed: int = 0
    lost: int = 0
    """Dropped by the loss draw."""
    overflowed: int = 0
    """Dropped because the wire's buffer was full."""


class Impairer:
    """One direction of an impaired link."""

    def __init__(self, imp: LinkImpairment, salt: int = 0) -> None:
        self.imp = imp
        self.rng = random.Random(imp.seed * 1_000_003 + salt)
        self.stats = ImpairStats()
        self._wire_free = 0.0
        self._last_arrival = 0.0

    def arrival(self, now: float, n_bytes: int) -> float | None:
        """When a frame of ``n_bytes`` sent at ``now`` arrives (None: it is lost)."""
        imp = self.imp
        if imp.loss and self.rng.random() < imp.loss:
            self.stats.lost += 1
            return None
        start = now
        if imp.bytes_per_s:
            start = max(now, self._wire_free)
            if start - now > imp.buffer_s:
                self.stats.overflowed += 1
                return None
            self._wire_free = start + n_bytes / imp.bytes_per_s
            start = self._wire_free
        delay = imp.latency_s + (self.rng.uniform(0.0, imp.jitter_s) if imp.jitter_s else 0.0)
        # strictly after the frame before it: timers due at one instant run in no set order
        at = max(start + delay, self._last_arrival + ORDER_EPS_S)
        self._last_arrival = at
        self.stats.passed += 1
        return at
