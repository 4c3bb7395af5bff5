"""gamma between agents over zenoh, in peer mode, one session per agent.

Key expressions: ``tcpf/<mission>/gamma/<vehicle>`` for gamma payloads
(:mod:`gcs.network.payload`) and ``tcpf/<mission>/ready/<vehicle>`` for the start barrier.
Every agent listens on ``tcp/<host>:<base + instance>`` and connects to every other vehicle's
endpoint, so that shards of one fleet in separate processes (or hosts, with ``--zenoh-host``)
find each other with multicast scouting off. Samples arrive on zenoh's threads and are handed
to the event loop with ``call_soon_threadsafe``; nothing zenoh does blocks the loop (sessions
are opened and closed in an executor).
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from typing import Any

import zenoh

__all__ = ["AgentSession", "endpoint"]


def endpoint(host: str, base_port: int, instance: int) -> str:
    return f"tcp/{host}:{base_port + instance}"


class AgentSession:
    def __init__(
        self,
        mission: str,
        vehicle: str,
        listen: str,
        connect: list[str],
        on_gamma: Callable[[str, bytes, float], None],
        on_ready: Callable[[str, float], None],
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.mission, self.vehicle = mission, vehicle
        self.listen, self.connect = listen, connect
        self.on_gamma, self.on_ready = on_gamma, on_ready
        self.clock = clock
        self.session: Any = None
        self._pub: Any = None
        self._ready_pub: Any = None
        self._subs: list[Any] = []
        self.sent = 0

    def _config(self) -> zenoh.Config:
        c = zenoh.Config()
        c.insert_json5("mode", '"peer"')
        c.insert_json5("listen/endpoints", json.dumps([self.listen]))
        c.insert_json5("connect/endpoints", json.dumps(self.connect))
        c.insert_json5("scouting/multicast/enabled", "false")
        return c

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self.session = await loop.run_in_executor(None, lambda: zenoh.open(self._config()))
        base = f"tcpf/{self.mission}"
        self._pub = self.session.declare_publisher(f"{base}/gamma/{self.vehicle}")
        self._ready_pub = self.session.declare_publisher(f"{base}/ready/{self.vehicle}")

        def gamma_cb(sample: Any) -> None:
            data = bytes(sample.payload.to_bytes())
            loop.call_soon_threadsafe(self.on_gamma, self.vehicle, data, self.clock())

        def ready_cb(sample: Any) -> None:
            who = str(sample.key_expr).rsplit("/", 1)[-1]
            try:
                t = float(bytes(sample.payload.to_bytes()).decode())
            except (ValueError, UnicodeDecodeError):
                return
            loop.call_soon_threadsafe(self.on_ready, who, t)

        self._subs.append(self.session.declare_subscriber(f"{base}/gamma/*", gamma_cb))
        self._subs.append(self.session.declare_subscriber(f"{base}/ready/*", ready_cb))

    def publish(self, payload: bytes) -> None:
        if self._pub is not None:
            self._pub.put(payload)
            self.sent += 1

    def announce_ready(self, wall_time: float) -> None:
        if self._ready_pub is not None:
            self._ready_pub.put(repr(wall_time).encode())

    async def close(self) -> None:
        if self.session is None:
            return
        session, self.session = self.session, None
        self._pub = self._ready_pub = None
        for s in self._subs:
            s.undeclare()
        self._subs.clear()
        await asyncio.get_running_loop().run_in_executor(None, session.close)
