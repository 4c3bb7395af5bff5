"""The vehicles' watch during the control loop: which are lost, which are held out.

Lost: its heartbeat or telemetry stopped, or the process that simulated it (started here)
ended. Held: its autopilot restarted (its boot time went back), a lost vehicle answers again,
or it left OFFBOARD (its failsafe, or another ground station) while armed. Each vehicle's agent
tells what happened to it (:meth:`gcs.run.vehicle_agent.VehicleAgent.look`); the launcher tells
which processes ended. Either way the vehicle leaves the graph
(:meth:`gcs.fleet.tick.FleetTick.lose` / ``hold``); a held vehicle is said and gets no
setpoints, so it is never flown again silently.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

from gcs.fleet.tick import FleetTick
from gcs.run.launcher import Launcher
from gcs.run.vehicle_agent import HEARTBEAT_TIMEOUT_MIN_S, VehicleAgent, VehicleEvent

__all__ = ["VehicleWatch", "VehicleEvent", "HEARTBEAT_TIMEOUT_MIN_S"]


class VehicleWatch:
    def __init__(
        self,
        agents: Sequence[VehicleAgent],
        launcher: Launcher,
        timeout_s: float,
        say: Callable[[str], None],
    ) -> None:
        self.agents, self.launcher, self.timeout_s, self.say = agents, launcher, timeout_s, say
        self.row = {a.name: i for i, a in enumerate(agents)}
        self.events: list[VehicleEvent] = []
        self.lost: dict[str, str] = {}
        """Why each lost vehicle was lost (its event's ``why``)."""
        self.held: dict[str, str] = {}
        """Vehicles that came back (restarted, or answering after a loss): never flown again."""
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
        for i, agent in enumerate(self.agents):
            if agent.name not in self.held:
                e = agent.look(now, t, bool(active[i]), self.start, self.timeout_s)
                if e is not None:
                    self._apply(i, now, e)
        # a process started here that has ended is known at once, without waiting for its
        # telemetry to time out (and its log is named)
        for group, code in self.launcher.exited():
            for v in group:
                i = self.row[v.name]
                if active[i]:
                    line = self.launcher.exit_line(group, code)
                    why = f"{line}, at mission t = {t:.2f} s"
                    self._apply(i, now, VehicleEvent(t, v.name, "process_ended", why))

    def _apply(self, i: int, now: float, e: VehicleEvent) -> None:
        """The event to the fleet: the vehicle held or lost, the event kept and said."""
        assert self.tick is not None
        if e.held:
            self.tick.hold(i)
        else:
            self.tick.lose(i)
            self.agents[i].lost_at = now
        self.events.append(e)
        (self.held if e.held else self.lost)[e.vehicle] = e.why
        self.say(e.line())

    def event_records(self) -> list[dict[str, Any]]:
        """summary.json's ``vehicle_events``."""
        return [{**asdict(e), "held": e.held} for e in self.events]
