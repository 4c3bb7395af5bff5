"""Bringing a fleet to the start, and back to the ground: the MAVLink steps of a run before
and after its control loop, every vehicle at once.

Start: every heartbeat and ODOMETRY -> where each vehicle stands against the mission ->
streams at the control loop's rate -> MPC_THR_HOVER and COM_OF_LOSS_T -> zero-rate setpoints
streaming -> the pre-arm checks pass -> arm -> OFFBOARD (ACK, then heartbeat). End: Hold (the
fleet held), Land, disarm. Each step runs for all the vehicles at once, one task each, so a
dead link costs its own timeout, not the others' (one after another, 64 vehicles took seconds,
past PX4's offboard timeout); every failure is said, in one line.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable, Sequence
from typing import TypeVar, cast

import numpy as np

from gcs.frames import enu_to_ned
from gcs.mavlink.codec import mavlink2
from gcs.mavlink.conventions import autopilot_name
from gcs.mavlink.px4_modes import AutoSubMode, MainMode
from gcs.mission.schema import VehicleConfig
from gcs.run.errors import StartupError
from gcs.run.launcher import Launcher
from gcs.run.link import LinkError, VehicleLink

__all__ = ["FleetSteps", "IdleStream", "OFFBOARD"]

OFFBOARD, AUTO = int(MainMode.OFFBOARD), int(MainMode.AUTO)
AUTO_LAND, AUTO_LOITER = int(AutoSubMode.LAND), int(AutoSubMode.LOITER)
ORIGIN_TOLERANCE_M = 0.5
IDLE_SETPOINT_S = 0.02
"""Zero-rate setpoints before the take-off: 50 Hz (PX4 wants more than 2 Hz for OFFBOARD)."""
ASK_ODOMETRY_S = 1.0
"""A vehicle heard but sending no ODOMETRY is asked for it this often while the start waits."""
READY_SILENT_S = 3.0
"""A vehicle that sends no SYS_STATUS for this long after connecting reports no pre-arm state."""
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
        links: Sequence[VehicleLink],
        vehicles: Sequence[VehicleConfig],
        launcher: Launcher,
        clock: Callable[[], float],
    ) -> None:
        self.links, self.vehicles, self.launcher, self.clock = links, vehicles, launcher, clock
        self.idle = IdleStream(links)

    async def each(self, step: Callable[[VehicleLink], Awaitable[T]]) -> list[T]:
        """``step`` for every vehicle at once, one task each in a TaskGroup; every vehicle's
        failure is said in one line, anything else is raised as it is."""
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

    async def read_param(self, name: str) -> np.ndarray:
        """A parameter of every vehicle (PARAM_REQUEST_READ)."""
        return np.array(await self.each(lambda lk: lk.read_param(name)))

    async def _wait_ready_to_arm(self, timeout_s: float) -> None:
        """Until every vehicle that reports its pre-arm checks (SYS_STATUS, as PX4 does) says
        they pass: PX4's EKF2 needs some seconds after boot, and arming before is refused."""
        start = self.clock()
        end = start + timeout_s
        while self.clock() < end:
            # a vehicle that has sent no SYS_STATUS for READY_SILENT_S does not report them
            silent_ok = self.clock() - start > READY_SILENT_S
            if all(lk.ready_to_arm or (lk.ready_to_arm is None and silent_ok) for lk in self.links):
                return
            await self.idle.wait(0.1)
        bad = [lk.name for lk in self.links if not lk.ready_to_arm]
        raise StartupError(f"pre-arm checks not passed within {timeout_s:g} s: {', '.join(bad)}")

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

    async def arm_and_offboard(self, ready_timeout_s: float) -> None:
        await self.idle.wait(0.3)
        await self._wait_ready_to_arm(ready_timeout_s)
        await self.each(self._arm)
        await self.each(self._offboard)
        end = self.clock() + 3.0
        while self.clock() < end:
            await self.idle.wait(0.1)
            if all(lk.main_mode == OFFBOARD and lk.armed for lk in self.links):
                return
        bad = [lk.name for lk in self.links if not (lk.main_mode == OFFBOARD and lk.armed)]
        raise StartupError(f"heartbeat does not show OFFBOARD and armed for {', '.join(bad)}")

    # ---------------------------------------------------------------- end
    async def _set_mode_all(self, sub_mode: int) -> None:
        """Every vehicle to AUTO.<sub_mode> at once (a dead link costs its own timeout only)."""

        async def switch(lk: VehicleLink) -> None:
            with contextlib.suppress(LinkError):
                await lk.command(
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    1.0,
                    float(AUTO),
                    float(sub_mode),
                    retries=2,
                )

        await self.each(switch)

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
        async def disarm(lk: VehicleLink) -> None:
            if lk.armed:
                with contextlib.suppress(LinkError):
                    await lk.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)

        await self.each(disarm)
