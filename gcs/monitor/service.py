"""The ground monitor of a fleet whose law flies onboard (``gcs agent``) or in shards
(``gcs run --publish-state``): it flies nothing and commands nothing. It joins the fleet's zenoh
network, hears each vehicle's readiness, steps and summary (gcs.run.state_out), and from them
makes what ``gcs run`` of the whole fleet makes: the progress line, Foxglove live and
flight.mcap, log.csv and a summary.json of the same shape, whose flight figures it computes
over the whole fleet (gcs.summary) and whose other sections it puts together from the
summaries the vehicles sent (gcs.monitor.merge).

It ends when every vehicle's summary has come, or ``silence_s`` after the last step it heard
(a vehicle that never sent its summary makes the flight ``aborted``, named in ``reason``), or
``wait_s`` after it started without any step (nothing heard: exit 3 at the command line).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gcs.fleet.plan import build_plan
from gcs.flightlog import NUMERIC, FlightLogWriter, StepFrame, StepKeeper
from gcs.mission.schema import Mission
from gcs.monitor.assemble import FrameAssembler
from gcs.monitor.merge import merged_sections, merged_status, vehicle_sections
from gcs.monitor.options import MonitorOptions
from gcs.network.payload import PayloadError
from gcs.network.state_payload import decode_states, decode_summary, monitor_key
from gcs.run.errors import StartupError
from gcs.run.gamma_bus import GammaTransport, common_start
from gcs.run.gamma_zenoh import ZenohTransport
from gcs.run.progress import progress_line, say_on_stderr, show_progress
from gcs.run.record import process_figures
from gcs.summary import LOG_COLUMNS, build_summary, write_summary
from gcs.viewer.recorder import MCAP_NAME, FoxgloveRecorder

__all__ = ["MonitorOptions", "Monitor", "monitor_mission"]

POLL_S = 0.1


_SAY = say_on_stderr("gcs monitor")


class Monitor:
    def __init__(
        self,
        m: Mission,
        opt: MonitorOptions,
        transport: GammaTransport | None = None,
        clock: Callable[[], float] = time.perf_counter,
        wall_clock: Callable[[], float] = time.time,
        say: Callable[[str], None] = _SAY,
    ) -> None:
        self.m, self.opt, self.clock, self.wall_clock, self.say = m, opt, clock, wall_clock, say
        self.names = [v.name for v in m.vehicles]
        if transport is None:
            transport = ZenohTransport.of(m, opt, clock)
        self.transport = transport
        self.key = None if opt.signing_key is None else monitor_key(opt.signing_key)
        self.plan = build_plan(m)
        dt = 1.0 / m.mission.control_rate_hz
        self.frames = FrameAssembler(self.names, len(self.names), dt, self.plan.pre_s, opt.lag_s)
        self.ready: dict[str, float] = {}
        self.reports: dict[str, dict[str, Any]] = {}
        """Each flying process's summary, by the name it was sent under."""
        self.rejected: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.last_state_at: float | None = None
        self.received_bytes = 0
        self.recorder: FoxgloveRecorder | None = None
        self._t0_wall: float | None = None
        self._last_progress = -1e9
        self._log: FlightLogWriter | None = None
        self.keeper = StepKeeper(self.names, LOG_COLUMNS)

    # ------------------------------------------------------------------ in
    def _reject(self, kind: str) -> None:
        self.rejected[kind] = self.rejected.get(kind, 0) + 1

    def on_sample(self, kind: str, who: str, data: bytes) -> None:
        if who not in self.names:
            self._reject("unknown sender")
            return
        self.received_bytes += len(data)
        try:
            if kind == "ready":
                self.ready[who] = float(data.decode())
            elif kind == "state":
                self._on_state(who, data)
            elif kind == "summary":
                sender, summary = decode_summary(data, self.key)
                if sender != who:
                    raise PayloadError("sender is not its key's")
                if who not in self.reports:
                    self.reports[who] = summary
        except PayloadError as exc:
            self._reject(exc.kind)
        except (ValueError, UnicodeDecodeError):
            self._reject("malformed")

    def _on_state(self, who: str, data: bytes) -> None:
        batch = decode_states(data, self.key)
        if batch.sender != who:
            raise PayloadError("sender is not its key's")
        if batch.table.shape[1] != len(NUMERIC) or batch.links_up.shape[1] != len(self.names):
            raise PayloadError("malformed")
        if batch.seq <= self._seq.get(who, 0):
            raise PayloadError("replayed or out of order")
        self._seq[who] = batch.seq
        self.frames.add(batch)
        self.last_state_at = self.clock()

    # ----------------------------------------------------------------- out
    def _open_sinks(self) -> None:
        out = self.opt.out_dir
        out.mkdir(parents=True, exist_ok=True)
        if self.opt.mcap or self.opt.foxglove is not None:
            live = self.opt.foxglove
            try:
                self.recorder = FoxgloveRecorder(
                    self.names,
                    self.plan.paths,
                    mcap_path=out / MCAP_NAME if self.opt.mcap else None,
                    live=live,
                    server_name=f"gcs monitor {self.m.mission.name}",
                )
            except RuntimeError as exc:
                why = str(exc).split(": ", 1)[-1]
                raise StartupError(f"cannot open Foxglove's view or {MCAP_NAME}: {why}") from None
            if live is not None:
                self.say(f"Foxglove live view on ws://{live.host}:{self.recorder.port}")
        self._log = FlightLogWriter(out / "log.csv", self.names)

    def _t0_wall_of(self, frame: StepFrame) -> float:
        """Mission t = 0 on the wall clock: from the start barrier, as the vehicles take it
        (the latest ready time + the margin + T_pre), or, not having heard it, now."""
        if self._t0_wall is None:
            if len(self.ready) == len(self.names):
                start = common_start(self.ready)
                self._t0_wall = start + self.plan.pre_s
            else:
                self._t0_wall = self.wall_clock() - frame.t
        return self._t0_wall

    def _drain(self, final: bool = False) -> None:
        for frame in self.frames.frames(final):
            assert self._log is not None
            self._log.write(frame, rows=~np.isnan(frame.col("gamma")))  # heard so far
            self.keeper.keep(frame)
            if self.recorder is not None:
                wall = self._t0_wall_of(frame) + frame.t
                self.recorder.write(frame, round(wall * 1e9), wall)
            now = self.clock()
            if self.opt.progress is not None and now - self._last_progress >= 0.5:
                show_progress(self.opt.progress, progress_line(frame, self.names))
                self._last_progress = now

    def _covered(self) -> bool:
        covered = {n for s in self.reports.values() for n in s.get("shard", [])}
        return all(n in covered for n in self.names)

    async def _watch(self) -> None:
        start = self.clock()
        said_ready: set[str] = set()
        while True:
            await asyncio.sleep(POLL_S)
            for n in sorted(self.ready.keys() - said_ready):
                self.say(f"{n} ready ({len(self.ready)} of {len(self.names)})")
                said_ready.add(n)
            self._drain()
            now = self.clock()
            if self._covered():
                return
            if self.last_state_at is None:
                if now - start > self.opt.wait_s:
                    raise StartupError(
                        f"no vehicle's steps heard within {self.opt.wait_s:g} s (ready: "
                        f"{', '.join(sorted(self.ready)) or 'none'}); are the agents started "
                        "with the same mission, zenoh network and key?"
                    )
            elif now - self.last_state_at > self.opt.silence_s:
                return

    async def run(self) -> dict[str, Any]:
        wall0 = self.clock()
        self._open_sinks()
        tap = self.transport.tap(self.on_sample)
        try:
            await tap.open()
            await self._watch()
            self._drain(final=True)
        finally:
            with contextlib.suppress(Exception):
                await tap.close()
            if self._log is not None:
                self._log.close()
            if self.recorder is not None:
                self.recorder.close()
        return self.summary(self.clock() - wall0)

    # ------------------------------------------------------------- summary
    def monitor_figures(self) -> dict[str, Any]:
        return {
            "vehicles": self.frames.figures(),
            "summaries_from": sorted(self.reports),
            "received_bytes": self.received_bytes,
            "rejected": sum(self.rejected.values()),
            "rejected_by_kind": dict(self.rejected),
            "authenticated": self.key is not None,
        }

    def summary(self, wall: float) -> dict[str, Any]:
        status, reason = merged_status(self.names, self.reports)
        extra = merged_sections(self.reports)
        extra["process"] = process_figures()
        extra["shard"] = list(self.names)
        extra["monitor"] = self.monitor_figures()
        if reason:
            extra["reason"] = reason
        sim_time = max(
            (float(s.get("sim_time_s") or 0.0) for s in self.reports.values()), default=0.0
        )
        log = self.keeper.log()
        mode, coordination = "monitor", self.m.coordination.mode
        if len(log.t):
            out = build_summary(
                log,
                self.plan.paths,
                status=status,
                mode=mode,
                coordination=coordination,
                section=self.m.mission,
                sim_time_s=sim_time,
                wall_time_s=wall,
                extra=extra,
            )
            for n, sec in vehicle_sections(self.reports).items():
                for k, v in sec.items():
                    out["vehicles"].setdefault(n, {}).setdefault(k, v)
                if n in out["vehicles"] and "arrival_time_s" in sec:
                    out["vehicles"][n]["arrival_time_s_onboard"] = sec["arrival_time_s"]
        else:
            out = {
                "status": status,
                "mode": mode,
                "coordination": coordination,
                "sim_time_s": sim_time,
                "wall_time_s": wall,
                **extra,
                "vehicles": vehicle_sections(self.reports),
            }
        write_summary(self.opt.out_dir / "summary.json", out)
        return out


async def monitor_mission(m: Mission, opt: MonitorOptions, **parts: Any) -> dict[str, Any]:
    return await Monitor(m, opt, **parts).run()
