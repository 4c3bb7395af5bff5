"""The ground service: fly a mission's vehicles (all, or a shard) over MAVLink, exchange gamma
over zenoh, and write the same log and summary as ``gcs sim``.

Sequence: (spawn the simulators) -> wait for every heartbeat -> read MPC_THR_HOVER and
COM_OF_LOSS_T -> stream idle setpoints -> arm -> OFFBOARD (ACK and heartbeat checked) -> start
barrier over zenoh (every vehicle of the mission ready; start = the latest ready time + 0.5 s)
-> take-off, coordinated phase, hold, landing, all by :class:`gcs.fleet.controller.FleetController`
at ``control_rate_hz`` on the wall clock -> disarm -> summary. Mission time t = 0 is told to
each simulator with MAV_CMD_USER_1 (param1 = seconds until t = 0) so that disturbance windows
match.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import resource
import sys
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO, TypeVar, cast

import numpy as np
import zenoh

from gcs.check import mission_signing_key
from gcs.fleet.controller import FleetController
from gcs.fleet.plan import FlightPlan, build_plan
from gcs.fleet.separation import Breach
from gcs.fleet.tick import FleetTick, TickIn
from gcs.flightlog import PHASE_NAMES, FlightLogWriter, StepRecord, read_log
from gcs.mavlink.codec import mavlink2
from gcs.mavlink.conventions import MISSION_START_COMMAND
from gcs.mavlink.px4_modes import AutoSubMode, MainMode
from gcs.mission.schema import Mission, VehicleConfig
from gcs.network.neighbours import ReceiveFilter
from gcs.network.payload import PayloadError, decode, encode, gamma_key
from gcs.network.schedule import LinkSchedule
from gcs.run.gamma_zenoh import GammaSession, endpoint
from gcs.run.link import LinkError, VehicleLink
from gcs.run.px4_sitl import Px4Instance, spawn_px4
from gcs.run.realtime import raise_priority
from gcs.run.realtime_gate import Preflight, RealtimeGate
from gcs.run.spawn import (
    Ports,
    busy_simulator_ports,
    busy_tcp_ports,
    group_vehicles,
    spawn_vehicles,
)
from gcs.summary import build_summary, controller_figures, write_summary
from gcs.viewer.recorder import MCAP_NAME, FoxgloveRecorder, LiveView

__all__ = ["RunOptions", "run_mission", "StartupError"]

OFFBOARD, AUTO, AUTO_LAND = int(MainMode.OFFBOARD), int(MainMode.AUTO), int(AutoSubMode.LAND)
AUTO_LOITER = int(AutoSubMode.LOITER)
HEARTBEAT_TIMEOUT_MIN_S = 5.0
"""5 heartbeat periods: the 100+ Hz telemetry is the proof of life that counts; a 1 Hz
heartbeat lost twice in a row (a full socket buffer under load) must not lose a vehicle."""
ORIGIN_TOLERANCE_M = 0.5
GAMMA_FUTURE_TOLERANCE_S = 1.0  # clocks of shards on other hosts may differ a little
ODOMETRY_PER_CONTROL = 4
"""ODOMETRY is asked for at 4x the control rate, so that the newest sample is never much older
than a fraction of a period; PX4 (and vehicle-sim) send it at most at EKF2's 100 Hz."""
IDLE_SETPOINT_S = 0.02
"""Zero-rate setpoints before the take-off: 50 Hz (PX4 wants more than 2 Hz for OFFBOARD)."""
T = TypeVar("T")
READY_SILENT_S = 3.0
"""A vehicle that sends no SYS_STATUS for this long after connecting reports no pre-arm state."""


def _process_figures() -> dict[str, float]:
    """This process's CPU time and peak memory so far (the simulators report their own)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return {"cpu_s": ru.ru_utime + ru.ru_stime, "max_rss_mb": ru.ru_maxrss / 1024}


def _mode_name(main_mode: int) -> str:
    try:
        return MainMode(main_mode).name
    except ValueError:
        return f"main mode {main_mode}"


class StartupError(RuntimeError):
    """The fleet could not be brought to the start (missing heartbeats, refused commands)."""


@dataclass(frozen=True)
class RunOptions:
    out_dir: Path
    vehicles: tuple[str, ...] | None = None
    """The shard this process flies (None: the whole mission)."""
    spawn: bool = True
    count: int = 1
    ports: Ports = Ports()
    zenoh_host: str = "127.0.0.1"
    zenoh_base_port: int = 7447
    zenoh_router: tuple[str, ...] = ()
    """Zenoh routers to connect to as a client (``--zenoh-router``): shards on other hosts meet
    there. Empty: peers on ``tcp/<zenoh_host>:<zenoh_base_port + instance>``."""
    heartbeat_timeout_s: float = 15.0
    vehicle_timeout_s: float = 1.5
    """A vehicle whose heartbeat or telemetry stops for longer is marked lost."""
    start_timeout_s: float = 30.0
    align_origins: bool = False
    """Take each vehicle's start position as the mission's initial position (PX4 SITL)."""
    progress: TextIO | None = None
    px4_dir: Path | None = None
    """A PX4 SITL build: start one PX4 SIH instance per vehicle instead of vehicle-sim."""
    px4_params: tuple[tuple[str, float], ...] = ()
    """Extra PX4 parameters for every instance (--px4-param), applied last."""
    px4_ulog: bool = False
    """Let PX4 write its ulog files (off by default)."""
    ready_timeout_s: float = 60.0
    """How long the vehicles may take to pass their pre-arm checks (PX4: EKF2 aligning)."""
    realtime: bool = True
    """Raise the control loop's scheduling priority where allowed (gcs.run.realtime)."""
    foxglove: LiveView | None = None
    """Serve the flight live over Foxglove's WebSocket protocol (``--foxglove``)."""
    mcap: bool = True
    """Write ``flight.mcap``."""


