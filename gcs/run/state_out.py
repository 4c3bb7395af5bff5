"""The steps and the summary of the vehicles flown here, for the ground monitor (``gcs monitor``).

An agent onboard (``gcs agent``), or any ``gcs run --publish-state HZ``, publishes each of its
vehicles' steps at ``HZ`` (every k-th control step, k = control rate / HZ) in batches of
:data:`BATCH_S` of flight, one message per vehicle and batch, beside gamma on the same zenoh
network (:mod:`gcs.network.state_payload`); and its summary when it is done, a few times, as
the last thing before its sessions close. At the control rate the monitor's figures are the
ones ``gcs run`` computes; over a slow radio network a lower rate costs them precision
(arrival times to a step of 1 / HZ), which the monitor's summary states.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import numpy as np

from gcs.flightlog import StepFrame
from gcs.network.state_payload import StateBatch, encode_states, encode_summary

__all__ = ["StatePublisher", "BATCH_S", "SUMMARY_REPEATS"]

BATCH_S = 0.1
"""Flight time per batch: 10 messages a second a vehicle, the live view 0.1 s behind."""
SUMMARY_REPEATS = 3
"""A summary is sent this many times, 0.2 s apart (a monitor counts it once)."""

Put = Callable[[str, str, bytes], None]
"""(kind, vehicle, payload): publish on ``tcpf/<mission>/<kind>/<vehicle>``."""


class StatePublisher:
    def __init__(
        self,
        names: list[str],
        rate_hz: float,
        control_hz: float,
        key: bytes | None,
        put: Put,
    ) -> None:
        self.names, self.key, self.put = names, key, put
        self.every = max(1, round(control_hz / rate_hz))
        """Every this many control steps is published."""
        self.rate_hz = control_hz / self.every
        self.batch_rows = max(1, round(self.rate_hz * BATCH_S))
        self._rows: list[tuple[int, StepFrame]] = []
        self._seq = 0
        self.sent = 0
        """Messages sent (batches of one vehicle)."""
        self.bytes_sent = 0

    def add(self, k: int, frame: StepFrame) -> None:
        """Control step k (its tick's index on the grid from the take-off: the same k at the
        same instant in every agent) of the vehicles ``names``."""
        if k % self.every:
            return
        self._rows.append((k, frame))
        if len(self._rows) >= self.batch_rows:
            self.flush()

    def flush(self) -> None:
        rows, self._rows = self._rows, []
        if not rows:
            return
        self._seq += 1
        ticks = np.array([k for k, _ in rows])
        t = np.array([f.t for _, f in rows])
        for i, name in enumerate(self.names):
            batch = StateBatch(
                name,
                self._seq,
                ticks,
                t,
                np.array([f.phase[i] for _, f in rows]),
                np.stack([f.table[i] for _, f in rows]),
                np.stack([f.R[i] for _, f in rows]),
                np.stack([f.links_up[i] for _, f in rows]),
                np.stack([f.linked[i] for _, f in rows]),
            )
            self._send("state", name, encode_states(batch, self.key))

    async def send_summary(self, summary: dict[str, Any]) -> None:
        """The flight's summary, under the first vehicle's name (it names them all in
        ``shard``)."""
        self.flush()
        payload = encode_summary(self.names[0], summary, self.key)
        for k in range(SUMMARY_REPEATS):
            if k:
                await asyncio.sleep(0.2)
            self._send("summary", self.names[0], payload)

    def figures(self) -> dict[str, Any]:
        """summary.json's ``monitor_feed`` section."""
        return {"rate_hz": self.rate_hz, "messages": self.sent, "bytes": self.bytes_sent}

    def _send(self, kind: str, name: str, payload: bytes) -> None:
        self.put(kind, name, payload)
        self.sent += 1
        self.bytes_sent += len(payload)
