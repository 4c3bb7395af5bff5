"""The layers, by what a fresh interpreter loads. What the two sides share is a bottom layer
of gcs: the protocol (gcs.mavlink), the vehicle's facts (gcs.vehicle_spec), vehicle-sim's
config file (gcs.vehicle_file) and the scheduling priority both ask for (gcs.realtime). The
ground service flies PX4 without loading anything of vehicle_sim, and vehicle-sim loads
nothing else of gcs. At the top, gcs.tools is loaded by nothing that flies."""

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


def test_vehicle_sim_takes_only_the_bottom_layer_from_gcs():
    mods = _loaded("import vehicle_sim.cli, vehicle_sim.host")
    gcs = [m for m in mods if m == "gcs" or m.startswith("gcs.")]
    allowed = ("gcs", "gcs.mavlink", "gcs.vehicle_spec", "gcs.vehicle_file", "gcs.realtime")
    assert gcs and all(m in allowed or m.startswith("gcs.mavlink.") for m in gcs), gcs


def test_the_bottom_layer_imports_nothing_above_it():
    mods = _loaded("import gcs.vehicle_spec, gcs.vehicle_file, gcs.realtime, gcs.mavlink.codec")
    above = [
        m
        for m in mods
        if (
            m.startswith("gcs.")
            and m.split(".")[1] not in ("mavlink", "vehicle_spec", "vehicle_file", "realtime")
        )
        or m.startswith("vehicle_sim")
    ]
    assert above == []


def test_the_flights_load_none_of_the_tools_built_on_them():
    """gcs.tools (bench, sweep, results, plot, ...) sits above everything that flies: the CLI,
    gcs run's service, gcs sim, gcs monitor and gcs check load none of it."""
    mods = _loaded(
        "import gcs.cli, gcs.run.service, gcs.sim.runner, gcs.monitor.service, gcs.check"
    )
    assert [m for m in mods if m.startswith("gcs.tools")] == []
