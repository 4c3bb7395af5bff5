"""The ground service flown in-process on a virtual clock: its real parts, real MAVLink over
loopback UDP to vehicle-sim hosts in the same process, gamma over an in-memory bus.

Time: :class:`VirtualTimeLoop` is an asyncio loop whose clock moves only when nothing is ready
to run: it then jumps to the next timer. A flight takes the CPU it needs and no more wall
time, and a slow or busy machine changes nothing (no deadline is ever missed unless a test
makes the clock jump, see :meth:`InProcessRun.stall`). The service and the vehicle hosts share
that clock; datagrams on loopback are in the receiver's queue when ``sendto`` returns, so a
loop that looks before it jumps sees them at once.

Vehicles: :class:`InProcessLauncher` is the service's launcher (gcs.run.launcher.Launcher) for
vehicle-sim hosts built from the very arguments gcs run gives its processes
(gcs.run.spawn.group_args); a test can end one (as a killed process) or start it again (an
autopilot that rebooted).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import selectors
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.check import mission_signing_key
from gcs.mission.schema import Mission, VehicleConfig
from gcs.monitor.options import MonitorOptions
from gcs.monitor.service import Monitor
from gcs.run.gamma_local import LocalTransport
from gcs.run.ports import Ports, busy_simulator_ports, free_layout
from gcs.run.service import FleetService, RunOptions
from gcs.run.spawn import group_args, group_vehicles
from vehicle_sim.cli import _validate, build_configs, build_parser
from vehicle_sim.host import VehicleHost

__all__ = [
    "VirtualTimeLoop",
    "InProcessLauncher",
    "InProcessRun",
    "fly_in_process",
    "fly_shards_in_process",
    "EPOCH",
]

EPOCH = 1.8e9
"""The virtual wall clock's reading at virtual time 0 (seconds since 1970, in 2027)."""


