"""gamma between agents of one process: :class:`gcs.run.gamma_bus.GammaTransport` in memory.

A :class:`LocalTransport` is a hub; every session opened on it hears every sample published
on any open session (its own included, as a zenoh subscriber hears its own session's puts),
delivered by the event loop on its next turn, never inside ``publish``. A closed session
neither sends nor hears. Several services in one process (shards) share one hub. For the
service flown in-process on a virtual clock (tests), where zenoh's threads and real time
would make the flight depend on the machine.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from gcs.mission.schema import VehicleConfig
from gcs.run.gamma_bus import GammaSessionLike, OnGamma, OnReady, Tap

__all__ = ["LocalTransport", "LocalSession", "LocalTap"]


class LocalSession:
    def __init__(
        self, hub: LocalTransport, vehicles: tuple[str, ...], on_gamma: OnGamma, on_ready: OnReady
    ) -> None:
        self.hub, self.vehicles, self.on_gamma, self.on_ready = hub, vehicles, on_gamma, on_ready
        self.sent = 0
        self.is_open = False

    async def open(self) -> None:
        self.is_open = True
        if self not in self.hub.open:
            self.hub.open.append(self)

    async def close(self) -> None:
        self.is_open = False
        if self in self.hub.open:
            self.hub.open.remove(self)

    def publish(self, vehicle: str, payload: bytes) -> None:
        if self.is_open and vehicle in self.vehicles:
            self.sent += 1
            self.hub.deliver(lambda s: s.on_gamma(s.vehicles, payload, self.hub.clock()))

    def announce_ready(self, vehicle: str, wall_time: float) -> None:
        if self.is_open and vehicle in self.vehicles:
            self.hub.deliver(lambda s: s.on_ready(vehicle, wall_time))
            self.hub.to_taps("ready", vehicle, repr(wall_time).encode())

    def put(self, kind: str, vehicle: str, payload: bytes) -> None:
        if self.is_open and vehicle in self.vehicles:
            self.hub.to_taps(kind, vehicle, payload)


class LocalTap:
    """A ground monitor's session on the hub."""

    def __init__(self, hub: LocalTransport, on_sample: Tap) -> None:
        self.hub, self.on_sample = hub, on_sample

    async def open(self) -> None:
        self.hub.taps.append(self.on_sample)

    async def close(self) -> None:
        if self.on_sample in self.hub.taps:
            self.hub.taps.remove(self.on_sample)


def _if_open(s: LocalSession, call: Callable[[LocalSession], None]) -> None:
    if s.is_open:  # (it may have closed since the sample was sent)
        call(s)


class LocalTransport:
    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self.open: list[LocalSession] = []
        """The open sessions, in the order they opened (deliveries keep it)."""
        self.taps: list[Tap] = []
        """Listeners to everything but gamma (a ground monitor): (kind, vehicle, payload)."""

    def to_taps(self, kind: str, vehicle: str, payload: bytes) -> None:
        loop = asyncio.get_running_loop()
        for tap in list(self.taps):
            loop.call_soon(tap, kind, vehicle, payload)

    def deliver(self, call: Callable[[LocalSession], None]) -> None:
        loop = asyncio.get_running_loop()
        for s in list(self.open):
            loop.call_soon(_if_open, s, call)

    def busy(self, vehicles: list[VehicleConfig]) -> list[str]:
        return []

    def session(
        self, vehicles: list[VehicleConfig], on_gamma: OnGamma, on_ready: OnReady
    ) -> LocalSession:
        return LocalSession(self, tuple(v.name for v in vehicles), on_gamma, on_ready)

    def open_error(self, session: GammaSessionLike, exc: Exception) -> str | None:
        return None

    def tap(self, on_sample: Tap) -> LocalTap:
        return LocalTap(self, on_sample)