@dataclass
class _Stats:
    latencies_ms: list[float] = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)
    """Time from waking up at a tick to the last command sent."""
    lateness_ms: list[float] = field(default_factory=list)
    """How late each tick woke up."""
    deadline_misses: int = 0
    ticks_skipped: int = 0
    """Ticks more than one period overdue when the one before them was done: not run (a loop
    that ran them back to back fell further behind under load and sent ever older commands)."""
    steps: int = 0
    gamma_received: int = 0
    gamma_rejected: int = 0
    gamma_rejected_by_kind: dict[str, int] = field(default_factory=dict)


def _pct(xs: list[float], q: float) -> float | None:
    return float(np.percentile(xs, q)) if xs else None


class FleetService:
    def __init__(
        self,
        m: Mission,
        opt: RunOptions,
        clock: Callable[[], float] = time.perf_counter,
        wall_clock: Callable[[], float] = time.time,
    ):
        """``clock`` times the loop (monotonic); ``wall_clock`` is the one the shards share
        (seconds since 1970): the start barrier, mission time, the logs' wall times."""
        self.m, self.opt, self.clock, self.wall_clock = m, opt, clock, wall_clock
        names = [v.name for v in m.vehicles]
        local = list(opt.vehicles) if opt.vehicles else names
        self.all_names = names
        self.local = [v for v in m.vehicles if v.name in local]
        self.local_names = [v.name for v in self.local]
        self.gidx = {n: k for k, n in enumerate(names)}
        self.row_of_global = {self.gidx[n]: r for r, n in enumerate(self.local_names)}
        """Fleet index of a hosted vehicle -> its row in this process's arrays."""
        self.signing_key = mission_signing_key(m)
        self.gamma_key = gamma_key(self.signing_key) if self.signing_key is not None else None
        self.links = [
            VehicleLink(
                v.name,
                v.instance + 1,
                opt.ports.ground(v.instance),
                (opt.ports.host, opt.ports.vehicle(v.instance)),
                clock,
                signing_key=self.signing_key,
            )
            for v in self.local
        ]
        self.procs: list[asyncio.subprocess.Process] = []
        self.proc_vehicles: list[list[VehicleConfig]] = []
        """The vehicles each process of ``procs`` simulates (one group, or one PX4 instance)."""
        self._exit_reported: set[int] = set()
        self.px4: list[Px4Instance] = []
        self.ctrl: FleetController | None = None
        self.tick: FleetTick | None = None
        self._disarm_tasks: dict[int, asyncio.Task[None]] = {}
        self.sessions: list[GammaSession] = []
        self.session_of: dict[str, GammaSession] = {}
        """The zenoh session that carries each hosted vehicle's gamma (gcs.run.gamma_zenoh)."""
        self.ready: dict[str, float] = {}
        sub = dataclasses.replace(m, vehicles=tuple(self.local))
        self.sub_mission = sub
        self.schedule = LinkSchedule(names, m.network)
        seed = m.network.seed * 1000 + sum(self.gidx[n] for n in self.local_names)
        self.filter = ReceiveFilter(
            self.schedule, m.network.loss_probability, m.network.delay_s, seed
        )
        self.stats = _Stats()
        self.lost: dict[str, str] = {}
        self._lost_at: dict[str, float] = {}
        self.held: dict[str, str] = {}
        """Vehicles that came back (restarted, or answering after a loss): never flown again."""
        self.t0_wall: float | None = None
        self.t_start_local: float | None = None
        self.aborting = False
        self.fleet_hold: Breach | None = None
        """Two vehicles came closer than mission.hold_separation_m: the fleet was held."""
        self.preflight: Preflight | None = None
        """The real-time gate's figures over the hover before t = 0 (gcs.run.realtime_gate)."""
        self.realtime_hold: str | None = None
        """Why the real-time gate's hard limits held the fleet in flight (None: they did not)."""
        self.origin_ned = np.zeros((len(self.local), 3))
        self._session_up = dict.fromkeys(self.local_names, True)
        self._session_tasks: dict[str, asyncio.Task[None]] = {}
        self.scripted = sorted({o.vehicle for o in m.network.session_outages} & set(local))
        """Hosted vehicles whose session the mission closes and reopens: each has its own."""
        self.listeners: dict[str, list[int]] = {
            n: [
                r
                for r, rn in enumerate(self.local_names)
                if self.schedule.base[self.gidx[rn], self.gidx[n]]
            ]
            for n in names
        }
        """Sender -> the rows of the hosted agents that have it as a neighbour."""
        self.outages: list[dict[str, Any]] = []
        """Scripted zenoh session outages of hosted vehicles, as they happened."""
        self._idle: asyncio.Task[None] | None = None
        self.priority = "normal priority"
        """The control loop's scheduling, as granted (gcs.run.realtime)."""
        self.plan: FlightPlan | None = None
        """The flight plan, built once the vehicles' hover throttles are read."""
        self.recorder: FoxgloveRecorder | None = None
        """flight.mcap and the live view, from the start-up on."""

    # ------------------------------------------------------------ start-up
    def _open_recorder(self) -> None:
        """flight.mcap and the live server, before anything else starts (a port in use is one
        line, and nothing half-started)."""
        if not self.opt.mcap and self.opt.foxglove is None:
            return
        live = self.opt.foxglove
        try:
            self.recorder = FoxgloveRecorder(
                self.local_names,
                None,
                mcap_path=self.opt.out_dir / MCAP_NAME if self.opt.mcap else None,
                fleet_names=self.all_names,
                live=live,
                server_name=f"gcs run {self.m.mission.name}",
            )
        except RuntimeError as exc:  # the SDK's errors, e.g. "FoxgloveError: Failed to bind ..."
            why = str(exc).split(": ", 1)[-1]
            if live is not None and "bind" in why:
                raise StartupError(
                    f"cannot serve Foxglove on {live.host}:{live.port}: {why}"
                ) from None
            raise StartupError(f"cannot write {self.opt.out_dir / MCAP_NAME}: {why}") from None
        if live is not None:
            self._say(f"Foxglove live view on ws://{live.host}:{self.recorder.port}")

    async def _open(self) -> None:
        self._open_recorder()
        if self.opt.spawn and self.opt.px4_dir is None:
            busy = busy_simulator_ports(self.local, self.opt.ports)
            if busy:  # before anything is started: a leftover would answer for the new one
                raise StartupError("cannot start the simulators: " + "; ".join(busy))
        zb, zh = self.opt.zenoh_base_port, self.opt.zenoh_host
        router = list(self.opt.zenoh_router)
        busy = busy_tcp_ports(
            []
            if router
            else [
                (f"{v.name}'s zenoh session (instance {v.instance})", zh, zb + v.instance)
                for v in self.local
            ]
        )
        if busy:
            raise StartupError("cannot open the zenoh sessions: " + "; ".join(busy))
        for link in self.links:
            await link.open()
        if self.opt.spawn and self.opt.px4_dir is not None:
            self.procs, self.px4 = await spawn_px4(
                self.opt.px4_dir,
                self.local,
                self.opt.out_dir,
                self.opt.px4_params,
                self.opt.px4_ulog,
            )
            self.proc_vehicles = [[v] for v in sorted(self.local, key=lambda v: v.instance)]
            if self.m.disturbances:
                self._say(
                    "PX4 SIH has no wind or hold input: the mission's disturbances are not applied"
                )
        elif self.opt.spawn:
            self.procs = await spawn_vehicles(
                self.m,
                self.local,
                self.opt.out_dir,
                self.opt.ports,
                self.opt.count,
                self.signing_key,
            )
            self.proc_vehicles = group_vehicles(self.local, max(1, self.opt.count))
        shared = [v for v in self.local if v.name not in self.scripted]
        groups = [shared] if shared else []
        groups += [[v] for v in self.local if v.name in self.scripted]
        for group in groups:
            mine = {v.name for v in group}
            listen = [] if router else [endpoint(zh, zb, v.instance) for v in group]
            others = router or [
                endpoint(zh, zb, w.instance) for w in self.m.vehicles if w.name not in mine
            ]
            s = GammaSession(
                self.m.mission.name,
                [v.name for v in group],
                listen,
                others,
                self._on_gamma,
                self._on_ready,
                self.clock,
                "client" if router else "peer",
            )
            try:
                await s.open()
            except zenoh.ZError as exc:  # taken since the check above, or not ours to listen on
                where = f"to {', '.join(router)}" if router else f"on {', '.join(listen)}"
                raise StartupError(f"zenoh session {where}: {exc}") from None
            self.sessions.append(s)
            self.session_of.update((v.name, s) for v in group)

    def _exited(self) -> list[tuple[int, list[VehicleConfig], int]]:
        """Processes started here that have ended since last asked: (index, vehicles, code)."""
        out = []
        for k, p in enumerate(self.procs):
            if p.returncode is not None and k not in self._exit_reported:
                self._exit_reported.add(k)
                out.append((k, self.proc_vehicles[k], p.returncode))
        return out

    def _exit_line(self, group: list[VehicleConfig], code: int) -> str:
        first = group[0].instance
        if self.opt.px4_dir is not None:
            what, log = "PX4", self.opt.out_dir / "px4" / str(first) / "console.log"
        else:
            what, log = "vehicle-sim", self.opt.out_dir / "vehicles" / f"instance{first}.log"
        return f"its {what} process (instance {first}) exited with code {code}; see {log}"

    async def _wait_heartbeats(self) -> None:
        end = self.clock() + self.opt.heartbeat_timeout_s
        while self.clock() < end:
            for _, group, code in self._exited():
                raise StartupError(
                    ", ".join(v.name for v in group) + ": " + self._exit_line(group, code)
                )
            for link in self.links:
                link.send_heartbeat()
            if all(link.heartbeat is not None and link.odometry is not None for link in self.links):
                return
            await asyncio.sleep(0.1)
        missing = [lk.name for lk in self.links if lk.heartbeat is None or lk.odometry is None]
        raise StartupError(
            f"no heartbeat/telemetry within {self.opt.heartbeat_timeout_s:g} s from "
            + ", ".join(
                f"{n} (udp {self.opt.ports.ground(self.local[self.local_names.index(n)].instance)})"
                for n in missing
            )
        )

    def _align_origins(self) -> None:
        """Where each vehicle says it stands against where the mission says it stands.

        vehicle-sim shares the mission's local frame, so the two agree. PX4 SITL starts every
        instance's local frame at its own spawn point: with ``align_origins`` the difference is
        taken as that vehicle's frame offset (added to every position it reports); without it,
        a vehicle more than ORIGIN_TOLERANCE_M away is refused, rather than flown from a wrong
        position.
        """
        from gcs.frames import enu_to_ned

        want = enu_to_ned(np.array([v.initial_position_m for v in self.local], dtype=float))
        have = np.array([lk.odometry.pos_ned for lk in self.links])  # type: ignore[union-attr]
        if self.opt.align_origins or self.opt.px4_dir is not None:
            self.origin_ned = want - have
            return
        off = np.linalg.norm(want - have, axis=1)
        bad = [
            f"{v.name} ({d:.2f} m)"
            for v, d in zip(self.local, off, strict=True)
            if d > ORIGIN_TOLERANCE_M
        ]
        if bad:
            raise StartupError(
                "vehicles are not where the mission says they stand: "
                + ", ".join(bad)
                + "; for PX4 SITL (one local frame per vehicle) use --align-origins"
            )

    async def _stream_idle(self, seconds: float) -> None:
        """Wait while zero-rate setpoints stream (in a task of their own from the first
        command to the take-off: OFFBOARD needs a steady stream, and PX4 falls back on its
        failsafe after COM_OF_LOSS_T without one, even while the ground waits for replies)."""
        if self._idle is None or self._idle.done():
            self._idle = asyncio.create_task(self._idle_setpoints())
        await asyncio.sleep(seconds)

    async def _idle_setpoints(self) -> None:
        while True:
            for link in self.links:
                link.send_rates(np.zeros(3), 0.0)
            await asyncio.sleep(IDLE_SETPOINT_S)

    async def _stop_idle(self) -> None:
        if self._idle is not None:
            self._idle.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._idle
            self._idle = None

    async def _each(self, step: Callable[[VehicleLink], Awaitable[T]]) -> list[T]:
        """``step`` for every vehicle at once, one task each in a TaskGroup: a dead link costs
        its own timeout, not the others' (one after another, 64 vehicles took seconds, past
        PX4's offboard timeout). Every vehicle runs its step to the end and every failure is
        said, in one line; anything else than a vehicle's failure is raised as it is."""
        failed: list[BaseException] = []

        async def one(lk: VehicleLink) -> T | None:
            try:
                return await step(lk)
            except (StartupError, LinkError) as exc:
                failed.append(exc)
                return None

        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(one(lk)) for lk in self.links]
        if failed:
            raise StartupError("; ".join(str(g) for g in failed))
        return [cast(T, t.result()) for t in tasks]  # none failed: every one returned

    async def _wait_ready_to_arm(self) -> None:
        """Until every vehicle that reports its pre-arm checks (SYS_STATUS, as PX4 does) says
        they pass: PX4's EKF2 needs some seconds after boot, and arming before is refused."""
        start = self.clock()
        end = start + self.opt.ready_timeout_s
        while self.clock() < end:
            # a vehicle that has sent no SYS_STATUS for READY_SILENT_S does not report them
            silent_ok = self.clock() - start > READY_SILENT_S
            if all(lk.ready_to_arm or (lk.ready_to_arm is None and silent_ok) for lk in self.links):
                return
            await self._stream_idle(0.1)
        bad = [lk.name for lk in self.links if not lk.ready_to_arm]
        raise StartupError(
            f"pre-arm checks not passed within {self.opt.ready_timeout_s:g} s: {', '.join(bad)}"
        )

    async def _arm(self, link: VehicleLink) -> None:
        r = await link.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        end = self.clock() + 5.0
        while r == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED and self.clock() < end:
            await asyncio.sleep(0.5)  # PX4: a check that is about to pass
            r = await link.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if r != mavlink2.MAV_RESULT_ACCEPTED:
            raise StartupError(f"{link.name}: arming refused (MAV_RESULT {r})")

    async def _offboard(self, link: VehicleLink) -> None:
        r = await link.command(mavlink2.MAV_CMD_DO_SET_MODE, 1.0, float(OFFBOARD), 0.0)
        if r != mavlink2.MAV_RESULT_ACCEPTED:
            raise StartupError(f"{link.name}: OFFBOARD refused (MAV_RESULT {r})")

    async def _arm_and_offboard(self) -> None:
        await self._stream_idle(0.3)
        await self._wait_ready_to_arm()
        await self._each(self._arm)
        await self._each(self._offboard)
        end = self.clock() + 3.0
        while self.clock() < end:
            await self._stream_idle(0.1)
            if all(lk.main_mode == OFFBOARD and lk.armed for lk in self.links):
                return
        bad = [lk.name for lk in self.links if not (lk.main_mode == OFFBOARD and lk.armed)]
        raise StartupError(f"heartbeat does not show OFFBOARD and armed for {', '.join(bad)}")

    def _on_ready(self, who: str, wall: float) -> None:
        if who in self.gidx:
            self.ready[who] = wall

    def _announce_ready(self) -> None:
        for n in self.local_names:
            self.session_of[n].announce_ready(n, self.ready[n])

    async def _start_barrier(self) -> float:
        now_wall = self.wall_clock()
        for n in self.local_names:
            self.ready[n] = now_wall
        end = self.clock() + self.opt.start_timeout_s
        while True:
            self._announce_ready()
            if all(n in self.ready for n in self.all_names):
                # a few more announcements so that late peers see ours, then a common start
                for _ in range(3):
                    await self._stream_idle(0.1)
                    self._announce_ready()
                return max(self.ready.values()) + 0.5
            if self.clock() > end:
                missing = [n for n in self.all_names if n not in self.ready]
                raise StartupError(f"no start: vehicles not ready over zenoh: {', '.join(missing)}")
            await self._stream_idle(0.1)

    # ------------------------------------------------------------- gamma
    def _reject_gamma(self, kind: str) -> None:
        self.stats.gamma_rejected += 1
        self.stats.gamma_rejected_by_kind[kind] = self.stats.gamma_rejected_by_kind.get(kind, 0) + 1

    def _on_gamma(self, receivers: tuple[str, ...], data: bytes, arrival: float) -> None:
        """A zenoh sample for the agents ``receivers`` of one session: authenticated, fresh and
        from the fleet, or rejected and counted (once); then, for each of them that has the
        sender as a neighbour, through the link schedule, loss and delay."""
        try:
            msg = decode(data, self.gamma_key)
        except PayloadError as exc:
            self._reject_gamma(exc.kind)
            return
        if self.t0_wall is None:
            return
        if msg.sender not in self.gidx:
            self._reject_gamma("unknown sender")
            return
        now = self._mission_time()
        age = now - msg.t_sent
        if age > self.m.coordination.stale_after_s or age < -GAMMA_FUTURE_TOLERANCE_S:
            self._reject_gamma("stale or future send time")
            return
        for row in self.listeners[msg.sender]:
            receiver = self.local_names[row]
            if receiver in receivers:
                if self.outages:
                    self._note_recovery(receiver, msg.sender)
                self.filter.offer(self.gidx[receiver], msg, now)

    # ------------------------------------------------- scripted session outages
    def _script_sessions(self, t: float) -> None:
        """Close or reopen the zenoh session of a hosted vehicle as ``session_outages`` say;
        the work runs in tasks (zenoh's calls in an executor), never in the control tick."""
        down = self.schedule.session_down(t)
        for name in self.scripted:
            up = not down[self.gidx[name]]
            if up == self._session_up[name]:
                continue
            self._session_up[name] = up
            if up:
                rec = next(o for o in reversed(self.outages) if o["vehicle"] == name)
                rec["reopened_at_s"] = t
            else:
                self.outages.append(
                    {
                        "vehicle": name,
                        "closed_at_s": t,
                        "reopened_at_s": None,
                        "first_gamma_after_reopen_s": None,
                    }
                )
            self._say(f"zenoh session of {name} {'reopened' if up else 'closed'} (scripted)")
            self._session_tasks[name] = asyncio.create_task(
                self._set_session(self.session_of[name], up, self._session_tasks.get(name))
            )

    async def _set_session(
        self, s: GammaSession, up: bool, before: asyncio.Task[None] | None
    ) -> None:
        if before is not None:
            await before
        try:
            await (s.open() if up else s.close())
        except Exception as exc:  # zenoh's own error: the vehicle flies on without gamma
            what = f"{'open' if up else 'close'} failed"
            self._say(f"zenoh session of {', '.join(s.vehicles)}: {what}: {exc}")

    def _note_recovery(self, receiver: str, sender: str) -> None:
        """How long after its reopening a session first heard a neighbour again."""
        for o in reversed(self.outages):
            if o["vehicle"] == receiver and sender != receiver:
                if o["reopened_at_s"] is not None and o["first_gamma_after_reopen_s"] is None:
                    o["first_gamma_after_reopen_s"] = self._mission_time() - o["reopened_at_s"]
                return

    def _mission_time(self) -> float:
        """Mission time t (0 = start of the coordinated phase) from the shared wall clock."""
        assert self.t0_wall is not None
        return self.wall_clock() - self.t0_wall

    # ----------------------------------------------------------- the loop
    async def _fly(self, plan: FlightPlan) -> tuple[str, float]:
        """The control loop: timing, session outages and gamma delivery, the vehicles' watch,
        then one :class:`gcs.fleet.tick.FleetTick` (no I/O) and its outputs sent, published
        and logged."""
        tick = self.tick = FleetTick(self.m, plan, self.local_names, self.origin_ned)
        self.ctrl = tick.ctrl
        sec = self.m.mission
        dt = 1.0 / sec.control_rate_hz
        log = FlightLogWriter(
            self.opt.out_dir / "log.csv", self.local_names, fleet_names=self.all_names
        )
        k = 0
        status = "aborted"
        limit = 3.0 * sec.duration_s + sec.hold_s + plan.land_s + 30.0
        last_progress = -math.inf
        local_cols = [self.gidx[nm] for nm in self.local_names]
        t_start = self.t_start_local
        assert t_start is not None
        gate = RealtimeGate(self.m.realtime, self.local_names, sec.control_rate_hz)
        try:
            while True:
                target = t_start + k * dt
                await asyncio.sleep(max(0.0, target - self.clock()))
                await asyncio.sleep(0)  # let datagrams that queued up meanwhile be read first
                now = self.clock()
                self.stats.lateness_ms.append((now - target) * 1e3)
                if now - target > dt:
                    self.stats.deadline_misses += 1
                t = self._mission_time()
                if self._realtime_gate(gate, t, now - target, now):
                    status = "refused"
                    break
                self._script_sessions(t)
                # in flight to a session that has closed since: lost
                due = [
                    (self.row_of_global[r], msg)
                    for r, msg in self.filter.due(t)
                    if self._session_up[self.local_names[self.row_of_global[r]]]
                ]
                self._watch_vehicles(now)
                out = tick(
                    k,
                    TickIn(
                        t,
                        np.array([lk.odometry_row for lk in self.links]),
                        np.array([lk.landed for lk in self.links]),
                        np.array([lk.armed for lk in self.links]),
                        due,
                    ),
                )
                self.stats.gamma_received += out.received
                for _ in range(out.replayed):
                    self._reject_gamma("replayed or out of order")
                for line in out.separation:
                    self._say(line)
                if tick.watch.breach is not None and self.fleet_hold is None:
                    self.fleet_hold = tick.watch.breach  # the loop ends after this tick
                    self.aborting = True
                sent_at = self.clock()
                for i, lk in enumerate(self.links):
                    if out.command[i]:
                        lk.send_rates(out.rates_frd[i], float(out.thrust[i]))
                        self.stats.latencies_ms.append((sent_at - lk.odometry_at) * 1e3)
                    elif out.idle[i]:
                        # landed (its land detector said so): zero thrust until disarmed
                        lk.send_rates(np.zeros(3), 0.0)
                        self._disarm_once(i)
                self.stats.step_ms.append((self.clock() - now) * 1e3)
                for msg in out.gamma_out:
                    self.session_of[msg.sender].publish(msg.sender, encode(msg, self.gamma_key))
                adj = self.schedule.adjacency(t)[local_cols]
                logged = StepRecord(out.step, out.x, out.v, out.R, out.rates_frd, out.thrust, adj)
                log.write(logged)
                if self.recorder is not None:  # log time: wall time, as mission time has it
                    assert self.t0_wall is not None
                    wall_t = self.t0_wall + t
                    self.recorder.write(logged, round(wall_t * 1e9), wall_t)
                self.stats.steps += 1
                if now - last_progress >= 0.5:
                    self._progress(out.step, out.x, out.estimates.linked)
                    last_progress = now
                if tick.ctrl.finished:
                    status = "completed"
                    break
                if self.aborting:
                    break
                if t > limit:
                    break
                # the latest tick on the grid that is due (run at once, less than dt late):
                # a late tick does not queue up the ones before it, each of which would
                # command from the same state, ever later
                k_next = max(k + 1, math.floor((self.clock() - t_start) / dt))
                self.stats.ticks_skipped += k_next - k - 1
                k = k_next
        finally:
            log.close()
        return status, t

    def _realtime_gate(self, gate: RealtimeGate, t: float, lateness_s: float, now: float) -> bool:
        """Sample the pre-flight window, judge it at t = 0 (True: refused), then watch the hard
        limits in flight (past one, the fleet is held: the loop ends after this tick)."""
        ages = [now - lk.odometry_at for lk in self.links]
        if t < 0.0:
            gate.sample(t, lateness_s, ages, [lk.odometry_count for lk in self.links])
            return False
        if self.preflight is None:
            self.preflight = gate.preflight()
            if self.preflight.refusal is not None:
                self._say(f"refused before t = 0: {self.preflight.refusal}")
                return True
            return False
        gone = self.lost.keys() | self.held.keys()
        live = [a for a, lk in zip(ages, self.links, strict=True) if lk.name not in gone]
        why = gate.in_flight(lateness_s, live)
        if why is not None and self.realtime_hold is None:
            self.realtime_hold = why
            self.aborting = True
            self._say(f"fleet held: {why}")
        return False

    def _disarm_once(self, i: int) -> None:
        """Disarm a vehicle that has landed, in a task (once; the mission's end disarms again)."""
        if i in self._disarm_tasks:
            return
        lk = self.links[i]

        async def disarm() -> None:
            with contextlib.suppress(LinkError):
                await lk.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, timeout=0.5)

        self._disarm_tasks[i] = asyncio.create_task(disarm())

    def _watch_vehicles(self, now: float) -> None:
        """Lost: heartbeat or telemetry stopped. Held: the autopilot restarted (its boot time
        went back), or a lost vehicle answers again. Either way it leaves the graph; a held
        vehicle is reported and gets no setpoints, so it is never flown again silently."""
        t = self._mission_time()
        start = self.t_start_local if self.t_start_local is not None else -math.inf
        assert self.tick is not None
        ctrl = self.tick.ctrl
        for i, lk in enumerate(self.links):
            if lk.name in self.held:
                continue
            if lk.restarted_at is not None and lk.restarted_at > start:
                self._hold(
                    i,
                    f"autopilot restarted: its boot time went back {lk.boot.last_jump_s:.1f} s "
                    f"against the ground clock, at mission t = {t:.2f} s",
                )
                continue
            if lk.name in self.lost:
                since = self._lost_at[lk.name]
                if lk.heartbeat_at > since and lk.odometry_at > since:
                    self._hold(i, f"answered again at mission t = {t:.2f} s after its loss")
                continue
            if not ctrl.active[i]:
                continue
            if lk.armed and lk.main_mode != OFFBOARD and lk.heartbeat_at > start:
                self._hold(
                    i,
                    f"left OFFBOARD for {_mode_name(lk.main_mode)} at mission t = {t:.2f} s "
                    "(its autopilot's failsafe, or another ground station): it flies itself",
                )
                continue
            age_hb = now - lk.heartbeat_at
            age_odo = now - lk.odometry_at
            # telemetry streams at 100+ Hz; heartbeats at 1 Hz, so they get 5 periods at least
            hb_limit = max(self.opt.vehicle_timeout_s, HEARTBEAT_TIMEOUT_MIN_S)
            if age_odo > self.opt.vehicle_timeout_s or age_hb > hb_limit:
                self._lose(
                    i,
                    now,
                    f"no heartbeat for {age_hb:.2f} s / telemetry for {age_odo:.2f} s "
                    f"at mission t = {t:.2f} s",
                )
        # a simulator started here that has ended is known at once, without waiting for its
        # telemetry to time out (and its log is named)
        for _, group, code in self._exited():
            for v in group:
                i = self.local_names.index(v.name)
                if ctrl.active[i]:
                    self._lose(i, now, f"{self._exit_line(group, code)}, at mission t = {t:.2f} s")

    def _lose(self, i: int, now: float, why: str) -> None:
        name = self.links[i].name
        assert self.tick is not None
        self.tick.lose(i)
        self._lost_at[name] = now
        self.lost[name] = why
        self._say(f"vehicle {name} lost: {why}")

    def _hold(self, i: int, why: str) -> None:
        name = self.links[i].name
        assert self.tick is not None
        self.tick.hold(i)
        self.held[name] = why
        self._say(f"vehicle {name} held out of the coordinated phase: {why}")

    def _say(self, line: str) -> None:
        """An event worth a line even with --quiet (a lost vehicle): on stderr."""
        print(f"gcs run: {line}", file=sys.stderr, flush=True)

    def _progress(self, step: Any, x: Any, linked: Any) -> None:
        out = self.opt.progress
        if out is None:
            return
        parts = []
        for i, nm in enumerate(self.local_names):
            ex = float(np.linalg.norm(step.out.pf.e_x[i]))
            parts.append(
                f"{nm}: {PHASE_NAMES[int(step.phase[i])]} gamma {step.gamma[i]:6.2f} "
                f"gd {step.gamma_dot[i]:4.2f} |e_x| {ex:5.2f} links {int(linked[i].sum())}"
            )
        tty = hasattr(out, "isatty") and out.isatty()
        line = f"t {step.t:6.2f}  " + "  ".join(parts)
        print(("\r\x1b[2K" + line) if tty else line, end="" if tty else "\n", file=out, flush=True)

    async def _set_mode_all(self, sub_mode: int) -> None:
        """Every vehicle to AUTO.<sub_mode> at once (a dead link costs its own timeout only)."""

        async def switch(lk: VehicleLink) -> None:
            with contextlib.suppress(LinkError):
                await lk.command(
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    1.0,
                    float(AUTO),
                    float(sub_mode),
                    timeout=0.5,
                    retries=2,
                )

        await self._each(switch)

    async def _hold_all(self) -> None:
        """The fleet held: every vehicle to the autopilot's Hold (it brakes and keeps its
        position), for the mission's hold time, before the landing."""
        await self._set_mode_all(AUTO_LOITER)
        end = self.clock() + self.m.mission.hold_s
        while self.clock() < end:
            for lk in self.links:
                lk.send_heartbeat()
            await asyncio.sleep(0.1)

    async def _land_all(self) -> None:
        await self._stop_idle()
        await self._set_mode_all(AUTO_LAND)
        end = self.clock() + 20.0
        while self.clock() < end and not all(
            lk.landed or lk.heartbeat_at < self.clock() - 2 for lk in self.links
        ):
            for lk in self.links:
                lk.send_heartbeat()
            await asyncio.sleep(0.1)
        self.landed_at_exit = {lk.name: lk.landed for lk in self.links}

    async def _disarm_all(self) -> None:
        async def disarm(lk: VehicleLink) -> None:
            if lk.armed:
                with contextlib.suppress(LinkError):
                    await lk.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, timeout=0.5)

        await self._each(disarm)

    async def run(self) -> dict[str, Any]:
        wall0 = self.clock()
        if self.opt.realtime:
            self.priority = raise_priority()  # said at the take-off (a failed start says one line)
        status, t_end = "aborted", 0.0
        reason = ""
        self.opt.out_dir.mkdir(parents=True, exist_ok=True)
        try:
            await self._open()
            await self._wait_heartbeats()
            self._align_origins()
            odometry_hz = ODOMETRY_PER_CONTROL * self.m.mission.control_rate_hz
            await self._each(lambda lk: lk.configure_streams(odometry_hz))
            self.hover = np.array(await self._each(lambda lk: lk.read_param("MPC_THR_HOVER")))
            self.loss_t = await self._each(lambda lk: lk.read_param("COM_OF_LOSS_T"))
            await self._arm_and_offboard()
            start_wall = await self._start_barrier()
            plan = self.plan = build_plan(self.sub_mission, self.hover)
            if self.recorder is not None:
                self.recorder.paths = plan.paths
            self.t0_wall = start_wall + plan.pre_s  # mission t = 0, on the shared wall clock
            # tell the simulators when t = 0 is
            t0 = self.t0_wall
            await self._each(
                lambda lk: lk.command(MISSION_START_COMMAND, t0 - self.wall_clock(), timeout=0.5)
            )
            while self.wall_clock() < start_wall:
                await asyncio.sleep(0.01)
            await self._stop_idle()
            self.t_start_local = self.clock()
            self._say(f"take-off; control loop at {self.priority}")
            status, t_end = await self._fly(plan)
            t_end += plan.pre_s  # simulated time counts from the take-off
            if status == "completed":
                await self._disarm_all()
                self.landed_at_exit = {lk.name: lk.landed for lk in self.links}
            else:
                if self.fleet_hold is not None:
                    reason = self.fleet_hold.line()
                elif self.realtime_hold is not None:
                    reason = f"fleet held: {self.realtime_hold}"
                elif self.preflight is not None and self.preflight.refusal is not None:
                    reason = f"refused before t = 0: {self.preflight.refusal}"
                if reason:
                    await self._hold_all()
                await self._land_all()
        except asyncio.CancelledError:
            reason = "interrupted"
            await self._land_all()
        except (StartupError, LinkError) as exc:
            reason = str(exc)
            raise
        finally:
            await self._close()
        wall = self.clock() - wall0
        return self._summary(status, t_end, wall, reason)

    def _startup_figures(self) -> dict[str, float | None]:
        """From the first vehicle's first heartbeat: to the take-off, and to mission t = 0."""
        firsts = [lk.first_heartbeat_at for lk in self.links if lk.first_heartbeat_at is not None]
        if not firsts or self.t_start_local is None or self.plan is None:
            return {"first_heartbeat_to_takeoff_s": None, "first_heartbeat_to_t0_s": None}
        takeoff = self.t_start_local - min(firsts)
        return {
            "first_heartbeat_to_takeoff_s": takeoff,
            "first_heartbeat_to_t0_s": takeoff + self.plan.pre_s,
        }

    async def _close(self) -> None:
        await self._stop_idle()
        for dtask in self._disarm_tasks.values():
            with contextlib.suppress(Exception):
                await dtask
        for task in self._session_tasks.values():
            with contextlib.suppress(Exception):
                await task
        for s in self.sessions:
            await s.close()
        for lk in self.links:
            lk.close()
        if self.recorder is not None:
            self.recorder.close()
        for p in self.procs:
            if p.returncode is None:
                p.terminate()
        for p in self.procs:
            try:
                await asyncio.wait_for(p.wait(), 10)
            except TimeoutError:
                p.kill()
                await p.wait()

    def _summary(self, status: str, sim_time: float, wall: float, reason: str) -> dict[str, Any]:
        log_path = self.opt.out_dir / "log.csv"
        plan = self.plan or build_plan(self.sub_mission)  # the paths, also after a failed start
        lat = self.stats.latencies_ms
        extra = {
            "control": {
                "latency_ms": {
                    "p50": _pct(lat, 50),
                    "p99": _pct(lat, 99),
                    "max": max(lat, default=None),
                },
                "commands_sent": sum(lk.commands_sent for lk in self.links),
                "deadline_misses": self.stats.deadline_misses,
                "ticks_skipped": self.stats.ticks_skipped,
                "step_ms": {
                    "p50": _pct(self.stats.step_ms, 50),
                    "p99": _pct(self.stats.step_ms, 99),
                },
                "tick_lateness_ms": {
                    "p50": _pct(self.stats.lateness_ms, 50),
                    "p99": _pct(self.stats.lateness_ms, 99),
                },
                "steps": self.stats.steps,
                "rate_hz": self.m.mission.control_rate_hz,
                "priority": self.priority,
            },
            "network": {
                "gamma_sent": sum(s.sent for s in self.sessions),
                "gamma_received": self.stats.gamma_received,
                "gamma_dropped": self.filter.dropped,
                "gamma_dropped_by_schedule": self.filter.dropped_link,
                "gamma_dropped_by_loss": self.filter.dropped_loss,
                "gamma_rejected": self.stats.gamma_rejected,
                "gamma_rejected_by_kind": dict(self.stats.gamma_rejected_by_kind),
                "gamma_authenticated": self.gamma_key is not None,
                "session_outages": self.outages,
            },
            "realtime": {
                "limits": dataclasses.asdict(self.m.realtime),
                "preflight": None if self.preflight is None else self.preflight.figures(),
                "held": self.realtime_hold,
            },
            "startup": self._startup_figures(),
            "process": _process_figures(),
            "vehicles_lost": dict(self.lost),
            "vehicles_held": dict(self.held),
            "fleet_held": None
            if self.fleet_hold is None
            else {
                "at_s": self.fleet_hold.t,
                "pair": list(self.fleet_hold.pair),
                "distance_m": self.fleet_hold.distance_m,
                "limit_m": self.fleet_hold.limit_m,
            },
            "landed_at_exit": getattr(self, "landed_at_exit", None),
            "shard": self.local_names,
            "autopilot": (
                {"kind": "px4_sitl_sih", "build": str(self.opt.px4_dir)}
                if self.opt.px4_dir is not None and self.opt.spawn
                else {"kind": "vehicle-sim" if self.opt.spawn else "external"}
            ),
        }
        if reason:
            extra["reason"] = reason
        vextra: dict[str, dict[str, Any]] = {
            lk.name: {"mavlink_rejected": dict(lk.errors.counts)} for lk in self.links
        }
        for i, lk in enumerate(self.links):  # what the vehicles reported at start-up
            if hasattr(self, "hover"):
                vextra[lk.name]["mpc_thr_hover"] = float(self.hover[i])
                vextra[lk.name]["com_of_loss_t_s"] = float(self.loss_t[i])
        if self.ctrl is not None:
            for n, figs in controller_figures(
                self.ctrl.hover_throttle_estimate, self.local_names
            ).items():
                vextra[n].update(figs)
        for p in self.px4:
            vextra[p.vehicle]["px4"] = {"instance": p.instance, "parameters": p.params}
        for n, why in self.lost.items():
            vextra[n]["lost"] = why
        for n, why in self.held.items():
            vextra[n]["held"] = why
        if log_path.exists() and log_path.stat().st_size > 0:
            summary = build_summary(
                read_log(log_path),
                plan.paths,
                status=status,
                mode="run",
                coordination=self.m.coordination.mode,
                section=self.m.mission,
                sim_time_s=sim_time,
                wall_time_s=wall,
                extra=extra,
                vehicle_extra=vextra,
            )
        else:
            summary = {
                "status": status,
                "mode": "run",
                "coordination": self.m.coordination.mode,
                "sim_time_s": sim_time,
                "wall_time_s": wall,
                **extra,
                "vehicles": vextra,
            }
        write_summary(self.opt.out_dir / "summary.json", summary)
        return summary


async def run_mission(m: Mission, opt: RunOptions) -> dict[str, Any]:
    return await FleetService(m, opt).run()
