"""gamma between agents over zenoh, in peer mode: one session for the agents of a process,
and a session of its own for an agent whose session a mission scripts to close.

Key expressions: ``tcpf/<mission>/gamma/<vehicle>`` for gamma payloads
(:mod:`gcs.network.payload`) and ``tcpf/<mission>/ready/<vehicle>`` for the start barrier.
Each agent still publishes on its own key and uses only its linked neighbours' messages (the
receive filter's base graph), so agents stay peers whether they share a session or not; a
session only carries them. A session listens on ``tcp/<host>:<base + instance>`` for each of its
vehicles and connects to every other vehicle's endpoint, so shards of one fleet in separate
processes find each other with multicast scouting off. Shards on separate hosts (or network
namespaces) instead connect as clients to a zenoh router (``gcs run --zenoh-router``, the
router ``gcs router``) and listen on nothing: the router is all they need to reach.

One session per agent, as before, cost a zenoh runtime each: 74 threads and ~80 % of a core at
32 vehicles. Samples arrive on zenoh's threads and are handed to the event loop with
``call_soon_threadsafe``, once per sample for all the session's agents; nothing zenoh does
blocks the loop (sessions are opened and closed in an executor).
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from typing import Any, Protocol

import zenoh

from gcs.mission.schema import Mission, VehicleConfig
from gcs.run.gamma_bus import OnGamma, OnReady, Tap
from gcs.run.ports import busy_tcp_ports

__all__ = [
    "GammaSession",
    "ZenohTap",
    "ZenohTransport",
    "endpoint",
    "router_config",
    "valid_endpoint",
]

MONITORED = ("ready", "state", "summary")
"""What a ground monitor hears (gcs.monitor): each vehicle's readiness, steps and summary."""
MONITOR_RETRY = "{period_init_ms: 200, period_max_ms: 1000, period_increase_factor: 2}"
"""zenoh's default backs off to 4 s: a monitor started first would miss the first seconds."""


class ZenohPlace(Protocol):
    """Where a fleet's zenoh network is (RunOptions, MonitorOptions)."""

    @property
    def zenoh_host(self) -> str: ...
    @property
    def zenoh_base_port(self) -> int: ...
    @property
    def zenoh_router(self) -> tuple[str, ...]: ...


def endpoint(host: str, base_port: int, instance: int) -> str:
    return f"tcp/{host}:{base_port + instance}"


def valid_endpoint(text: str) -> bool:
    """A zenoh locator such as ``tcp/10.0.0.1:7447`` (protocol, host, port)."""
    proto, sep, rest = text.partition("/")
    host, colon, port = rest.rpartition(":")
    return bool(sep and colon and proto.isalpha() and host and port.isdigit())


def router_config(listen: list[str]) -> zenoh.Config:
    """A zenoh router listening on ``listen``, multicast scouting off (``gcs router``)."""
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


class GammaSession:
    def __init__(
        self,
        mission: str,
        vehicles: list[str],
        listen: list[str],
        connect: list[str],
        on_gamma: OnGamma,
        on_ready: OnReady,
        clock: Callable[[], float] = time.perf_counter,
        mode: str = "peer",
    ) -> None:
        self.mission = mission
        self.mode = mode
        """"peer" (listen on our endpoints, connect to the others') or "client" (connect to
        a zenoh router only, listen on nothing)."""
        self.vehicles = tuple(vehicles)
        """The agents this session carries (they receive every sample it gets)."""
        self.listen, self.connect = listen, connect
        self.on_gamma, self.on_ready = on_gamma, on_ready
        self.clock = clock
        self.session: Any = None
        self._pubs: dict[str, Any] = {}
        self._ready_pubs: dict[str, Any] = {}
        self._other_pubs: dict[tuple[str, str], Any] = {}
        self._subs: list[Any] = []
        self.sent = 0

    def _config(self) -> zenoh.Config:
        c = zenoh.Config()
        c.insert_json5("mode", json.dumps(self.mode))
        c.insert_json5("listen/endpoints", json.dumps(self.listen))
        c.insert_json5("connect/endpoints", json.dumps(self.connect))
        c.insert_json5("scouting/multicast/enabled", "false")
        return c

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self.session = await loop.run_in_executor(None, lambda: zenoh.open(self._config()))
        base = f"tcpf/{self.mission}"
        for v in self.vehicles:
            self._pubs[v] = self.session.declare_publisher(f"{base}/gamma/{v}")
            self._ready_pubs[v] = self.session.declare_publisher(f"{base}/ready/{v}")
        receivers = self.vehicles

        def gamma_cb(sample: Any) -> None:
            data = bytes(sample.payload.to_bytes())
            loop.call_soon_threadsafe(self.on_gamma, receivers, data, self.clock())

        def ready_cb(sample: Any) -> None:
            who = str(sample.key_expr).rsplit("/", 1)[-1]
            try:
                t = float(bytes(sample.payload.to_bytes()).decode())
            except (ValueError, UnicodeDecodeError):
                return
            loop.call_soon_threadsafe(self.on_ready, who, t)

        self._subs.append(self.session.declare_subscriber(f"{base}/gamma/*", gamma_cb))
        self._subs.append(self.session.declare_subscriber(f"{base}/ready/*", ready_cb))

    @property
    def is_open(self) -> bool:
        return self.session is not None

    def publish(self, vehicle: str, payload: bytes) -> None:
        pub = self._pubs.get(vehicle)
        if pub is not None:
            pub.put(payload)
            self.sent += 1

    def announce_ready(self, vehicle: str, wall_time: float) -> None:
        pub = self._ready_pubs.get(vehicle)
        if pub is not None:
            pub.put(repr(wall_time).encode())

    def put(self, kind: str, vehicle: str, payload: bytes) -> None:
        if self.session is None or vehicle not in self.vehicles:
            return
        pub = self._other_pubs.get((kind, vehicle))
        if pub is None:
            key = f"tcpf/{self.mission}/{kind}/{vehicle}"
            pub = self._other_pubs[kind, vehicle] = self.session.declare_publisher(key)
        pub.put(payload)

    async def close(self) -> None:
        if self.session is None:
            return
        session, self.session = self.session, None
        self._pubs.clear()
        self._ready_pubs.clear()
        self._other_pubs.clear()
        for s in self._subs:
            s.undeclare()
        self._subs.clear()
        await asyncio.get_running_loop().run_in_executor(None, session.close)


