"""The launchers' part of a lost vehicle's line: which process ended, how, and its log."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gcs.run.launcher import Px4Launcher, VehicleSimLauncher
from gcs.run.ports import Ports
from tests.helpers import mission


class _Ended:
    """An asyncio subprocess that has ended (or not)."""

    def __init__(self, returncode: int | None) -> None:
        self.returncode = returncode


def test_a_process_that_ended_is_told_once_with_its_code_and_its_log(tmp_path: Path) -> None:
    m = mission("square_swap")
    vs = list(m.vehicles)
    sim = VehicleSimLauncher(m, vs, tmp_path, Ports(), count=2, signing_key=None)
    sim.groups = [vs[:2], vs[2:]]
    procs: list[Any] = [_Ended(None), _Ended(-9)]
    sim.procs = procs
    ((group, code),) = sim.exited()
    assert [v.name for v in group] == ["C", "D"] and code == -9
    assert sim.exited() == []  # told once
    line = sim.exit_line(group, code)
    assert line == (
        f"its vehicle-sim process (instance 2) exited with code -9; "
        f"see {tmp_path / 'vehicles' / 'instance2.log'}"
    )
    px4 = Px4Launcher(tmp_path, m, vs, tmp_path, (), False)
    assert px4.exit_line([vs[1]], 1).endswith(f"see {tmp_path / 'px4' / '1' / 'console.log'}")
    assert sim.autopilot() == {"kind": "vehicle-sim"}
    assert px4.autopilot() == {"kind": "px4_sitl_sih", "build": str(tmp_path)}
