"""One vehicle as the ground service handles it (not ``gcs agent``, which flies the law
onboard): its own start-up steps, one after another in a task of its own, and its health in
flight, as typed events.

Start-up, in two parts with the fleet between them (:class:`gcs.run.startup.FleetSteps` runs
every vehicle's part at once, one TaskGroup task each, so that a lossy or slow link costs its
own vehicle's time only, not every vehicle's at every step):

- :meth:`VehicleAgent.prepare`: its firmware checked (a fleet file that names one) -> streams
  at the loop's rate -> its simulated truth asked for -> MPC_THR_HOVER and COM_OF_LOSS_T read
  -> its pre-arm checks pass (PX4's EKF2 needs some seconds after boot).
- :meth:`VehicleAgent.take_control`, once every vehicle is prepared (PX4 disarms a vehicle that
  stays armed on the ground, so none is armed before the last can be): arm -> OFFBOARD,
  confirmed by its heartbeat.

In flight, :meth:`VehicleAgent.look` tells whether the vehicle restarted, answers again after
its loss, left OFFBOARD, or went silent (a :class:`VehicleEvent`, which
:class:`gcs.run.vehicle_watch.VehicleWatch` applies to the fleet).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from gcs.mavlink.budget import odometry_rate_hz
from gcs.mavlink.codec import mavlink2
from gcs.mavlink.conventions import MISSION_START_COMMAND
from gcs.mavlink.px4_modes import AutoSubMode, MainMode
from gcs.run.errors import StartupError
from gcs.run.link import LinkError, VehicleLink

__all__ = [
    "VehicleAgent",
    "VehicleEvent",
    "Prepared",
    "OFFBOARD",
    "HEARTBEAT_TIMEOUT_MIN_S",
    "READY_SILENT_S",
]

OFFBOARD, AUTO = int(MainMode.OFFBOARD), int(MainMode.AUTO)
AUTO_LAND, AUTO_LOITER = int(AutoSubMode.LAND), int(AutoSubMode.LOITER)
READY_SILENT_S = 3.0
"""A vehicle that sends no SYS_STATUS for this long after connecting reports no pre-arm state."""
OFFBOARD_SEEN_S = 5.0
"""How long the heartbeat may take to show OFFBOARD and armed after both were accepted: the
change's own heartbeat and four of PX4's 1 Hz beats. Over a radio that loses 10 % of frames,
three beats are all lost for 1 vehicle in 1,000 (a 64-vehicle start: 1 in 16), five for 1 in
100,000."""
HEARTBEAT_TIMEOUT_MIN_S = 5.0
"""5 heartbeat periods: the 100+ Hz telemetry is the proof of life that counts; a 1 Hz
heartbeat lost twice in a row (a full socket buffer under load) must not lose a vehicle."""

EventKind = Literal["silent", "process_ended", "restarted", "answered_again", "left_offboard"]
HELD_KINDS = frozenset({"restarted", "answered_again", "left_offboard"})


def _mode_name(main_mode: int) -> str:
    try:
        return MainMode(main_mode).name
    except ValueError:
        return f"main mode {main_mode}"


@dataclass(frozen=True)
class VehicleEvent:
    """What happened to one vehicle: lost (``silent``: no heartbeat or telemetry;
    ``process_ended``: the simulator started here ended) or held (``restarted``: its boot time
    went back; ``answered_again`` after its loss; ``left_offboard``: its failsafe, or another
    ground station). summary.json's ``vehicle_events`` lists them in order."""

    t: float
    """Mission time, s."""
    vehicle: str
    kind: EventKind
    why: str

    @property
    def held(self) -> bool:
        return self.kind in HELD_KINDS

    def line(self) -> str:
        """The line said when it happens."""
        if self.held:
            return f"vehicle {self.vehicle} held out of the coordinated phase: {self.why}"
        return f"vehicle {self.vehicle} lost: {self.why}"


@dataclass(frozen=True)
class Prepared:
    """What :meth:`VehicleAgent.prepare` read from the vehicle."""

    hover_throttle: float
    """MPC_THR_HOVER."""
    offboard_loss_s: float
    """COM_OF_LOSS_T."""


