"""Hosting K simulated vehicles in one process: batched physics on the wall clock, one UDP
endpoint per vehicle, telemetry streams, and the commander's 100 Hz tick.

Everything runs on one asyncio loop and nothing blocks it. One task wakes at each commander
tick, steps the batched model up to the wall clock (250 Hz steps by default, as PX4's SIH)
and sends the streams that are due (the payloads of the state's messages made for every
vehicle in one pass); a datagram first steps the model up to its arrival, so a
command acts from the instant it came. A fleet at rest (disarmed on the ground) is not
integrated and wakes only when a stream falls due.
"""

from __future__ import annotations

import asyncio
import logging
import math
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.endpoint import Endpoint
from vehicle_sim.impairment import LinkImpairment
from vehicle_sim.instance import Ports, VehicleInstance
from vehicle_sim.links import HostLinks
from vehicle_sim.mavlink import telemetry
from vehicle_sim.mavlink.outbox import LINKS
from vehicle_sim.mavlink.telemetry import Snapshot
from vehicle_sim.model import DisturbanceWindow, QuadParams, QuadrotorFleet
from vehicle_sim.model.quadrotor import Integrator
from vehicle_sim.model.rotation import quat_yaw
from vehicle_sim.px4.commander import Commander
from vehicle_sim.px4.onboard import Onboard
from vehicle_sim.px4.params import ParamTable

__all__ = ["InstanceConfig", "VehicleHost", "HostStats"]

log = logging.getLogger("vehicle_sim")

PHYSICS_HZ = 250.0
"""The physics rate: PX4 SITL's SIH loop, min(IMU_GYRO_RATEMAX = 400, IMU_INTEG_RATE = 250 as
px4-rc.simulator sets it), forward Euler ("Simulation loop with 250 Hz" in its log), Hz."""
COMMANDER_HZ = 100.0
"""The commander's tick (EKF2's output rate, the position controller, the streams), Hz: on
the physics' step grid, the first step at or after each 10 ms (at 250 Hz: 12 and 8 ms apart)."""
MAX_CATCH_UP_S = 0.5  # VM scheduling stalls of ~0.1 s are absorbed


@dataclass(frozen=True)
class InstanceConfig:
    instance: int
    sysid: int
    ports: Ports
    params: QuadParams = QuadParams()
    initial_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_ned_rad: float = 0.0
    disturbances: tuple[DisturbanceWindow, ...] = ()
    """Windows in the simulator's mission clock (t = 0 at start); ``vehicle`` is ignored."""
    signing_key: bytes | None = field(default=None, repr=False)
    seed: int | None = None
    """Seed of the estimator model's errors (None: the instance number)."""
    gcs: Ports | None = None
    """The GCS link, as PX4 SITL has it (binds 18570+i, streams to 14550), for
    QGroundControl or MAVProxy beside the API link; None: no GCS link."""
    impairment: LinkImpairment = LinkImpairment()
    """Loss, latency, jitter and bandwidth of the API link, both ways (none by default)."""
    link: Endpoint | None = None
    """The API link on this endpoint instead of ``ports`` (a serial port, TCP, udpin/udp),
    shared by every instance of the process given the same one, told apart by system id."""


@dataclass
class HostStats:
    steps: int = 0
    late_steps: int = 0
    """Steps that ran more than one commander tick behind the wall clock."""
    skipped_steps: int = 0
    """Steps dropped because the host fell more than MAX_CATCH_UP_S behind."""
    rest_steps: int = 0
    """Steps not integrated because the whole fleet was at rest (disarmed on the ground)."""
    max_lag_s: float = 0.0
    datagrams_in: int = 0
    datagrams_out: int = 0
    send_errors: int = 0
    events: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class _FleetView:
    """The fleet's reported state at one instant (copies: the next step does not move it)."""

    boot_us: int
    pos_ned: NDArray[np.float64]
    vel_ned: NDArray[np.float64]
    q: NDArray[np.float64]
    rates_frd: NDArray[np.float64]