class _JumpingSelector(selectors.BaseSelector):
    """A selector that, when nothing is ready, moves the virtual clock by the timeout it was
    given instead of waiting."""

    def __init__(self, loop: VirtualTimeLoop) -> None:
        self._real = selectors.DefaultSelector()
        self._loop = loop

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        ready = self._real.select(0)
        if ready or timeout == 0:
            return ready
        if timeout is None:  # no timer at all: only another thread can wake the loop
            return self._real.select(1.0)
        self._loop.now += timeout
        return []

    def get_key(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.get_key(fileobj)

    def get_map(self) -> Mapping[Any, selectors.SelectorKey]:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    def __init__(self) -> None:
        self.now = 0.0
        super().__init__(_JumpingSelector(self))

    def time(self) -> float:
        return self.now

    def wall(self) -> float:
        return EPOCH + self.now


@dataclass
class _Group:
    vehicles: list[VehicleConfig]
    host: VehicleHost
    stop: asyncio.Event
    task: asyncio.Task[None]
    code: int | None = None


class InProcessLauncher:
    """vehicle-sim hosts on this process's loop, one per group of gcs run's processes."""

    simulated = True

    def __init__(
        self,
        m: Mission,
        vehicles: list[VehicleConfig],
        out_dir: Path,
        ports: Ports,
        count: int,
        own_frames: bool = False,
    ) -> None:
        """``own_frames``: every vehicle's local frame starts where it stands, as PX4 SITL's
        instances do (each reports (0, 0, 0) at first, wherever the mission has it)."""
        self.m, self.vehicles, self.out_dir, self.ports = m, vehicles, out_dir, ports
        self.count = max(1, count)
        self.own_frames = own_frames
        self.key = mission_signing_key(m)
        self.groups: list[_Group] = []
        self._reported: set[int] = set()

    def busy(self) -> list[str]:
        return busy_simulator_ports(self.vehicles, self.ports)

    def _host(self, group: list[VehicleConfig]) -> VehicleHost:
        vdir = self.out_dir / "vehicles"
        vdir.mkdir(parents=True, exist_ok=True)
        args = build_parser().parse_args(group_args(self.m, group, self.ports, vdir))
        _validate(args)
        configs = [dataclasses.replace(c, signing_key=self.key) for c in build_configs(args)]
        if self.own_frames:
            configs = [dataclasses.replace(c, initial_ned=(0.0, 0.0, 0.0)) for c in configs]
        loop = asyncio.get_running_loop()
        return VehicleHost(configs, args.physics_hz, clock=loop.time, integrator=args.integrator)

    def _spawn(self, group: list[VehicleConfig]) -> _Group:
        host, stop = self._host(group), asyncio.Event()
        return _Group(group, host, stop, asyncio.create_task(host.run(stop)))

    async def start(self, say: Callable[[str], None]) -> None:
        self.groups = [self._spawn(g) for g in group_vehicles(self.vehicles, self.count)]
        await asyncio.sleep(0)  # their sockets are bound

    def _of(self, name: str) -> int:
        return next(k for k, g in enumerate(self.groups) if name in [v.name for v in g.vehicles])

    async def end(self, name: str, code: int | None = -9) -> None:
        """The process simulating ``name`` ends (as if killed): its sockets close. With
        ``code`` None the launcher does not know (a vehicle it did not start)."""
        g = self.groups[self._of(name)]
        g.task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await g.task
        g.code = code

    async def freeze(self, name: str, seconds: float) -> None:
        """The simulator of ``name`` stops for ``seconds`` (as under SIGSTOP): it neither
        sends nor hears; then it goes on, its physics caught up."""
        links = self.groups[self._of(name)].host.links
        send, hear = links.send, links.deliver
        links.send = lambda *a: None  # type: ignore[method-assign]
        links.deliver = lambda *a: None
        try:
            await asyncio.sleep(seconds)
        finally:
            links.send, links.deliver = send, hear  # type: ignore[method-assign]

    async def restart(self, name: str) -> None:
        """The simulator of ``name`` ends and starts again at once: its autopilot reboots."""
        k = self._of(name)
        await self.end(name)
        self.groups[k] = self._spawn(self.groups[k].vehicles)
        await asyncio.sleep(0)

    def exited(self) -> list[tuple[list[VehicleConfig], int]]:
        out = []
        for k, g in enumerate(self.groups):
            if g.code is not None and k not in self._reported:
                self._reported.add(k)
                out.append((g.vehicles, g.code))
        return out

    def exit_line(self, group: list[VehicleConfig], code: int) -> str:
        return f"its vehicle-sim (instance {group[0].instance}) ended with code {code}"

    async def stop(self) -> None:
        for g in self.groups:
            g.stop.set()
        for g in self.groups:
            with contextlib.suppress(asyncio.CancelledError):
                await g.task

    def autopilot(self) -> dict[str, Any]:
        return {"kind": "vehicle-sim"}

    def vehicle_figures(self) -> dict[str, dict[str, Any]]:
        return {}

    def host_of(self, name: str) -> VehicleHost:
        return self.groups[self._of(name)].host


@dataclass
class InProcessRun:
    """One in-process ``gcs run``: its service, its vehicles, what it said."""

    loop: VirtualTimeLoop
    service: FleetService
    launcher: InProcessLauncher
    transport: LocalTransport
    said: list[str] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)

    def mission_time(self) -> float | None:
        bus = self.service.bus
        return None if bus.t0_wall is None else bus.mission_time()

    async def at(self, t: float) -> None:
        """Until mission time t."""
        while (now := self.mission_time()) is None or now < t:
            await asyncio.sleep(0.01)

    async def stall(self, every_s: float, for_s: float) -> None:
        """Every ``every_s`` the loop's clock jumps ``for_s`` with nothing run meanwhile: the
        whole process stalls, as on a machine that has no CPU to give it."""
        while True:
            await asyncio.sleep(every_s)
            self.loop.now += for_s


Act = Callable[[InProcessRun], Awaitable[None]]


