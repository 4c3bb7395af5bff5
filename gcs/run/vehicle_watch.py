"""The vehicles' watch during the control loop: which are lost, which are held out.

Lost: its heartbeat or telemetry stopped, or the process that simulated it (started here)
ended. Held: its autopilot restarted (its boot time went back), a lost vehicle answers again,
or it left OFFBOARD (its failsafe, or another ground station) while armed. Either way it leaves
the graph (:meth:`gcs.fleet.tick.FleetTick.lose` / ``hold``); a held vehicle is said and gets
no setpoints, so it is never flown again silently.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

from gcs.fleet.tick import FleetTick
from gcs.mavlink.px4_modes import MainMode
from gcs.mission.schema import VehicleConfig
from gcs.run.launcher import Launcher
from gcs.run.link import VehicleLink
from gcs.run.startup import OFFBOARD

__all__ = ["VehicleWatch", "VehicleEvent", "HEARTBEAT_TIMEOUT_MIN_S"]

HEARTBEAT_TIMEOUT_MIN_S = 5.0
"""5 heartbeat periods: the 100+ Hz telemetry is the proof of life that counts; a 1 Hz
heartbeat lost twice in a row (a full socket buffer under load) must not lose a vehicle."""


def _mode_name(main_mode: int) -> str:
    try:
        return MainMode(main_mode).name
    except ValueError:
        return f"main mode {main_mode}"


EventKind = Literal["silent", "process_ended", "restarted", "answered_again", "left_offboard"]
HELD_KINDS = frozenset({"restarted", "answered_again", "left_offboard"})


@dataclass(frozen=True)
class VehicleEvent:
    """What the watch saw happen to one vehicle: lost (``silent``: no heartbeat or telemetry;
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


class VehicleWatch:
    def __init__(
        self,
        links: Sequence[VehicleLink],
        vehicles: Sequence[VehicleConfig],
        launcher: Launcher,
        timeout_s: float,
        say: Callable[[str], None],
    ) -> None:
        self.links, self.launcher, self.timeout_s, self.say = links, launcher, timeout_s, say
        self.row = {v.name: i for i, v in enumerate(vehicles)}
        self.events: list[VehicleEvent] = []
        self.lost: dict[str, str] = {}
        """Why each lost vehicle was lost (its event's ``why``)."""
        self.held: dict[str, str] = {}
        """Vehicles that came back (restarted, or answering after a loss): never flown again."""
        self._lost_at: dict[str, float] = {}
        self.tick: FleetTick | None = None
        self.start = -math.inf
        """The loop's clock at the take-off: what happened before it is not held against."""

    def gone(self) -> set[str]:
        return self.lost.keys() | self.held.keys()

    def update(self, now: float, t: float) -> None:
        """Look at every vehicle at ``now`` (the loop's clock), mission time ``t``."""
        tick = self.tick
        assert tick is not None
        active = tick.ctrl.active
        for i, lk in enumerate(self.links):
            if lk.name not in self.held:
                self._look_at(i, lk, bool(active[i]), now, t)
        # a process started here that has ended is known at once, without waiting for its
        # telemetry to time out (and its log is named)
        for group, code in self.launcher.exited():
            for v in group:
                i = self.row[v.name]
                if active[i]:
                    line = self.launcher.exit_line(group, code)
                    self._lose(i, now, t, "process_ended", f"{line}, at mission t = {t:.2f} s")

    def _look_at(self, i: int, lk: VehicleLink, active: bool, now: float, t: float) -> None:
        """One vehicle not held yet: restarted, back after its loss, out of OFFBOARD, silent."""
        at = f"at mission t = {t:.2f} s"
        if lk.restarted_at is not None and lk.restarted_at > self.start:
            jump = lk.boot.last_jump_s
            why = f"autopilot restarted: its boot time went back {jump:.1f} s against the "
            self._hold(i, t, "restarted", why + f"ground clock, {at}")
        elif lk.name in self.lost:
            since = self._lost_at[lk.name]
            if lk.heartbeat_at > since and lk.odometry_at > since:
                self._hold(i, t, "answered_again", f"answered again {at} after its loss")
        elif not active:
            return
        elif lk.armed and lk.main_mode != OFFBOARD and lk.heartbeat_at > self.start:
            self._hold(
                i,
                t,
                "left_offboard",
                f"left OFFBOARD for {_mode_name(lk.main_mode)} {at} "
                "(its autopilot's failsafe, or another ground station): it flies itself",
            )
        else:
            age_hb, age_odo = now - lk.heartbeat_at, now - lk.odometry_at
            # telemetry streams at 100+ Hz; heartbeats at 1 Hz, so they get 5 periods at least
            hb_limit = max(self.timeout_s, HEARTBEAT_TIMEOUT_MIN_S)
            if age_odo > self.timeout_s or age_hb > hb_limit:
                why = f"no heartbeat for {age_hb:.2f} s / telemetry for {age_odo:.2f} s {at}"
                self._lose(i, now, t, "silent", why)

    def _lose(self, i: int, now: float, t: float, kind: EventKind, why: str) -> None:
        assert self.tick is not None
        self.tick.lose(i)
        self._lost_at[self.links[i].name] = now
        self._event(VehicleEvent(t, self.links[i].name, kind, why))

    def _hold(self, i: int, t: float, kind: EventKind, why: str) -> None:
        assert self.tick is not None
        self.tick.hold(i)
        self._event(VehicleEvent(t, self.links[i].name, kind, why))

    def _event(self, e: VehicleEvent) -> None:
        self.events.append(e)
        (self.held if e.held else self.lost)[e.vehicle] = e.why
        self.say(e.line())

    def event_records(self) -> list[dict[str, Any]]:
        """summary.json's ``vehicle_events``."""
        return [{**asdict(e), "held": e.held} for e in self.events]