class VehicleHost:
    def __init__(
        self,
        configs: list[InstanceConfig],
        physics_hz: float = PHYSICS_HZ,
        clock: Callable[[], float] = time.monotonic,
        integrator: Integrator = "euler",
    ) -> None:
        self.configs = configs
        self.clock = clock
        self.dt = 1.0 / physics_hz
        self.tick_period = 1.0 / COMMANDER_HZ
        self.steps_per_tick = math.ceil(physics_hz / COMMANDER_HZ - 1e-9)
        """The most physics steps between two ticks (a catch-up of more is late)."""
        self._max_catch_up = round(MAX_CATCH_UP_S * physics_hz)
        self._last_tick_step = 0
        self._next_tick_step = 0
        """The first physics step at or after the next tick time."""
        windows = [replace(w, vehicle=row) for row, c in enumerate(configs) for w in c.disturbances]
        self.fleet = QuadrotorFleet(
            [c.params for c in configs],
            np.array([c.initial_ned for c in configs], dtype=float),
            np.array([c.yaw_ned_rad for c in configs]),
            windows,
            seeds=[c.instance if c.seed is None else c.seed for c in configs],
            integrator=integrator,  # PX4's SIH: forward Euler at its loop rate
        )
        self.instances: list[VehicleInstance] = []
        for row, c in enumerate(configs):
            params = ParamTable(c.params)
            cm = Commander(params, np.array(c.initial_ned, dtype=float))
            self.instances.append(
                VehicleInstance(row, c.instance, c.sysid, params, cm, signing_key=c.signing_key)
            )
        self.onboard = Onboard(self.instances)
        """PX4's onboard controllers: the commanders, the land detector, position control."""
        self.stats = HostStats()
        self.t = 0.0
        """Simulator time since start, s (the physics clock, following the wall clock)."""
        self._t0: float | None = None
        """Wall-clock time of t = 0 while running (moved on when the host gives up lost time)."""
        self._resting = False
        """The fleet is at rest: physics steps are skipped until the next commander tick."""
        self._estimates = bool(self.fleet.estimator.on.any())
        """The estimator model is stepped at the commander tick's rate, not at every physics
        step: by the time it has fallen behind (_estimate_dt) when the state is next read."""
        self._estimate_dt = 0.0
        self._view: _FleetView | None = None
        """The reported state, made when first asked for after the state moved (None)."""
        for inst in self.instances:
            inst.view = lambda inst=inst: self.snapshot(inst)
        self.links = HostLinks(configs, self.instances, self.stats, self.on_datagram)
        """The MAVLink links: each instance's UDP ports or a shared channel, the GCS links,
        their impairment (vehicle_sim.links)."""

    # ------------------------------------------------------------------ views
    def _fleet_view(self) -> _FleetView:
        """What the autopilots' estimators report now, as PX4 streams EKF2's output: made once
        per physics step (or estimator update), when a stream or a handler first asks."""
        if self._estimate_dt > 0.0:
            self.fleet.estimator.step(self._estimate_dt)
            self._estimate_dt = 0.0
            self._view = None
        if self._view is None:
            f = self.fleet
            self._view = _FleetView(
                int(self.t * 1e6),
                f.est_pos_ned.copy(),
                f.est_vel_ned.copy(),
                f.quat_ned_frd.copy(),
                f.rates_frd.copy(),
            )
        return self._view

    def snapshot(self, inst: VehicleInstance) -> Snapshot:
        """One vehicle's state now, for its telemetry and its command handlers."""
        v = self._fleet_view()
        r, cm = inst.row, inst.commander
        return Snapshot(
            v.boot_us,
            v.pos_ned[r],
            v.vel_ned[r],
            v.q[r],
            v.rates_frd[r],
            cm.armed,
            bool(self.onboard.land_detector.landed[r]),
            cm.mode,
            cm.home_ned,
            cm.ready_to_arm(self.t),
            self.fleet.pos_ned[r].copy(),
            self.fleet.vel_ned[r].copy(),
        )

    # --------------------------------------------------------------- inbound
    def on_datagram(
        self, inst: VehicleInstance, data: bytes, addr: tuple[str, int], link: str = "api"
    ) -> None:
        self.stats.datagrams_in += 1
        if self._t0 is not None:
            self._catch_up()  # a command acts from the instant it arrives, not from a past step
        inst.now = self.t
        inst.boot_us = int(self.t * 1e6)
        replies = inst.handle_datagram(data, addr, link)
        if link == "gcs":
            self.links.gcs_peer[inst.row] = addr
            for r in replies:
                self.links.send_gcs(inst, r)
            replies = []
        if inst.mission_t0 is not None:
            self.fleet.disturbance_t0 = inst.mission_t0  # one mission clock for the process
        cm = inst.commander
        sp = cm.setpoint
        if cm.offboard and sp is not None and sp.t == self.t and sp.attitude_q is None:
            self.fleet.command_row(self.t, inst.row, sp.rates_frd, sp.thrust)
            self._resting = False
        for r in replies:
            self.links.send(inst, r)

    # --------------------------------------------------------------- physics
    def _commander_tick(self) -> None:
        """The estimate moved on to now; the onboard controllers' tick, or, with every
        vehicle disarmed, only the commanders' timers (and the fleet's rest looked for)."""
        f = self.fleet
        if self._estimates:
            # EKF2 publishes at 100 Hz
            self._estimate_dt += (self.stats.steps - self._last_tick_step) * self.dt
        self._last_tick_step = self.stats.steps
        after = (self._tick_index(self.stats.steps * self.dt) + 1) * self.tick_period
        self._next_tick_step = round(self._on_step_grid(after) / self.dt)
        if not f.armed.any() and not any(inst.commander.armed for inst in self.instances):
            # all disarmed: landed by definition, nothing to control, only the timers run
            for inst in self.instances:
                if inst.commander.timer_running:
                    v = self._fleet_view()
                    r = inst.row
                    inst.commander.update(self.t, v.pos_ned[r], quat_yaw(v.q[r]), True)
            # once at rest, only a command (on_datagram) or a disturbance can end it
            if not self._resting or f.disturbances:
                self._resting = f.at_rest(self.t)
            return
        self._resting = False
        self.onboard.tick(self.t, self._fleet_view(), self.fleet)

    def step_physics(self) -> None:
        """One physics step (and, at the first step at or after each tick time, the commander
        tick). A fleet at rest (every vehicle disarmed on the ground, see
        QuadrotorFleet.at_rest) is not integrated: its state would not change, and the
        estimate moves on at the tick."""
        if self.stats.steps >= self._next_tick_step:
            self._commander_tick()
        if self._resting:
            self.stats.rest_steps += 1
        else:
            self.fleet.step(self.t, self.dt, estimate=not self._estimates)
        self.stats.steps += 1
        self.t = self.stats.steps * self.dt
        self._view = None  # its time has moved on, if nothing else

    def _catch_up(self) -> None:
        """Step the physics up to the wall clock (at most MAX_CATCH_UP_S of steps at once)."""
        assert self._t0 is not None
        behind = (self.clock() - self._t0) - self.t
        self.stats.max_lag_s = max(self.stats.max_lag_s, behind)
        n_due = int(behind / self.dt + 1e-6)  # a step due now is due, float rounding or not
        if n_due > self._max_catch_up:
            self.stats.skipped_steps += n_due - self._max_catch_up
            # give up on the lost wall time: keep the physics clock but shift the origin
            self._t0 += (n_due - self._max_catch_up) * self.dt
            n_due = self._max_catch_up
        if n_due > self.steps_per_tick:
            self.stats.late_steps += n_due - self.steps_per_tick
        for _ in range(n_due):
            self.step_physics()

    async def _loop(self) -> None:
        """Wake once a commander tick (100 Hz): catch the physics up, send what is due.

        The physics runs on demand between wakes: a datagram first steps it up to its arrival.
        Streams are sent on the tick grid, so none goes faster than 100 Hz (PX4's EKF2, which
        ODOMETRY and LOCAL_POSITION_NED carry, publishes at that rate). A fleet at rest wakes
        only when a stream falls due: its ticks have nothing to do (the catch-up runs them)."""
        self._t0 = self.clock()
        while True:
            self._catch_up()
            self._send_telemetry()
            tick = self._tick_index(self.t) + 1
            if self._resting:
                due = min(self._next_due(i) for i in self.instances)
                tick = max(tick, math.ceil(due / self.tick_period - 1e-9))
            wake = self._on_step_grid(tick * self.tick_period)
            await asyncio.sleep(max(0.0, wake - (self.clock() - self._t0)))

    def _tick_index(self, t: float) -> int:
        """The last commander tick time at or before t, counted in ticks from 0."""
        return math.floor(t / self.tick_period + 1e-9)

    def _on_step_grid(self, t: float) -> float:
        """The first physics step time at or after t, s."""
        return math.ceil(t / self.dt - 1e-9) * self.dt

    def _next_due(self, inst: VehicleInstance) -> float:
        """When the instance's next message falls due on the links it has open, s."""
        gcs = inst.next_due("gcs") if self.links.has_gcs(inst.row) else math.inf
        return min(inst.next_due(), gcs)

    def _send_telemetry(self) -> None:
        """The streams due now on every instance's links: the payloads of the messages made of
        the state alone (telemetry.BATCHED) for all instances that need one in one pass per
        message, then each instance's frames."""
        dues = []
        rows_of: dict[int, set[int]] = {}
        for inst in self.instances:
            due = inst.due_streams(self.t, LINKS if self.links.has_gcs(inst.row) else LINKS[:1])
            if due is None:
                continue
            dues.append((inst, due))
            if not inst.out.signs:  # a signing vehicle's frames go through pymavlink
                for msg_ids in due.values():
                    for msg_id in msg_ids:
                        if msg_id in telemetry.BATCHED:
                            rows_of.setdefault(msg_id, set()).add(inst.row)
        if not dues:
            return
        ready = self._batched_payloads(rows_of)
        for inst, due in dues:
            frames = inst.stream_frames(due, ready.get(inst.row, {}))
            for data in frames["api"]:
                self.links.send(inst, data)
            for data in frames.get("gcs", ()):
                self.links.send_gcs(inst, data)

    def _batched_payloads(self, rows_of: dict[int, set[int]]) -> dict[int, dict[int, bytes]]:
        """row -> message id -> payload, for the messages of telemetry.BATCHED due on rows."""
        ready: dict[int, dict[int, bytes]] = {}
        if not rows_of:
            return ready
        v = self._fleet_view()
        every = telemetry.StateRows(v.boot_us, v.pos_ned, v.vel_ned, v.q, v.rates_frd)
        n = len(self.instances)
        for msg_id, row_set in rows_of.items():
            rows = sorted(row_set)
            if len(rows) == n:
                state = every  # the usual case: every vehicle's streams in one phase
            else:
                state = telemetry.StateRows(
                    v.boot_us, v.pos_ned[rows], v.vel_ned[rows], v.q[rows], v.rates_frd[rows]
                )
            raw = telemetry.BATCHED[msg_id](state).tobytes()
            size = len(raw) // len(rows)
            for j, r in enumerate(rows):
                payloads = ready.get(r)
                if payloads is None:
                    payloads = ready[r] = {}
                payloads[msg_id] = raw[j * size : (j + 1) * size]
        return ready

    async def run(self, stop: asyncio.Event) -> None:
        await self.links.open()
        try:
            async with asyncio.TaskGroup() as tg:
                task = tg.create_task(self._loop())
                await stop.wait()
                task.cancel()
        finally:
            self.links.close()

    def report(self) -> str:
        ru = resource.getrusage(resource.RUSAGE_SELF)
        lines = [
            f"physics: {self.stats.steps} steps at {1 / self.dt:.0f} Hz, "
            f"{self.stats.late_steps} late, {self.stats.skipped_steps} skipped, "
            f"{self.stats.rest_steps} at rest, "
            f"max lag {self.stats.max_lag_s * 1e3:.1f} ms; datagrams in {self.stats.datagrams_in}, "
            f"out {self.stats.datagrams_out}",
            # read by gcs bench --run (one line, this form)
            f"process: cpu {ru.ru_utime + ru.ru_stime:.2f} s, max rss {ru.ru_maxrss / 1024:.1f} MB",
        ]
        lines += self.links.report_lines()
        for inst in self.instances:
            c = dict(inst.errors.counts)
            lines.append(
                f"instance {inst.instance} (sysid {inst.sysid}): {inst.received} messages,"
                f" rejected {sum(c.values())} {c if c else ''}".rstrip()
            )
            if inst.commander.events:  # what PX4's console would have said, in order
                lines.append(f"instance {inst.instance} events: {'; '.join(inst.commander.events)}")
        return "\n".join(lines)
