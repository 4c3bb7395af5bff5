"""The telemetry streams of one link of a vehicle, scheduled as PX4's mavlink module does.

Each stream has an interval and the time its next message falls due. A link starts with PX4's
defaults for its kind (the onboard API link's or the GCS link's, vehicle_sim.mavlink.telemetry),
SET_MESSAGE_INTERVAL changes one stream (0: back to its default, < 0: off, faster than 1 kHz:
denied, faster than its source updates: sent at the source's rate, as PX4 does), a change of
mode or arming state brings HEARTBEAT forward at once, and under a data rate (a serial radio)
every stream but HEARTBEAT is slowed down by one factor, PX4's rate multiplier. No I/O: what is
due is a list of message ids, framed by vehicle_sim.mavlink.outbox.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from gcs.mavlink.budget import frame_bytes
from gcs.mavlink.codec import mavlink2
from vehicle_sim.mavlink import telemetry
from vehicle_sim.px4.commander import Result

__all__ = ["Stream", "LinkStreams"]

HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT


@dataclass
class Stream:
    interval_s: float
    next_due: float = 0.0


class LinkStreams:
    def __init__(
        self,
        defaults: dict[int, float],
        signed: bool,
        rate_limited: bool,
        announced: tuple[Any, ...] | None = None,
    ) -> None:
        """A link with the streams ``defaults`` (message id -> Hz); ``rate_limited``: a data
        rate, where one is set, slows it down (the API link; PX4's GCS link on SITL's UDP
        is not); ``announced``: the state the first heartbeats will carry."""
        self.defaults = defaults
        self.signed = signed
        self.rate_limited = rate_limited
        self.streams = {msg_id: Stream(1.0 / hz) for msg_id, hz in defaults.items()}
        self.datarate: float | None = None
        """What the link may carry, bytes a second (PX4: a serial port's baud / 20, half the
        link, unless MAV_x_RATE says otherwise; None: no limit, as on SITL's UDP)."""
        self._mult = 1.0
        self._announced = announced
        self._next: float | None = None
        """The earliest next_due of the streams (None: to be found again)."""

    def set_interval(self, msg_id: int, interval_us: float, t: float) -> int:
        """SET_MESSAGE_INTERVAL at t: its MAV_RESULT."""
        if msg_id not in telemetry.BUILDERS:
            return Result.UNSUPPORTED
        streams = self.streams
        if interval_us == 0:
            if msg_id in self.defaults:
                streams[msg_id] = Stream(1.0 / self.defaults[msg_id], t)
            else:
                streams.pop(msg_id, None)
        elif interval_us < 0:
            streams.pop(msg_id, None)
        elif interval_us < 1000:  # faster than 1 kHz: refused as PX4 limits stream rates
            return Result.DENIED
        else:
            # accepted as asked, sent no faster than its source updates (PX4 does the same)
            cap = telemetry.MAX_RATES_HZ.get(msg_id)
            interval = interval_us * 1e-6 if cap is None else max(interval_us * 1e-6, 1.0 / cap)
            streams[msg_id] = Stream(interval, t)
        self._mult = self._rate_mult()
        self._next = None
        return Result.ACCEPTED

    def limit_datarate(self, bytes_per_s: float | None) -> None:
        self.datarate = bytes_per_s
        self._mult = self._rate_mult()

    def _rate_mult(self) -> float:
        """PX4's rate multiplier (Mavlink::update_rate_mult): the streams other than HEARTBEAT
        (its constant-rate one) slowed down by one factor so that their bytes fit in what the
        data rate leaves beside HEARTBEAT; never sped up."""
        if self.datarate is None or not self.rate_limited:
            return 1.0
        const = rate = 0.0
        for msg_id, st in self.streams.items():
            load = frame_bytes(msg_id, self.signed) / st.interval_s
            const, rate = (const + load, rate) if msg_id == HEARTBEAT else (const, rate + load)
        return 1.0 if rate <= 0.0 else max(min(1.0, (self.datarate - const) / rate), 1e-3)

    def due(self, t: float, state: tuple[Any, ...]) -> list[int]:
        """The messages due at t (each stream moved on to its next); ``state`` (arming and
        mode) announced at once by HEARTBEAT when it changed, not at the next 1 Hz beat."""
        if state == self._announced and self._next is not None and t + 1e-9 < self._next:
            return []  # nothing due before the earliest stream (most of a fleet's ticks)
        if state != self._announced:
            hb = self.streams.get(HEARTBEAT)
            if hb is not None:
                hb.next_due = t
            self._announced = state
        out: list[int] = []
        mult = self._mult
        earliest = math.inf
        for msg_id, st in self.streams.items():
            if t + 1e-9 >= st.next_due:
                out.append(msg_id)
                interval = st.interval_s if msg_id == HEARTBEAT else st.interval_s / mult
                st.next_due = max(st.next_due + interval, t - interval)
            if st.next_due < earliest:
                earliest = st.next_due
        self._next = earliest
        return out

    def next_due(self) -> float:
        """When the next message falls due, s (kept by :meth:`due`, found again after a
        change of interval)."""
        if self._next is None:
            self._next = min((st.next_due for st in self.streams.values()), default=math.inf)
        return self._next
