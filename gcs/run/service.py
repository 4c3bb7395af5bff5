"""The ground service: fly a mission's vehicles (all, or a shard) over MAVLink, exchange gamma
between the agents, and write the same log and summary as ``gcs sim``.

Sequence: (start the simulators) -> wait for every heartbeat -> read MPC_THR_HOVER and
COM_OF_LOSS_T -> stream idle setpoints -> arm -> OFFBOARD (ACK and heartbeat checked) -> start
barrier over the gamma bus (every vehicle of the mission ready; start = the latest ready time +
0.5 s) -> take-off, coordinated phase, hold, landing, all by the control loop at
``control_rate_hz`` -> disarm -> summary. Mission time t = 0 is told to each simulator with
MAV_CMD_USER_1 (param1 = seconds until t = 0) so that disturbance windows match.

The parts, each with one job: :class:`gcs.run.launcher.Launcher` (the vehicles' processes),
:class:`gcs.run.link.VehicleLink` (one vehicle's MAVLink),
:class:`gcs.run.vehicle_agent.VehicleAgent` (one vehicle's start-up steps and health, a task
each), :class:`gcs.run.startup.FleetSteps` (every agent's steps at once, and the fleet's),
:class:`gcs.run.gamma_bus.GammaBus` (sessions, barrier, inbound filter, outages),
:class:`gcs.run.vehicle_watch.VehicleWatch` (lost and held),
:class:`gcs.run.control_loop.ControlLoop` (the periodic tick) and
:class:`gcs.run.record.RunRecord` (summary.json). The launcher, the gamma transport and both
clocks are injected: in-process tests fly the service on a virtual clock (tests/support).
"""

from __future__ import annotations

import asyncio
import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gcs.check import mission_signing_key
from gcs.fleet.plan import FlightPlan, build_plan
from gcs.fleet.tick import FleetTick
from gcs.flightlog import FlightLogWriter, StepFrame
from gcs.mavlink.conventions import AUTOPILOT_IDS
from gcs.mission.schema import Mission, VehicleConfig
from gcs.network.payload import gamma_key
from gcs.network.state_payload import monitor_key
from gcs.realtime import Priority, raise_priority
from gcs.run.control_loop import ControlLoop
from gcs.run.errors import StartupError
from gcs.run.gamma_bus import GammaBus, GammaTransport, common_start
from gcs.run.gamma_zenoh import ZenohTransport
from gcs.run.launcher import External, Launcher, Px4Launcher, VehicleSimLauncher
from gcs.run.link import VehicleLink
from gcs.run.link_hub import LinkHub
from gcs.run.options import RunOptions
from gcs.run.progress import say_on_stderr
from gcs.run.realtime_gate import RealtimeGate
from gcs.run.record import RunRecord
from gcs.run.startup import FleetSteps
from gcs.run.state_out import StatePublisher
from gcs.run.vehicle_agent import VehicleAgent
from gcs.run.vehicle_watch import VehicleWatch
from gcs.viewer.recorder import MCAP_NAME, FoxgloveRecorder

__all__ = ["RunOptions", "run_mission", "StartupError", "FleetService", "launcher_for"]


def launcher_for(
    m: Mission, opt: RunOptions, local: list[VehicleConfig], key: bytes | None
) -> Launcher:
    """For the vehicles ``local``: vehicle-sim processes, PX4 SITL instances, or none
    (``--no-spawn``, or a fleet file's vehicles, which are out there already)."""
    if not opt.spawn or opt.fleet is not None:
        return External()
    if opt.px4_dir is not None:
        return Px4Launcher(opt.px4_dir, m, local, opt.out_dir, opt.px4_params, opt.px4_ulog)
    return VehicleSimLauncher(m, local, opt.out_dir, opt.ports, opt.count, key)


_SAY = say_on_stderr("gcs run")