class ZenohTap:
    """A ground monitor's session (gcs.monitor): it hears :data:`MONITORED` of every vehicle
    and sends nothing; a peer connected to every vehicle's endpoint, or a router's client."""

    def __init__(self, mission: str, connect: list[str], mode: str, on_sample: Tap) -> None:
        self.mission, self.connect, self.mode, self.on_sample = mission, connect, mode, on_sample
        self.session: Any = None
        self._subs: list[Any] = []

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        c = zenoh.Config()
        c.insert_json5("mode", json.dumps(self.mode))
        c.insert_json5("listen/endpoints", "[]")
        c.insert_json5("connect/endpoints", json.dumps(self.connect))
        # the vehicles may start after the monitor: keep trying, every second at most
        c.insert_json5("connect/exit_on_failure", "false")
        c.insert_json5("connect/retry", MONITOR_RETRY)
        c.insert_json5("scouting/multicast/enabled", "false")
        self.session = await loop.run_in_executor(None, lambda: zenoh.open(c))
        for kind in MONITORED:

            def cb(sample: Any, kind: str = kind) -> None:
                who = str(sample.key_expr).rsplit("/", 1)[-1]
                data = bytes(sample.payload.to_bytes())
                loop.call_soon_threadsafe(self.on_sample, kind, who, data)

            key = f"tcpf/{self.mission}/{kind}/*"
            self._subs.append(self.session.declare_subscriber(key, cb))

    async def close(self) -> None:
        if self.session is None:
            return
        session, self.session = self.session, None
        for s in self._subs:
            s.undeclare()
        self._subs.clear()
        await asyncio.get_running_loop().run_in_executor(None, session.close)


class ZenohTransport:
    """:class:`gcs.run.gamma_bus.GammaTransport` over zenoh: peers that listen on
    ``tcp/<host>:<base + instance>`` for their vehicles and connect to every other vehicle's
    endpoint, or, with routers, clients of those routers only."""

    def __init__(
        self,
        mission: str,
        fleet: list[VehicleConfig],
        host: str,
        base_port: int,
        routers: tuple[str, ...] = (),
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.mission, self.fleet, self.host, self.base = mission, fleet, host, base_port
        self.routers, self.clock = list(routers), clock

    @classmethod
    def of(cls, m: Mission, where: ZenohPlace, clock: Callable[[], float]) -> ZenohTransport:
        """The mission's fleet on the zenoh network ``where`` says (a run's or a monitor's
        options)."""
        return cls(
            m.mission.name,
            list(m.vehicles),
            where.zenoh_host,
            where.zenoh_base_port,
            where.zenoh_router,
            clock,
        )

    def busy(self, vehicles: list[VehicleConfig]) -> list[str]:
        if self.routers:
            return []
        return busy_tcp_ports(
            [
                (f"{v.name}'s zenoh session (instance {v.instance})", self.host, port)
                for v in vehicles
                for port in [self.base + v.instance]
            ]
        )

    def _listen(self, group: list[VehicleConfig]) -> list[str]:
        return [] if self.routers else [endpoint(self.host, self.base, v.instance) for v in group]

    def session(
        self, vehicles: list[VehicleConfig], on_gamma: OnGamma, on_ready: OnReady
    ) -> GammaSession:
        mine = {v.name for v in vehicles}
        others = self.routers or [
            endpoint(self.host, self.base, w.instance) for w in self.fleet if w.name not in mine
        ]
        return GammaSession(
            self.mission,
            [v.name for v in vehicles],
            self._listen(vehicles),
            others,
            on_gamma,
            on_ready,
            self.clock,
            "client" if self.routers else "peer",
        )

    def tap(self, on_sample: Tap) -> ZenohTap:
        """A ground monitor's session on this fleet's zenoh network."""
        connect = self.routers or [endpoint(self.host, self.base, v.instance) for v in self.fleet]
        return ZenohTap(self.mission, connect, "client" if self.routers else "peer", on_sample)

    def open_error(self, session: object, exc: Exception) -> str | None:
        """Taken since the check, or not ours to listen on."""
        if not isinstance(exc, zenoh.ZError):
            return None
        listen = getattr(session, "listen", [])
        where = f"to {', '.join(self.routers)}" if self.routers else f"on {', '.join(listen)}"
        return f"zenoh session {where}: {exc}"
