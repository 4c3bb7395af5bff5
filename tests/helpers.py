"""Helpers shared by the tests: the shipped configs and flying a mission in process."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from gcs.mission import Mission, load_mission
from gcs.sim.runner import run_sim

ROOT = Path(__file__).resolve().parent.parent
REALTIME = pytest.mark.xdist_group("realtime")
"""Tests that fly fleets of real processes in real time (gcs run, vehicle-sim): with
``pytest -n 2 --dist loadgroup`` they run one after another on one worker, beside the other
worker's in-process tests, so that two fleets never share the two cores. Two side by side can
fit since vehicle-sim batches its vehicles (two square_swap flights completed with 0 deadline
misses), but not one that runs a simulator per vehicle beside another: in CI the real-time gate
then refused a flight (one vehicle's ODOMETRY at 35 Hz in the hover)."""
REALTIME_B = pytest.mark.xdist_group("realtime-b")
"""Real-process tests light enough to run beside a REALTIME fleet: one simulated vehicle
(vehicle-sim on the wire, MAVSDK), a refusal before anything flies, the gate's refusal at
t = 0."""
CONFIGS = ROOT / "configs"


def mission(name: str) -> Mission:
    return load_mission(CONFIGS / f"{name}.toml")


def with_coordination(m: Mission, **kw: Any) -> Mission:
    return dataclasses.replace(m, coordination=dataclasses.replace(m.coordination, **kw))


def with_gains(m: Mission, **kw: Any) -> Mission:
    return dataclasses.replace(m, gains=dataclasses.replace(m.gains, **kw))


def with_vehicle_params(m: Mission, **kw: Any) -> Mission:
    vs = tuple(
        dataclasses.replace(v, params=dataclasses.replace(v.params, **kw)) for v in m.vehicles
    )
    return dataclasses.replace(m, vehicles=vs)


def fly(m: Mission, out: Path) -> dict[str, Any]:
    """gcs sim's summary; without flight.mcap, which tests/test_foxglove.py checks."""
    return run_sim(m, out, mcap=False).summary


def gcs_cli(*args: Any, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """``python -m gcs ARGS`` as a separate process, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "gcs", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
