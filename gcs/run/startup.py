"""Bringing a fleet to the start, and back to the ground: the MAVLink steps of a run before
and after its control loop, every vehicle at once.

Start: every heartbeat and ODOMETRY -> where each vehicle stands against the mission -> each
vehicle's agent prepares it (firmware, streams, truth, MPC_THR_HOVER and COM_OF_LOSS_T, its
pre-arm checks; :mod:`gcs.run.vehicle_agent`) while zero-rate setpoints stream -> each arms
and takes OFFBOARD. End: Hold (the fleet held), Land, disarm. Each part runs for all the
vehicles at once, one task each in a TaskGroup, so a dead link costs its own timeout, not the
others' (one after another, 64 vehicles took seconds, past PX4's offboard timeout); every
failure is said, in one line.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable, Sequence
from typing import TypeVar, cast

import numpy as np

from gcs.frames import enu_to_ned
from gcs.mavlink.conventions import autopilot_name
from gcs.mission.schema import VehicleConfig
from gcs.run.errors import StartupError
from gcs.run.launcher import Launcher
from gcs.run.link import LinkError, VehicleLink
from gcs.run.vehicle_agent import AUTO_LAND, AUTO_LOITER, Prepared, VehicleAgent

__all__ = ["FleetSteps", "IdleStream"]

ORIGIN_TOLERANCE_M = 0.5
IDLE_SETPOINT_S = 0.02
"""Zero-rate setpoints before the take-off: 50 Hz (PX4 wants more than 2 Hz for OFFBOARD)."""
ASK_ODOMETRY_S = 1.0
"""A vehicle heard but sending no ODOMETRY is asked for it this often while the start waits."""
T = TypeVar("T")


def _autopilot(mav_autopilot: int) -> str:
    name = autopilot_name(mav_autopilot)
    return f"{mav_autopilot} ({name})" if name else str(mav_autopilot)


class IdleStream:
    """Zero-rate setpoints in a task of their own, from the first command to the take-off:
    OFFBOARD needs a steady stream, and PX4 falls back on its failsafe after COM_OF_LOSS_T
    without one, even while the ground waits for replies."""

    def __init__(self, links: Sequence[VehicleLink]) -> None:
        self.links = links
        self._task: asyncio.Task[None] | None = None

    async def wait(self, seconds: float) -> None:
        """Wait while the setpoints stream (started if they do not yet)."""
        if self._task is None or self._task.done():
            self._task = asyncio.create_task(self._stream())
        await asyncio.sleep(seconds)

    async def _stream(self) -> None:
        while True:
            for link in self.links:
                link.send_rates(np.zeros(3), 0.0)
            await asyncio.sleep(IDLE_SETPOINT_S)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None


class FleetSteps:
    def __init__(
        self,
        agents: Sequence[VehicleAgent],
        vehicles: Sequence[VehicleConfig],
        launcher: Launcher,
        clock: Callable[[], float],
    ) -> None:
        self.agents, self.vehicles, self.launcher, self.clock = agents, vehicles, launcher, clock
        self.links = [a.link for a in agents]
        self.idle = IdleStream(self.links)

    async def each(self, step: Callable[[VehicleAgent], Awaitable[T]]) -> list[T]:
        """``step`` for every vehicle's agent at once, one task each in a TaskGroup; every
        vehicle's failure is said in one line, anything else is raised as it is."""
        failed: list[BaseException] = []

        async def one(agent: VehicleAgent) -> T | None:
            try:
                return await step(agent)
            except (StartupError, LinkError) as exc:
                failed.append(exc)
                return None

        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(one(a)) for a in self.agents]
        if failed:
            raise StartupError("; ".join(str(g) for g in failed))
        return [cast(T, t.result()) for t in tasks]  # none failed: every one returned

    # -------------------------------------------------------------- start
    async def wait_heartbeats(self, timeout_s: float, where: Callable[[str], str]) -> None:
        """Until every vehicle has sent a heartbeat and an ODOMETRY (a process started here
        that ends meanwhile is said at once, with its log)."""
        end = self.clock() + timeout_s
        asked: dict[str, float] = {}
        while self.clock() < end:
            for group, code in self.launcher.exited():
                raise StartupError(
                    ", ".join(v.name for v in group) + ": " + self.launcher.exit_line(group, code)
                )
            now = self.clock()
            for link in self.links:
                unsigned = link.unsigned_reason()
                if unsigned is not None:
                    raise StartupError(unsigned)
                link.send_heartbeat()
                # heard, but no ODOMETRY yet: a link that does not stream it unasked
                silent = link.heartbeat is not None and link.odometry is None
                if silent and now - asked.get(link.name, -ASK_ODOMETRY_S) >= ASK_ODOMETRY_S:
                    asked[link.name] = now
                    link.ask_for_odometry()
            if all(lk.heartbeat is not None and lk.odometry is not None for lk in self.links):
                self._check_autopilots()
                return
            await asyncio.sleep(0.1)
        missing = [lk.name for lk in self.links if lk.heartbeat is None or lk.odometry is None]
        raise StartupError(
            f"no heartbeat/telemetry within {timeout_s:g} s from "
            + ", ".join(f"{n} ({where(n)})" for n in missing)
        )

    def _check_autopilots(self) -> None:
        """A vehicle whose heartbeat names another autopilot than the fleet file: refused."""
        wrong = [
            f"{lk.name}: its HEARTBEAT says autopilot {_autopilot(lk.heartbeat.autopilot)}, the "
            f"fleet file says {_autopilot(lk.autopilot)}"
            for lk in self.links
            if lk.autopilot is not None and lk.heartbeat.autopilot != lk.autopilot
        ]
        if wrong:
            raise StartupError("; ".join(wrong))

    def origin_offsets(self, align: bool) -> np.ndarray:
        """Each vehicle's frame offset, NED (added to every position it reports).

        vehicle-sim shares the mission's local frame, so where it says it stands and where the
        mission says it stands agree. PX4 SITL starts every instance's local frame at its own
        spawn point: with ``align`` the difference is taken as that vehicle's frame offset;
        without it, a vehicle more than ORIGIN_TOLERANCE_M away is refused, rather than flown
        from a wrong position.
        """
        want = enu_to_ned(np.array([v.initial_position_m for v in self.vehicles], dtype=float))
        have = np.array([lk.odometry.pos_ned for lk in self.links])  # type: ignore[union-attr]
        if align:
            return want - have
        off = np.linalg.norm(want - have, axis=1)
        bad = [
            f"{v.name} ({d:.2f} m)"
            for v, d in zip(self.vehicles, off, strict=True)
            if d > ORIGIN_TOLERANCE_M
        ]
        if bad:
            raise StartupError(
                "vehicles are not where the mission says they stand: "
                + ", ".join(bad)
                + "; for PX4 SITL (one local frame per vehicle) use --align-origins"
            )
        return np.zeros_like(want)

    def truth_offsets(self, align: bool, origin: np.ndarray) -> np.ndarray | None:
        """Each vehicle's truth's frame offset, NED, on the ground before the take-off (None:
        no vehicle sends its truth). Where the local frames are aligned (PX4 SITL) the vehicles
        stand where the mission says, in truth: that is the offset, and the estimate's error
        at the alignment is the estimate's, not the truth's. vehicle-sim's truth shares its
        estimate's frame."""
        if all(lk.truth.row is None for lk in self.links):
            return None
        for lk in self.links:
            lk.truth.freeze()
        if not align:
            return origin
        want = enu_to_ned(np.array([v.initial_position_m for v in self.vehicles], dtype=float))
        have = np.array([lk.truth.sample(self.clock())[0][:3] for lk in self.links])
        return want - have

    async def prepare(
        self, control_rate_hz: float, simulated: bool, ready_timeout_s: float
    ) -> list[Prepared]:
        """Every vehicle prepared by its agent, zero-rate setpoints streaming from the start
        (PX4 wants them before OFFBOARD, and checks none before)."""
        await self.idle.wait(0.0)
        return await self.each(lambda a: a.prepare(control_rate_hz, simulated, ready_timeout_s))

    async def take_control(self) -> None:
        """Every vehicle armed and in OFFBOARD, the setpoints streaming for 0.3 s at least
        before (OFFBOARD is refused without a steady stream)."""
        await self.idle.wait(0.3)
        await self.each(lambda a: a.take_control())

    # ---------------------------------------------------------------- end
    async def _set_mode_all(self, sub_mode: int) -> None:
        """Every vehicle to AUTO.<sub_mode> at once (a dead link costs its own timeout only)."""
        await self.each(lambda a: a.switch_to(sub_mode))

    async def _heartbeats_while(self, done: Callable[[], bool], seconds: float) -> None:
        end = self.clock() + seconds
        while self.clock() < end and not done():
            for lk in self.links:
                lk.send_heartbeat()
            await asyncio.sleep(0.1)

    async def hold(self, seconds: float) -> None:
        """The fleet held: every vehicle to the autopilot's Hold (it brakes and keeps its
        position), for ``seconds``, before the landing."""
        await self._set_mode_all(AUTO_LOITER)
        await self._heartbeats_while(lambda: False, seconds)

    async def land(self) -> dict[str, bool]:
        """Every vehicle to Land, until each has landed or gone silent (20 s at most); which
        had landed."""
        await self.idle.stop()
        await self._set_mode_all(AUTO_LAND)
        await self._heartbeats_while(
            lambda: all(lk.landed or lk.heartbeat_at < self.clock() - 2 for lk in self.links),
            20.0,
        )
        return self.landed()

    def landed(self) -> dict[str, bool]:
        return {lk.name: lk.landed for lk in self.links}

    async def disarm(self) -> None:
        await self.each(lambda a: a.disarm())
