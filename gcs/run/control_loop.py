"""The control loop of ``gcs run``: a periodic clock around :class:`gcs.fleet.tick.FleetTick`.

Each period: wake on the grid, judge the real-time gate, script the session outages, take the
gamma due now, watch the vehicles, run the tick (no I/O), send its commands, publish its gamma,
log its step. A tick that comes late is run at once and the ones it overtook are skipped: a
loop that ran them back to back fell further behind under load and sent ever older commands.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncGenerator, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from gcs.fleet.phase import Phase
from gcs.fleet.separation import Breach
from gcs.fleet.tick import FleetTick, TickIn
from gcs.flightlog import StepFrame, StepRecord, step_frame
from gcs.mavlink.codec import mavlink2
from gcs.run.gamma_bus import GammaBus
from gcs.run.link import LinkError, VehicleLink
from gcs.run.progress import progress_line, show_progress
from gcs.run.realtime_gate import Preflight, RealtimeGate
from gcs.run.truth import truth_rows
from gcs.run.vehicle_watch import VehicleWatch

__all__ = ["ControlLoop", "LoopStats", "periodic"]

_COORDINATED = int(Phase.COORDINATED)  # an int: numpy compares an IntEnum member slowly


@dataclass
class LoopStats:
    latencies_ms: list[float] = field(default_factory=list)
    """From the newest ODOMETRY's arrival to the command sent from it."""
    step_ms: list[float] = field(default_factory=list)
    """Time from waking up at a tick to the last command sent."""
    lateness_ms: list[float] = field(default_factory=list)
    """How late each tick woke up."""
    deadline_misses: int = 0
    ticks_skipped: int = 0
    """Ticks more than one period overdue when the one before them was done: not run."""
    steps: int = 0

    def figures(self) -> dict[str, Any]:
        """summary.json's ``control`` timing figures."""
        lat = self.latencies_ms
        return {
            "latency_ms": {
                "p50": _pct(lat, 50),
                "p99": _pct(lat, 99),
                "max": max(lat, default=None),
            },
            "deadline_misses": self.deadline_misses,
            "ticks_skipped": self.ticks_skipped,
            "step_ms": {"p50": _pct(self.step_ms, 50), "p99": _pct(self.step_ms, 99)},
            "tick_lateness_ms": {
                "p50": _pct(self.lateness_ms, 50),
                "p99": _pct(self.lateness_ms, 99),
                "max": max(self.lateness_ms, default=None),
            },
            "steps": self.steps,
        }


def _pct(xs: list[float], q: float) -> float | None:
    return float(np.percentile(xs, q)) if xs else None


async def periodic(
    clock: Callable[[], float], start: float, dt: float, stats: LoopStats
) -> AsyncGenerator[tuple[int, float], None]:
    """Tick k of the grid start + k dt, as (k, how late it woke, s), for ``async for``. After
    each tick the next is the latest one due: a late tick does not queue up the ones before
    it, each of which would command from the same state, ever later."""
    k = 0
    while True:
        target = start + k * dt
        await asyncio.sleep(max(0.0, target - clock()))
        await asyncio.sleep(0)  # let datagrams that queued up meanwhile be read first
        late = clock() - target
        stats.lateness_ms.append(late * 1e3)
        if late > dt:
            stats.deadline_misses += 1
        yield k, late
        k_next = max(k + 1, math.floor((clock() - start) / dt))
        stats.ticks_skipped += k_next - k - 1
        k = k_next


