"""Who starts a run's vehicles, and tells when one of their processes ends.

:class:`VehicleSimLauncher` starts ``vehicle-sim`` processes (gcs.run.spawn), :class:`Px4Launcher`
one PX4 SITL SIH instance per vehicle (gcs.run.px4_sitl), :class:`External` nothing (the
vehicles are already running: ``gcs run --no-spawn``, a real fleet, in-process tests). A
process that ends is told at once by :meth:`Launcher.exited`, with the log that says why.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from gcs.mission.schema import Mission, VehicleConfig
from gcs.run.ports import Ports, busy_simulator_ports
from gcs.run.px4_sitl import Px4Instance, spawn_px4
from gcs.run.spawn import group_vehicles, spawn_vehicles

__all__ = ["Launcher", "External", "VehicleSimLauncher", "Px4Launcher"]

Exit = tuple[list[VehicleConfig], int]
"""The vehicles of a process that ended, and its exit code."""


class Launcher(Protocol):
    simulated: bool
    """The vehicles are simulations (vehicle-sim, PX4 SIH): their truth is asked for."""

    def busy(self) -> list[str]:
        """What would keep the vehicles from starting now (ports held), one line each."""
        ...

    async def start(self, say: Callable[[str], None]) -> None: ...

    def exited(self) -> list[Exit]:
        """The processes that have ended since last asked."""
        ...

    def exit_line(self, group: list[VehicleConfig], code: int) -> str: ...

    async def stop(self) -> None: ...

    def autopilot(self) -> dict[str, Any]:
        """summary.json's ``autopilot``."""
        ...

    def vehicle_figures(self) -> dict[str, dict[str, Any]]:
        """What the launcher knows of each vehicle, for summary.json's ``vehicles``."""
        ...


class External:
    """Vehicles started by someone else: nothing to start, to watch or to stop."""

    simulated = False

    def busy(self) -> list[str]:
        return []

    async def start(self, say: Callable[[str], None]) -> None:
        return None

    def exited(self) -> list[Exit]:
        return []

    def exit_line(self, group: list[VehicleConfig], code: int) -> str:
        return f"exited with code {code}"

    async def stop(self) -> None:
        return None

    def autopilot(self) -> dict[str, Any]:
        return {"kind": "external"}

    def vehicle_figures(self) -> dict[str, dict[str, Any]]:
        return {}


class _Processes:
    """Processes started here, each simulating a group of the vehicles."""

    what = ""

    def __init__(self) -> None:
        self.procs: list[asyncio.subprocess.Process] = []
        self.groups: list[list[VehicleConfig]] = []
        self._reported: set[int] = set()

    def exited(self) -> list[Exit]:
        out = []
        for k, p in enumerate(self.procs):
            if p.returncode is not None and k not in self._reported:
                self._reported.add(k)
                out.append((self.groups[k], p.returncode))
        return out

    def _log(self, first: int) -> Path:
        raise NotImplementedError

    def exit_line(self, group: list[VehicleConfig], code: int) -> str:
        first = group[0].instance
        return (
            f"its {self.what} process (instance {first}) exited with code {code}; "
            f"see {self._log(first)}"
        )

    async def stop(self) -> None:
        for p in self.procs:
            if p.returncode is None:
                p.terminate()
        for p in self.procs:
            try:
                await asyncio.wait_for(p.wait(), 10)
            except TimeoutError:
                p.kill()
                await p.wait()

    def vehicle_figures(self) -> dict[str, dict[str, Any]]:
        return {}


class VehicleSimLauncher(_Processes):
    what = "vehicle-sim"
    simulated = True

    def __init__(
        self,
        m: Mission,
        vehicles: list[VehicleConfig],
        out_dir: Path,
        ports: Ports,
        count: int,
        signing_key: bytes | None,
    ) -> None:
        super().__init__()
        self.m, self.vehicles, self.out_dir, self.ports = m, vehicles, out_dir, ports
        self.count, self.key = max(1, count), signing_key

    def busy(self) -> list[str]:
        # before anything is started: a leftover would answer for the new one
        return busy_simulator_ports(self.vehicles, self.ports)

    async def start(self, say: Callable[[str], None]) -> None:
        self.procs = await spawn_vehicles(
            self.m, self.vehicles, self.out_dir, self.ports, self.count, self.key
        )
        self.groups = group_vehicles(self.vehicles, self.count)

    def _log(self, first: int) -> Path:
        return self.out_dir / "vehicles" / f"instance{first}.log"

    def autopilot(self) -> dict[str, Any]:
        return {"kind": "vehicle-sim"}


class Px4Launcher(_Processes):
    what = "PX4"
    simulated = True

    def __init__(
        self,
        build: Path,
        m: Mission,
        vehicles: list[VehicleConfig],
        out_dir: Path,
        params: tuple[tuple[str, float], ...],
        ulog: bool,
    ) -> None:
        super().__init__()
        self.build, self.m, self.vehicles, self.out_dir = build, m, vehicles, out_dir
        self.params, self.ulog = params, ulog
        self.px4: list[Px4Instance] = []

    def busy(self) -> list[str]:
        return []

    async def start(self, say: Callable[[str], None]) -> None:
        self.procs, self.px4 = await spawn_px4(
            self.build, self.vehicles, self.out_dir, self.params, self.ulog
        )
        self.groups = [[v] for v in sorted(self.vehicles, key=lambda v: v.instance)]
        if self.m.disturbances:
            say("PX4 SIH has no wind or hold input: the mission's disturbances are not applied")

    def _log(self, first: int) -> Path:
        return self.out_dir / "px4" / str(first) / "console.log"

    def autopilot(self) -> dict[str, Any]:
        return {"kind": "px4_sitl_sih", "build": str(self.build)}

    def vehicle_figures(self) -> dict[str, dict[str, Any]]:
        return {
            p.vehicle: {"px4": {"instance": p.instance, "parameters": p.params}} for p in self.px4
        }
