"""One MAVLink module for both sides (gcs.mavlink): the ground service flies PX4 without
loading anything of vehicle_sim, and vehicle-sim speaks through gcs.mavlink alone."""

from __future__ import annotations

import subprocess
import sys


def _loaded(code: str) -> list[str]:
    """The modules a fresh interpreter has loaded after ``code``."""
    r = subprocess.run(
        [sys.executable, "-c", code + "\nimport sys; print('\\n'.join(sorted(sys.modules)))"],
        capture_output=True,
        text=True,
        check=True,
    )
    return r.stdout.split()


def test_flying_px4_loads_nothing_of_vehicle_sim():
    mods = _loaded("import gcs.cli, gcs.run.service, gcs.run.px4_sitl, gcs.run.link")
    assert [m for m in mods if m.startswith("vehicle_sim")] == []


def test_vehicle_sim_takes_only_the_protocol_from_gcs():
    mods = _loaded("import vehicle_sim.cli, vehicle_sim.host")
    gcs = [m for m in mods if m == "gcs" or m.startswith("gcs.")]
    allowed = ("gcs", "gcs.mavlink")
    assert gcs and all(m in allowed or m.startswith("gcs.mavlink.") for m in gcs), gcs