class FleetService:
    def __init__(
        self,
        m: Mission,
        opt: RunOptions,
        clock: Callable[[], float] = time.perf_counter,
        wall_clock: Callable[[], float] = time.time,
        launcher: Launcher | None = None,
        transport: GammaTransport | None = None,
        say: Callable[[str], None] = _SAY,
    ):
        """``clock`` times the loop (monotonic); ``wall_clock`` is the one the shards share
        (seconds since 1970): the start barrier, mission time, the logs' wall times."""
        self.m, self.opt, self.clock, self.wall_clock, self.say = m, opt, clock, wall_clock, say
        self._names = [v.name for v in m.vehicles]
        self.local = [v for v in m.vehicles if opt.vehicles is None or v.name in opt.vehicles]
        self.local_names = [v.name for v in self.local]
        key = opt.signing_key if opt.signing_key is not None else mission_signing_key(m)
        self.launcher = launcher if launcher is not None else launcher_for(m, opt, self.local, key)
        if transport is None:
            transport = ZenohTransport.of(m, opt, clock)
        self.links = [self._link(v, clock, key) for v in self.local]
        self.hub = LinkHub(self.links)
        bus_key = gamma_key(key) if key is not None else None
        self.bus = GammaBus(m, self.local, transport, bus_key, wall_clock, say)
        self.agents = [VehicleAgent(lk, clock) for lk in self.links]
        self.steps = FleetSteps(self.agents, self.local, self.launcher, clock)
        self.watch = VehicleWatch(self.agents, self.launcher, opt.vehicle_timeout_s, say)
        sub = dataclasses.replace(m, vehicles=tuple(self.local))
        self.record = RunRecord(
            m, sub, opt.out_dir, self.links, self.bus, self.watch, self.launcher, hub=self.hub
        )
        self.recorder: FoxgloveRecorder | None = None
        """flight.mcap and the live view, from the start-up on."""
        self._priority: Priority | None = None
        """What raise_priority granted the control loop (None: not raised)."""
        self._telling: asyncio.Task[Any] | None = None
        """Telling the vehicles when mission time t = 0 is, beside the take-off."""
        self.state_out: StatePublisher | None = None
        """The steps and the summary for a ground monitor (``--publish-state``)."""
        if opt.publish_state_hz is not None:
            self.state_out = StatePublisher(
                self.local_names,
                opt.publish_state_hz,
                m.mission.control_rate_hz,
                monitor_key(key) if key is not None else None,
                self.bus.put,
            )
            self.record.feed = self.state_out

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
                fleet_names=self._names,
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
            self.say(f"Foxglove live view on ws://{live.host}:{self.recorder.port}")

    async def _open(self) -> None:
        """Everything that binds a port, checked before anything starts."""
        self._open_recorder()
        busy = self.launcher.busy()
        if busy:
            raise StartupError("cannot start the simulators: " + "; ".join(busy))
        busy = self.bus.busy()
        if busy:
            raise StartupError("cannot open the zenoh sessions: " + "; ".join(busy))
        await self.hub.open()
        await self.launcher.start(self.say)
        if self.opt.realtime:
            # once the simulators are started (they raise their own when set up, and must not
            # import at SCHED_FIFO: gcs.realtime), before zenoh's threads, which inherit it
            self._priority = raise_priority()
            self.record.priority = self._priority.said  # said at the take-off
        await self.bus.open()

    def _link(self, v: VehicleConfig, clock: Callable[[], float], key: bytes | None) -> VehicleLink:
        """The vehicle's link: where the fleet file says it is, and what it must answer as; or
        PX4 SITL's layout."""
        fleet = self.opt.fleet
        if fleet is None:
            return VehicleLink(
                v.name, v.instance + 1, self.opt.ports.endpoint(v.instance), clock, key
            )
        fv = fleet.of(v.name)
        autopilot = None if fv.autopilot is None else AUTOPILOT_IDS[fv.autopilot]
        return VehicleLink(
            v.name, fv.sysid, fv.endpoint, clock, key, autopilot, fv.firmware, fv.odometry_hz
        )

    def _where_looked(self, name: str) -> str:
        """Where a vehicle was looked for, and where its system id was heard instead."""
        link = self.links[self.local_names.index(name)]
        elsewhere = sorted({ep for ep, sysid in self.hub.heard if sysid == link.sysid})
        also = f", but heard on {', '.join(elsewhere)}" if elsewhere else ""
        return f"sysid {link.sysid} on {link.endpoint}{also}"

    async def _to_the_start(self) -> tuple[FlightPlan, Any, Any]:
        """From the first heartbeat to the take-off: the plan, the vehicles' frame offsets (of
        their estimates, and of their truths where they send one)."""
        steps, opt = self.steps, self.opt
        await steps.wait_heartbeats(opt.heartbeat_timeout_s, self._where_looked)
        align = opt.align_origins or opt.px4_dir is not None
        origin = steps.origin_offsets(align)
        rate = self.m.mission.control_rate_hz
        prepared = await steps.prepare(rate, self.launcher.simulated, opt.ready_timeout_s)
        self.record.hover = np.array([p.hover_throttle for p in prepared])
        self.record.loss_t = np.array([p.offboard_loss_s for p in prepared])
        await steps.take_control()
        if align:
            # again, on the ground still, now that the pre-arm checks pass: PX4's EKF2 moves
            # its local position while it settles (measured on SIH: 0.1-0.4 m across, up to
            # 0.9 m in height, between the first ODOMETRY and the arming), and a frame aligned
            # before flew every path that far from where the mission put it
            origin = steps.origin_offsets(align)
        truth_origin = steps.truth_offsets(align, origin)
        start_wall = await self._start_barrier()
        plan = self.record.plan = build_plan(self.record.sub_mission, self.record.hover)
        if self.recorder is not None:
            self.recorder.paths = plan.paths
        t0 = self.bus.t0_wall = start_wall + plan.pre_s  # mission t = 0, on the shared wall clock
        # told while the fleet takes off (each try says it anew, "t = 0 is this far from
        # now"): awaited here, one lost command or ack (a 0.5 s retry) took the loop's start
        # past the common start, and the take-off's first 0.3-1.2 s of ticks were skipped
        # (three flights in nine through a radio of 10 % loss)
        self._telling = asyncio.create_task(
            steps.each(lambda a: a.tell_mission_start(t0, self.wall_clock))
        )
        # to the common start itself: every process's tick k is then due at the same instant,
        # as gcs monitor puts them side by side (polling every 10 ms put them up to 10 ms apart)
        while (ahead := start_wall - self.wall_clock()) > 0:
            await asyncio.sleep(ahead)
        await steps.idle.stop()
        return plan, origin, truth_origin

    async def _start_barrier(self) -> float:
        """Every vehicle of the mission ready (said on the gamma bus): the common start."""
        bus = self.bus
        now_wall = self.wall_clock()
        for n in self.local_names:
            bus.ready[n] = now_wall
        end = self.clock() + self.opt.start_timeout_s
        while True:
            bus.announce_ready()
            if bus.all_ready():
                # a few more announcements so that late peers see ours, then a common start
                for _ in range(3):
                    await self.steps.idle.wait(0.1)
                    bus.announce_ready()
                return common_start(bus.ready)
            if self.clock() > end:
                missing = ", ".join(bus.not_ready())
                raise StartupError(f"no start: vehicles not ready over zenoh: {missing}")
            await self.steps.idle.wait(0.1)

    # ----------------------------------------------------------- the flight
    async def _fly(self, plan: FlightPlan, origin: Any, truth_origin: Any) -> tuple[str, float]:
        m = self.m
        tick = FleetTick(m, plan, self.local_names, origin, truth_origin_ned=truth_origin)
        self.watch.tick = tick
        gate = RealtimeGate(m.realtime, self.local_names, m.mission.control_rate_hz)
        loop = self.record.loop = ControlLoop(
            tick, self.links, self.bus, self.watch, gate, self.clock, self.say, self.opt.progress
        )
        log = FlightLogWriter(
            self.opt.out_dir / "log.csv", self.local_names, fleet_names=self._names
        )
        t0_wall = self.bus.t0_wall
        assert t0_wall is not None

        keeper = self.record.keep_steps()

        def on_step(k: int, frame: StepFrame) -> None:
            log.write(frame)
            keeper.keep(frame)
            if self.state_out is not None:
                self.state_out.add(k, frame)
            if self.recorder is not None:  # log time: wall time, as mission time has it
                wall_t = t0_wall + frame.t
                self.recorder.write(frame, round(wall_t * 1e9), wall_t)

        # the loop clock's instant of the common start (tick k due at start + k dt on every
        # process), not the moment this line runs: setting up the loop took a few ms, 19 once
        # under CI's load, by which every tick's mission time ran ahead of the grid's
        start_wall = t0_wall - plan.pre_s
        start = self.clock() - (self.wall_clock() - start_wall)
        self.record.t_start_local = self.watch.start = start
        self.say(f"take-off; control loop at {self.record.priority}")
        try:
            return await loop.fly(
                start, 1.0 / m.mission.control_rate_hz, plan.time_limit_s, on_step
            )
        finally:
            log.close()

    async def _end(self, status: str) -> str:
        """After the loop: disarm a completed flight; hold (if the loop held the fleet) and
        land any other. Why it ended early ('' if it did not)."""
        loop = self.record.loop
        reason = loop.reason() if loop is not None else ""
        if status == "completed" and self._all_gone():
            # nothing flown here reached the end (an agent whose autopilot went silent)
            watch = self.watch
            return "; ".join(
                f"vehicle {n} lost: {watch.lost[n]}"
                if n in watch.lost
                else f"vehicle {n} held: {watch.held[n]}"
                for n in self.local_names
            )
        if status == "completed":
            await self.steps.disarm()
            self.record.landed_at_exit = self.steps.landed()
            return reason
        if reason:
            await self.steps.hold(self.m.mission.hold_s)
        self.record.landed_at_exit = await self.steps.land()
        return reason

    def _all_gone(self) -> bool:
        """Every vehicle flown here lost or held."""
        return set(self.local_names) <= self.watch.gone()

    async def run(self) -> dict[str, Any]:
        wall0 = self.clock()
        status, t_end, reason = "aborted", 0.0, ""
        self.opt.out_dir.mkdir(parents=True, exist_ok=True)
        try:
            try:
                await self._open()
                plan, origin, truth_origin = await self._to_the_start()
                status, t_end = await self._fly(plan, origin, truth_origin)
                t_end += plan.pre_s  # simulated time counts from the take-off
                reason = await self._end(status)
                if status == "completed" and self._all_gone():
                    status = "aborted"
            except asyncio.CancelledError:
                reason = "interrupted"
                self.record.landed_at_exit = await self.steps.land()
            except StartupError:
                # nothing flew: a vehicle armed on the ground is disarmed, not left armed in
                # OFFBOARD to its autopilot's failsafe
                await self.steps.disarm()
                raise
            finally:
                await self._close()
            summary = self.record.summary(status, t_end, self.clock() - wall0, reason)
            if self.state_out is not None and self.bus.sessions:
                await self.state_out.send_summary(summary)  # the last thing on the network
            return summary
        finally:
            await self.bus.close()

    async def _mission_start_told(self) -> None:
        """The telling of t = 0 over (ended if it still tries: nothing flies any more); a
        vehicle that never acknowledged it is said (its disturbance windows, if it has any,
        are not the ground's)."""
        task = self._telling
        if task is None:
            return
        task.cancel()  # (nothing, if it is over)
        await asyncio.wait([task])
        exc = None if task.cancelled() else task.exception()
        if isinstance(exc, StartupError):
            self.say(f"mission start not acknowledged: {exc}")
        elif exc is not None:
            raise exc

    async def _close(self) -> None:
        """All but the gamma bus, which carries the summary to a monitor; from the fleet down
        (or never flown) on, at the priority the service started at."""
        if self._priority is not None:
            self._priority.restore()
        await self._mission_start_told()
        await self.steps.idle.stop()
        if self.record.loop is not None:
            await self.record.loop.close()
        self.hub.close()
        if self.recorder is not None:
            self.recorder.close()
        await self.launcher.stop()


async def run_mission(m: Mission, opt: RunOptions, **parts: Any) -> dict[str, Any]:
    """Fly ``m`` as ``opt`` says; ``parts`` replace the service's own (clock, wall_clock,
    launcher, transport, say: in-process tests)."""
    return await FleetService(m, opt, **parts).run()