class ControlLoop:
    def __init__(
        self,
        tick: FleetTick,
        links: Sequence[VehicleLink],
        bus: GammaBus,
        watch: VehicleWatch,
        gate: RealtimeGate,
        clock: Callable[[], float],
        say: Callable[[str], None],
        progress: TextIO | None = None,
    ) -> None:
        self.tick, self.links, self.bus, self.watch, self.gate = tick, links, bus, watch, gate
        self.clock, self.say, self.progress = clock, say, progress
        self.stats = LoopStats()
        self.preflight: Preflight | None = None
        """The real-time gate's figures over the hover before t = 0."""
        self._trips_from: list[int] | None = None
        """Each link's count of round trips when the pre-flight window began."""
        self._timesync_due = 0
        """Control periods until the next TIMESYNC requests."""
        self.realtime_hold: str | None = None
        """Why the gate's hard limits held the fleet in flight (None: they did not)."""
        self.fleet_hold: Breach | None = None
        """Two vehicles came closer than mission.hold_separation_m: the fleet was held."""
        self._disarms: dict[int, asyncio.Task[None]] = {}
        self._ending = False
        self._cols: list[int] = []
        self._row_of_global: dict[int, int] = {}
        self._last_progress = -math.inf

    async def fly(
        self,
        start: float,
        dt: float,
        limit_t: float,
        on_step: Callable[[int, StepFrame], None],
    ) -> tuple[str, float]:
        """Fly from the loop clock's ``start`` until the controller has finished (completed),
        the gate refused (refused), the fleet was held or the time limit came (aborted);
        ``on_step(k, frame)`` logs each step (k: the tick's index on the grid from
        ``start``). The status and the last mission time."""
        bus = self.bus
        self._cols = [bus.gidx[n] for n in bus.local_names]
        self._row_of_global = {g: r for r, g in enumerate(self._cols)}
        self._last_progress = -math.inf
        t = 0.0
        async with contextlib.aclosing(periodic(self.clock, start, dt, self.stats)) as ticks:
            async for k, late in ticks:
                t = bus.mission_time()
                status = self._period(k, t, late, on_step)
                if status is None and t > limit_t:
                    status = "aborted"
                if status is not None:
                    return status, t
        return "aborted", t  # (the clock's ticks never end)

    def _period(
        self, k: int, t: float, late: float, on_step: Callable[[int, StepFrame], None]
    ) -> str | None:
        """One period at mission time t: the status if the flight ends with it."""
        tick, bus = self.tick, self.bus
        now = self.clock()
        ages = [now - lk.odometry_at for lk in self.links]
        if self._gate(t, late, ages):
            return "refused"
        bus.script(t)
        due = bus.due(t, self._row_of_global)
        self.watch.update(now, t)
        links = self.links
        truth = truth_rows([lk.truth for lk in links], now)
        out = tick(
            k,
            TickIn(
                t,
                np.array([lk.odometry_row for lk in links]),
                np.array([lk.landed for lk in links]),
                np.array([lk.armed for lk in links]),
                due,
                np.array(ages),
                *((None, None) if truth is None else truth),
            ),
        )
        bus.received += out.received
        bus.reject("replayed or out of order", out.replayed)
        for line in out.separation:
            self.say(line)
        if tick.watch.breach is not None and self.fleet_hold is None:
            self.fleet_hold = tick.watch.breach  # the loop ends after this tick
            self._ending = True
        self._send(out.command, out.idle, out.rates_frd, out.thrust)
        self.stats.step_ms.append((self.clock() - now) * 1e3)
        bus.publish(out.gamma_out)
        adj = bus.schedule.adjacency(t)[self._cols]
        if bus.radio is not None:  # model = "range": as a message sent now would be judged
            adj = adj & bus.radio.in_range(self._cols, out.step.gamma)
        frame = step_frame(
            StepRecord(out.step, out.x, out.v, out.R, out.rates_frd, out.thrust, adj, out.x_true)
        )
        on_step(k, frame)
        self.stats.steps += 1
        if self.progress is not None and now - self._last_progress >= 0.5:
            show_progress(self.progress, progress_line(frame, bus.local_names))
            self._last_progress = now
        if tick.ctrl.finished:
            return "completed"
        return "aborted" if self._ending else None

    def _send(self, command: Any, idle: Any, rates_frd: Any, thrust: Any) -> None:
        sent_at = self.clock()
        rates, thrusts = rates_frd.tolist(), thrust.tolist()  # plain floats, once a period
        for i, (lk, to_command, to_idle) in enumerate(
            zip(self.links, command.tolist(), idle.tolist(), strict=True)
        ):
            if to_command:
                lk.send_rates(rates[i], thrusts[i])
                self.stats.latencies_ms.append((sent_at - lk.odometry_at) * 1e3)
            elif to_idle:
                # landed (its land detector said so): zero thrust until disarmed
                lk.send_rates([0.0, 0.0, 0.0], 0.0)
                self._disarm_once(i)

    def _gate(self, t: float, lateness_s: float, ages: list[float]) -> bool:
        """Sample the pre-flight window, judge it at t = 0 (True: refused), then watch the hard
        limits in flight (past one, the fleet is held: the loop ends after this tick); ages:
        each vehicle's newest ODOMETRY's, s."""
        if t < 0.0:
            self.gate.sample(t, lateness_s, ages, [lk.odometry_count for lk in self.links])
            if t >= -self.gate.cfg.window_s:
                if self._trips_from is None:
                    self._trips_from = [len(lk.round_trips_s) for lk in self.links]
                self._timesync_due -= 1
                if self._timesync_due <= 0:  # ten round trips a second a vehicle
                    self._timesync_due = max(1, round(0.1 * self.gate.control_hz))
                    for lk in self.links:
                        lk.request_timesync()
            return False
        if self.preflight is None:
            start = self._trips_from or [0] * len(self.links)
            trips = {lk.name: lk.round_trips_s[k:] for lk, k in zip(self.links, start, strict=True)}
            self.preflight = self.gate.preflight(trips)
            if self.preflight.refusal is not None:
                self.say(f"refused before t = 0: {self.preflight.refusal}")
                return True
            return False
        gone = self.watch.gone()
        live = [a for a, lk in zip(ages, self.links, strict=True) if lk.name not in gone]
        why = self.gate.in_flight(lateness_s, live)
        if why is None and bool((self.tick.ctrl.phase == _COORDINATED).any()):
            # gamma matters in the coordinated phase only (a neighbour that landed is silent)
            why = self.gate.network_lost(self.bus.silence_s(t), self.bus.remote)
        if why is not None and self.realtime_hold is None:
            self.realtime_hold = why
            self._ending = True
            self.say(f"fleet held: {why}")
        return False

    def reason(self) -> str:
        """Why the loop ended early, as summary.json's ``reason`` says it ('' if it did not)."""
        if self.fleet_hold is not None:
            return self.fleet_hold.line()
        if self.realtime_hold is not None:
            return f"fleet held: {self.realtime_hold}"
        if self.preflight is not None and self.preflight.refusal is not None:
            return f"refused before t = 0: {self.preflight.refusal}"
        return ""

    def _disarm_once(self, i: int) -> None:
        """Disarm a vehicle that has landed, in a task (once; the mission's end disarms again)."""
        if i in self._disarms:
            return
        lk = self.links[i]

        async def disarm() -> None:
            with contextlib.suppress(LinkError):
                await lk.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)

        self._disarms[i] = asyncio.create_task(disarm())

    async def close(self) -> None:
        for task in self._disarms.values():
            with contextlib.suppress(Exception):
                await task