def _service(
    loop: VirtualTimeLoop,
    m: Mission,
    opt: RunOptions,
    transport: LocalTransport,
    own_frames: bool = False,
) -> InProcessRun:
    local = [v for v in m.vehicles if opt.vehicles is None or v.name in opt.vehicles]
    launcher = InProcessLauncher(m, local, opt.out_dir, opt.ports, opt.count, own_frames)
    said: list[str] = []
    service = FleetService(
        m,
        opt,
        clock=loop.time,
        wall_clock=loop.wall,
        launcher=launcher,
        transport=transport,
        say=said.append,
    )
    return InProcessRun(loop, service, launcher, transport, said)


def _fly(
    loop: VirtualTimeLoop,
    runs: list[InProcessRun],
    act: Act | None,
    beside: Callable[[], Awaitable[Any]] | None = None,
) -> Any:
    """Every service to its end on the loop, ``act(runs[0])`` beside them; and ``beside()``
    with them (a ground monitor), whose result is returned."""

    async def one(run: InProcessRun) -> None:
        run.summary = await run.service.run()

    async def main() -> Any:
        side = asyncio.ensure_future(act(runs[0])) if act is not None else None
        try:
            also = [beside()] if beside is not None else []
            got = await asyncio.gather(*also, *(one(r) for r in runs))
            return got[0] if also else None
        finally:
            if side is not None:
                failed = side.done() and not side.cancelled() and side.exception()
                side.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await side
                if failed:
                    raise failed

    try:
        return loop.run_until_complete(main())
    finally:
        loop.run_until_complete(loop.shutdown_asyncgens())
        loop.close()


def fly_in_process(
    m: Mission,
    out: Path,
    act: Act | None = None,
    *,
    count: int = 4,
    own_frames: bool = False,
    gcs_links: bool = False,
    **options: Any,
) -> InProcessRun:
    """Fly ``m`` with gcs run's service in-process on a virtual clock (out: the run's folder);
    ``act(run)`` runs beside it (to end a vehicle mid-flight, say). RunOptions from
    ``options``; the summary and every line the service said are on the returned run. With
    ``own_frames`` the vehicles start their local frames where they stand (PX4 SITL). The
    vehicles stream on their GCS links (PX4 SITL's udp 18570+i, which the service never
    reads: about 12 % of an in-process flight's CPU) only with ``gcs_links``, for a test that
    talks to them there as QGroundControl would."""
    loop = VirtualTimeLoop()
    ports = free_layout(len(m.vehicles), gcs_links)
    options = {"realtime": False, "mcap": False, **options}
    opt = RunOptions(out_dir=out, ports=ports, count=count, **options)
    run = _service(loop, m, opt, LocalTransport(loop.time), own_frames)
    _fly(loop, [run], act)
    return run


def fly_shards_in_process(
    m: Mission, out: Path, shards: list[tuple[str, ...]], **options: Any
) -> list[InProcessRun]:
    """The mission as ``gcs run --vehicles`` shards, one service each (out/<shard>), on one
    loop and one gamma bus: what the shards of one fleet on separate machines do, which meet
    only through gamma and the start barrier."""
    runs, _ = fly_shards_with_monitor(m, out, shards, None, **options)
    return runs


def fly_shards_with_monitor(
    m: Mission,
    out: Path,
    shards: list[tuple[str, ...]],
    monitor: MonitorOptions | None,
    act: Act | None = None,
    **options: Any,
) -> tuple[list[InProcessRun], Monitor | None]:
    """:func:`fly_shards_in_process`, with a ground monitor on the same bus (given its
    options; it has run when this returns) and ``act(first shard)`` beside them."""
    loop = VirtualTimeLoop()
    ports = free_layout(len(m.vehicles), gcs_links=False)  # (see fly_in_process)
    bus = LocalTransport(loop.time)
    runs = []
    for shard in shards:
        opt = RunOptions(
            out_dir=out / "".join(shard),
            vehicles=shard,
            ports=ports,
            count=len(shard),
            realtime=False,
            mcap=False,
            **options,
        )
        runs.append(_service(loop, m, opt, bus))
    watcher = None
    if monitor is not None:
        watcher = Monitor(
            m, monitor, bus, clock=loop.time, wall_clock=loop.wall, say=lambda _: None
        )
    _fly(loop, runs, act, watcher.run if watcher is not None else None)
    return runs, watcher
