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
"""Tests that fly real processes in real time (gcs run, vehicle-sim, MAVSDK): with
``pytest -n 2 --dist loadgroup`` the tests of one group run one after another on one worker.
There are two groups, so that at most two fleets fly at once: since vehicle-sim batches its
vehicles (0.28 of a core for square_swap's four, the service 0.4), two flights side by side
on 2 cores both completed with 0 deadline misses and tick lateness p99 3 ms (one fleet of
one-vehicle processes at 1.4 cores had left arrival spreads of 0.14 s beside another). This
group holds the flights that stall, freeze, starve or split the service on purpose."""
REALTIME_B = pytest.mark.xdist_group("realtime-b")
"""The other group of real-time flights (see REALTIME): the ones that only fly and watch."""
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