class VehicleAgent:
    def __init__(self, link: VehicleLink, clock: Callable[[], float]) -> None:
        self.link, self.clock = link, clock
        self.name = link.name
        self.lost_at: float | None = None
        """The loop's clock when it was lost (None: it is not)."""

    # -------------------------------------------------------------- start-up
    async def prepare(
        self, control_rate_hz: float, simulated: bool, ready_timeout_s: float
    ) -> Prepared:
        """Its steps before the arming, in order (:mod:`this module <gcs.run.vehicle_agent>`):
        ODOMETRY at the loop's rate, or at the rate its fleet-file entry allows."""
        lk = self.link
        await lk.check_firmware()
        await lk.configure_streams(odometry_rate_hz(control_rate_hz, lk.odometry_hz))
        if simulated:
            await lk.ask_for_truth()
        prepared = Prepared(
            await lk.read_param("MPC_THR_HOVER"), await lk.read_param("COM_OF_LOSS_T")
        )
        await self._ready_to_arm(ready_timeout_s)
        return prepared

    async def _ready_to_arm(self, timeout_s: float) -> None:
        """Until its pre-arm checks pass (SYS_STATUS's health, as PX4 reports them); a vehicle
        that has sent no SYS_STATUS for READY_SILENT_S reports none, and is taken as ready."""
        lk, start = self.link, self.clock()
        while self.clock() < start + timeout_s:
            silent_ok = self.clock() - start > READY_SILENT_S
            if lk.ready_to_arm or (lk.ready_to_arm is None and silent_ok):
                return
            await asyncio.sleep(0.1)
        raise StartupError(f"{self.name}: pre-arm checks not passed within {timeout_s:g} s")

    async def take_control(self) -> None:
        """Arm (again while PX4 says a check is about to pass), OFFBOARD, and its heartbeat
        showing both."""
        lk = self.link
        r = await lk.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        end = self.clock() + 5.0
        while r == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED and self.clock() < end:
            await asyncio.sleep(0.5)
            r = await lk.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if r != mavlink2.MAV_RESULT_ACCEPTED:
            raise StartupError(f"{self.name}: arming refused (MAV_RESULT {r})")
        r = await lk.command(mavlink2.MAV_CMD_DO_SET_MODE, 1.0, float(OFFBOARD), 0.0)
        if r != mavlink2.MAV_RESULT_ACCEPTED:
            raise StartupError(f"{self.name}: OFFBOARD refused (MAV_RESULT {r})")
        now = self.clock()
        end, beats = now + OFFBOARD_SEEN_S, lk.heartbeat_count
        while not (lk.main_mode == OFFBOARD and lk.armed):
            now = self.clock()
            if now > end:
                # what it showed instead, and how many came: none over a lossy radio, or
                # beats that say otherwise
                n = lk.heartbeat_count - beats
                armed = "armed" if lk.armed else "disarmed"
                raise StartupError(
                    f"{self.name}: heartbeat does not show OFFBOARD and armed within "
                    f"{OFFBOARD_SEEN_S:g} s ({n} heartbeats since, the last "
                    f"{now - lk.heartbeat_at:.1f} s ago: {_mode_name(lk.main_mode)}, {armed})"
                )
            await asyncio.sleep(0.1)

    async def tell_mission_start(self, t0_wall: float, wall_clock: Callable[[], float]) -> None:
        """When mission time t = 0 is, as seconds from now (each try says it anew), so that a
        simulator's disturbance windows match the ground's."""
        await self.link.command_with(MISSION_START_COMMAND, lambda: (t0_wall - wall_clock(),))

    # --------------------------------------------------------------- the end
    async def switch_to(self, sub_mode: int) -> None:
        """To AUTO.<sub_mode> (Hold, Land); a link that does not answer is left as it is."""
        with contextlib.suppress(LinkError):
            await self.link.command(
                mavlink2.MAV_CMD_DO_SET_MODE, 1.0, float(AUTO), float(sub_mode), retries=2
            )

    async def disarm(self) -> None:
        if self.link.armed:
            with contextlib.suppress(LinkError):
                await self.link.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)

    # -------------------------------------------------------------- in flight
    def look(
        self, now: float, t: float, active: bool, since: float, timeout_s: float
    ) -> VehicleEvent | None:
        """Its health at ``now`` (the loop's clock; mission time ``t``), what happened before
        ``since`` (the take-off) not held against it: restarted, back after its loss, out of
        OFFBOARD while it flies, or silent; None while all is well (or it is not flown)."""
        lk, at = self.link, f"at mission t = {t:.2f} s"
        if lk.restarted_at is not None and lk.restarted_at > since:
            jump = lk.boot.last_jump_s
            why = f"autopilot restarted: its boot time went back {jump:.1f} s against the "
            return VehicleEvent(t, self.name, "restarted", why + f"ground clock, {at}")
        if self.lost_at is not None:
            if lk.heartbeat_at > self.lost_at and lk.odometry_at > self.lost_at:
                why = f"answered again {at} after its loss"
                return VehicleEvent(t, self.name, "answered_again", why)
            return None
        if not active:
            return None
        if lk.armed and lk.main_mode != OFFBOARD and lk.heartbeat_at > since:
            why = (
                f"left OFFBOARD for {_mode_name(lk.main_mode)} {at} "
                "(its autopilot's failsafe, or another ground station): it flies itself"
            )
            return VehicleEvent(t, self.name, "left_offboard", why)
        age_hb, age_odo = now - lk.heartbeat_at, now - lk.odometry_at
        # telemetry streams at 100+ Hz; heartbeats at 1 Hz, so they get 5 periods at least
        if age_odo > timeout_s or age_hb > max(timeout_s, HEARTBEAT_TIMEOUT_MIN_S):
            why = f"no heartbeat for {age_hb:.2f} s / telemetry for {age_odo:.2f} s {at}"
            return VehicleEvent(t, self.name, "silent", why)
        return None
