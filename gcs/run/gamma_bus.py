"""The gamma bus of a run: the sessions that carry the hosted agents' gamma, the start
barrier's ready announcements, the inbound filter and the scripted session outages.

Out: each tick's gamma messages, encoded (and authenticated with the mission's key) on the
sender's session. In: a sample is decoded and checked (its tag, a sender of the fleet, a send
time neither stale nor in the future), or rejected and counted once; then, for each hosted
agent that has the sender as a neighbour, it goes through the receive filter (link schedule,
loss, delay: :class:`gcs.network.neighbours.ReceiveFilter`) and is due at its delivery time.

The sessions come from a :class:`GammaTransport`: zenoh between processes and hosts
(:class:`gcs.run.gamma_zenoh.ZenohTransport`), or one process's memory
(:class:`gcs.run.gamma_local.LocalTransport`: in-process tests on a virtual clock). The
agents of this process share one session, and an agent whose session the mission closes and
reopens has one of its own.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from typing import Any, Protocol

from gcs.fleet.plan import mission_paths
from gcs.mission.schema import Mission, VehicleConfig
from gcs.network.neighbours import ReceiveFilter
from gcs.network.payload import GammaMessage, PayloadError, decode, encode
from gcs.network.radio import RangeRadio
from gcs.network.schedule import LinkSchedule
from gcs.run.errors import StartupError

__all__ = [
    "GammaBus",
    "GammaSessionLike",
    "GammaTransport",
    "TapSession",
    "Tap",
    "GAMMA_FUTURE_TOLERANCE_S",
    "START_MARGIN_S",
    "common_start",
]

START_MARGIN_S = 0.5
"""The common start: this long after the latest vehicle said it was ready."""


def common_start(ready: dict[str, float]) -> float:
    """The wall time of the fleet's common start, from the wall time at which each vehicle
    said it was ready (the start barrier's announcements), s."""
    return max(ready.values()) + START_MARGIN_S


GAMMA_FUTURE_TOLERANCE_S = 1.0  # clocks of shards on other hosts may differ a little

OnGamma = Callable[[tuple[str, ...], bytes, float], None]
"""(the session's agents, the payload, its arrival time on the loop's clock)."""
OnReady = Callable[[str, float], None]
"""(a vehicle, the wall time at which it was ready)."""
Tap = Callable[[str, str, bytes], None]
"""A ground monitor's listener: (kind: ready, state or summary; the vehicle; the payload)."""


class GammaSessionLike(Protocol):
    vehicles: tuple[str, ...]
    sent: int

    async def open(self) -> None: ...
    async def close(self) -> None: ...
    def publish(self, vehicle: str, payload: bytes) -> None: ...
    def announce_ready(self, vehicle: str, wall_time: float) -> None: ...
    def put(self, kind: str, vehicle: str, payload: bytes) -> None:
        """Publish on ``tcpf/<mission>/<kind>/<vehicle>`` (the monitor's feed)."""
        ...


class GammaTransport(Protocol):
    def busy(self, vehicles: list[VehicleConfig]) -> list[str]:
        """What the sessions of these vehicles could not open now, one line each."""
        ...

    def session(
        self, vehicles: list[VehicleConfig], on_gamma: OnGamma, on_ready: OnReady
    ) -> GammaSessionLike: ...

    def open_error(self, session: GammaSessionLike, exc: Exception) -> str | None:
        """One line for a session that failed to open, None for an error not its own."""
        ...

    def tap(self, on_sample: Tap) -> TapSession:
        """A ground monitor's session, which hears what the fleet's sessions ``put``."""
        ...


class TapSession(Protocol):
    async def open(self) -> None: ...
    async def close(self) -> None: ...


class GammaBus:
    def __init__(
        self,
        m: Mission,
        local: list[VehicleConfig],
        transport: GammaTransport,
        key: bytes | None,
        wall_clock: Callable[[], float],
        say: Callable[[str], None],
    ) -> None:
        names = [v.name for v in m.vehicles]
        self.m, self.transport, self.key, self.wall_clock, self.say = (
            m,
            transport,
            key,
            wall_clock,
            say,
        )
        self.gidx = {n: k for k, n in enumerate(names)}
        self.local = list(local)
        self.local_names = [v.name for v in local]
        self.schedule = LinkSchedule(names, m.network)
        seed = m.network.seed * 1000 + sum(self.gidx[n] for n in self.local_names)
        radio = m.network.radio
        self.radio = None if radio is None else RangeRadio(mission_paths(m), radio)
        self.filter = ReceiveFilter(
            self.schedule, m.network.loss_probability, m.network.delay_s, seed, self.radio
        )
        self.listeners: dict[str, list[int]] = {
            n: [
                r
                for r, rn in enumerate(self.local_names)
                if self.schedule.base[self.gidx[rn], self.gidx[n]]
            ]
            for n in names
        }
        """Sender -> the rows of the hosted agents that have it as a neighbour."""
        self.scripted = sorted(
            {o.vehicle for o in m.network.session_outages} & set(self.local_names)
        )
        """Hosted vehicles whose session the mission closes and reopens: each has its own."""
        self.sessions: list[GammaSessionLike] = []
        self.session_of: dict[str, GammaSessionLike] = {}
        self.ready: dict[str, float] = {}
        """Wall time at which each vehicle of the fleet said it was ready (start barrier)."""
        self.t0_wall: float | None = None
        """Mission t = 0 on the shared wall clock; samples before it are ignored."""
        self.outages: list[dict[str, Any]] = []
        """Scripted session outages of hosted vehicles, as they happened."""
        self._up = dict.fromkeys(self.local_names, True)
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self.received = 0
        self.rejected: dict[str, int] = {}
        self.remote = self._flown_elsewhere(names)
        """The hosted vehicles' neighbours that are flown elsewhere (an agent's: all)."""
        self.heard_remote_t = 0.0
        """Mission time at which gamma from a vehicle flown elsewhere last came, or a scripted
        outage of a hosted session ended (0 until then: silence counts from t = 0)."""

    def _flown_elsewhere(self, names: list[str]) -> list[str]:
        hosted = set(self.local_names)
        base, g = self.schedule.base, self.gidx
        return [n for n in names if n not in hosted and any(base[g[r], g[n]] for r in hosted)]

    # ------------------------------------------------------------ sessions
    def busy(self) -> list[str]:
        return self.transport.busy(self.local)

    async def open(self) -> None:
        shared = [v for v in self.local if v.name not in self.scripted]
        groups = [shared] if shared else []
        groups += [[v] for v in self.local if v.name in self.scripted]
        for group in groups:
            s = self.transport.session(group, self._on_gamma, self._on_ready)
            try:
                await s.open()
            except Exception as exc:
                why = self.transport.open_error(s, exc)
                if why is None:
                    raise
                raise StartupError(why) from None
            self.sessions.append(s)
            self.session_of.update((v.name, s) for v in group)

    async def close(self) -> None:
        for task in self._tasks.values():
            with contextlib.suppress(Exception):  # said when it failed
                await task
        for s in self.sessions:
            await s.close()

    # -------------------------------------------------------- start barrier
    def _on_ready(self, who: str, wall: float) -> None:
        if who in self.gidx:
            self.ready[who] = wall

    def announce_ready(self) -> None:
        for n in self.local_names:
            self.session_of[n].announce_ready(n, self.ready[n])

    def all_ready(self) -> bool:
        return all(n in self.ready for n in self.gidx)

    def not_ready(self) -> list[str]:
        return [n for n in self.gidx if n not in self.ready]

    # ---------------------------------------------------------------- out
    def publish(self, msgs: list[GammaMessage]) -> None:
        for msg in msgs:
            self.session_of[msg.sender].publish(msg.sender, encode(msg, self.key))

    def put(self, kind: str, vehicle: str, payload: bytes) -> None:
        """For the ground monitor (gcs.run.state_out): on the vehicle's session."""
        self.session_of[vehicle].put(kind, vehicle, payload)

    # ----------------------------------------------------------------- in
    def reject(self, kind: str, n: int = 1) -> None:
        if n:
            self.rejected[kind] = self.rejected.get(kind, 0) + n

    def mission_time(self) -> float:
        """Mission time t (0 = start of the coordinated phase) from the shared wall clock."""
        assert self.t0_wall is not None
        return self.wall_clock() - self.t0_wall

    def _on_gamma(self, receivers: tuple[str, ...], data: bytes, arrival: float) -> None:
        try:
            msg = decode(data, self.key)
        except PayloadError as exc:
            self.reject(exc.kind)
            return
        if self.t0_wall is None:
            return
        if msg.sender not in self.gidx:
            self.reject("unknown sender")
            return
        now = self.mission_time()
        age = now - msg.t_sent
        if age > self.m.coordination.stale_after_s or age < -GAMMA_FUTURE_TOLERANCE_S:
            self.reject("stale or future send time")
            return
        if msg.sender in self.remote:
            self.heard_remote_t = max(self.heard_remote_t, now)
        for row in self.listeners[msg.sender]:
            receiver = self.local_names[row]
            if receiver in receivers:
                if self.outages:
                    self._note_recovery(receiver, msg.sender, now)
                self.filter.offer(self.gidx[receiver], msg, now)

    def due(self, t: float, row_of_global: dict[int, int]) -> list[tuple[int, GammaMessage]]:
        """The messages delivered at t: (row of the hosted receiver, message); those in flight
        to a session that has closed since are lost."""
        return [
            (row_of_global[r], msg)
            for r, msg in self.filter.due(t)
            if self._up[self.local_names[row_of_global[r]]]
        ]

    def silence_s(self, t: float) -> float | None:
        """How long before mission time t gamma last came from a vehicle flown elsewhere;
        None: there is none, or a hosted session is closed by the script (an outage the
        mission asked for)."""
        if not self.remote or not all(self._up.values()):
            return None
        return t - self.heard_remote_t

    # ---------------------------------------------------- scripted outages
    def script(self, t: float) -> None:
        """Close or reopen the session of a hosted vehicle as ``session_outages`` say; the
        work runs in tasks (zenoh's calls in an executor), never in the control tick."""
        down = self.schedule.session_down(t)
        for name in self.scripted:
            up = not down[self.gidx[name]]
            if up == self._up[name]:
                continue
            self._up[name] = up
            if up:
                rec = next(o for o in reversed(self.outages) if o["vehicle"] == name)
                rec["reopened_at_s"] = t
                self.heard_remote_t = max(self.heard_remote_t, t)  # silence counts anew
            else:
                self.outages.append(
                    {
                        "vehicle": name,
                        "closed_at_s": t,
                        "reopened_at_s": None,
                        "first_gamma_after_reopen_s": None,
                    }
                )
            self.say(f"zenoh session of {name} {'reopened' if up else 'closed'} (scripted)")
            self._tasks[name] = asyncio.create_task(
                self._set_session(self.session_of[name], up, self._tasks.get(name))
            )

    async def _set_session(
        self, s: GammaSessionLike, up: bool, before: asyncio.Task[None] | None
    ) -> None:
        if before is not None:
            await before
        try:
            await (s.open() if up else s.close())
        except Exception as exc:  # the transport's own error: the vehicle flies on without gamma
            what = f"{'open' if up else 'close'} failed"
            self.say(f"zenoh session of {', '.join(s.vehicles)}: {what}: {exc}")

    def _note_recovery(self, receiver: str, sender: str, now: float) -> None:
        """How long after its reopening a session first heard a neighbour again."""
        for o in reversed(self.outages):
            if o["vehicle"] == receiver and sender != receiver:
                if o["reopened_at_s"] is not None and o["first_gamma_after_reopen_s"] is None:
                    o["first_gamma_after_reopen_s"] = now - o["reopened_at_s"]
                return

    # ------------------------------------------------------------- figures
    def figures(self) -> dict[str, Any]:
        """summary.json's ``network`` section."""
        f = self.filter
        return {
            "gamma_sent": sum(s.sent for s in self.sessions),
            "gamma_received": self.received,
            "gamma_dropped": f.dropped,
            "gamma_dropped_by_schedule": f.dropped_link,
            "gamma_dropped_by_loss": f.dropped_loss,
            **({} if self.radio is None else {"gamma_dropped_by_range": f.dropped_range}),
            "gamma_rejected": sum(self.rejected.values()),
            "gamma_rejected_by_kind": dict(self.rejected),
            "gamma_authenticated": self.key is not None,
            "session_outages": self.outages,
        }
