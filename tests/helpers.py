"""Helpers shared by the tests: the shipped configs, flying a mission with gcs sim, running
gcs as a process, and the figures a good flight meets (tests/inprocess.py flies gcs run's
service in-process)."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import fcntl
import hashlib
import json
import os
import pickle
import random
import secrets
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from gcs.flightlog import FlightLog
from gcs.mission import Mission, load_mission
from gcs.run.ports import free_port_args
from gcs.sim import lockstep
from gcs.sim.runner import run_sim, summarize

ROOT = Path(__file__).resolve().parent.parent
REALTIME = pytest.mark.xdist_group("realtime")
"""Tests that fly fleets of real processes in real time (gcs run, vehicle-sim): with
``pytest -n auto --dist loadgroup`` they run one after another on one worker, beside the other
workers' in-process tests, so that two fleets never share the two cores. Two side by side can
fit since vehicle-sim batches its vehicles (two square_swap flights completed with 0 deadline
misses), but not one that runs a simulator per vehicle beside another: in CI the real-time gate
then refused a flight (one vehicle's ODOMETRY at 35 Hz in the hover)."""
REALTIME_B = pytest.mark.xdist_group("realtime-b")
"""Real-process flights light enough to run beside a REALTIME fleet: one simulated vehicle
(vehicle-sim on the wire, MAVSDK), the gate's refusal at t = 0, two vehicles of one simulator
process over a link of their own (tests/e2e/test_fleet_links.py) or on gcs run's own ports
(--repeat of TWO): the simulators and the service run at SCHED_FIFO where allowed,
gcs.realtime, and keep their time beside the CPU-bound workers. Real processes that fly
nothing are NO_FLIGHT, in neither chain."""
NO_FLIGHT = pytest.mark.no_flight
"""Real processes that fly nothing (a refusal at start-up, a bad flag, a signal to an idle
simulator, MAVSDK reading one): in neither real-time chain, where they waited for the heavy
fleets, but on the other workers, and at the end of the run (conftest): a dozen of them
starting their processes at once beside the run's first flights delayed a serial radio's
round trip past the real-time gate's 90 ms (2026-12-25), where it is 5-6 ms alone."""
CONFIGS = ROOT / "configs"
TWO = """
[mission]
name = "two"
duration_s = 5.0
hold_s = 0.5

[[vehicles]]
name = "A"
initial_position_m = [0.0, 0.0, 0.0]
path = { kind = "line", from_m = [0, 0, 1.0], to_m = [3, 0, 1.0] }

[[vehicles]]
name = "B"
initial_position_m = [0.0, 3.0, 0.0]
path = { kind = "line", from_m = [0, 3, 1.0], to_m = [3, 3, 1.0] }
"""
"""Two vehicles 3 m apart on parallel 3 m lines: the shortest mission that flies a fleet."""

TWO_TRUE_STATE = TWO + '\n[vehicle]\nestimator = "truth"\n'
"""TWO with the autopilots reporting their true state, for the tests of links: its arrival
spread then measures the coordination over the link (0.00 s in gcs run, measured twice)
rather than the EKF2-like estimate's few centimetres at the slow end of a 3 m path, which
moves each arrival by a tenth of a second or two (0.02-0.31 s of spread measured with it)."""


TWO_IDEAL = TWO + '\n[vehicle]\nautopilot = "ideal"\nestimator = "truth"\n'
"""TWO on the paper's vehicle (square_swap's: an ideal inner loop, the true state), the cheapest
fleet to fly: for tests of what carries the flights (a sweep's engine, a frame check), not of
the flight."""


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
    """gcs sim's summary; without flight.mcap, which tests/unit/test_foxglove.py checks."""
    return run_sim(m, out, mcap=False).summary


FLOWN_KEPT = 12
"""Flights that fly_batch keeps in memory per test process (a few MB each)."""
FLIGHTS_ENV = "TCPF_TEST_FLIGHTS"
"""A folder (made by tests/conftest.py for one pytest run, removed after it) where fly_batch
shares its flights between the run's processes: the same mission flown by tests on several
xdist workers is flown once, by the first, while the others wait for it without using the
CPU (gcs sim is deterministic: tests/unit/test_foxglove.py)."""
_flown: dict[Mission, tuple[dict[str, Any], FlightLog]] = {}


def _shared(m: Mission) -> Path | None:
    """Where the run's processes share ``m``'s flight (None: they do not)."""
    folder = os.environ.get(FLIGHTS_ENV)
    text = repr(m)
    if not folder or "..." in text:  # (a repr that numpy shortened names no one mission)
        return None
    return Path(folder) / hashlib.sha256(text.encode()).hexdigest()


def fly_batch(ms: list[Mission]) -> list[tuple[dict[str, Any], FlightLog]]:
    """gcs sim's summaries and logs of missions flown side by side in one batch (as gcs sweep
    flies its runs: each run's numbers are bit for bit those of the run alone, and numpy's cost
    per call is shared), without files. A mission this pytest run flew already, in this
    process or another (FLIGHTS_ENV), is not flown again: each caller gets its own copy."""
    new = [m for m in dict.fromkeys(ms) if m not in _flown]
    with contextlib.ExitStack() as held:
        todo = []
        for m in sorted(new, key=repr):  # the locks in one order: no two callers deadlock
            where = _shared(m)
            if where is not None:
                lock = held.enter_context(where.with_suffix(".lock").open("a"))
                fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
                if where.exists():
                    _flown[m] = pickle.loads(where.read_bytes())
                    continue
            todo.append(m)
        todo = [m for m in new if m in todo]  # as the caller ordered them
        if todo:
            for m, r in zip(todo, lockstep.fly(todo), strict=True):
                _flown[m] = (summarize(m, r, 1.0), r.log)
                where = _shared(m)
                if where is not None:
                    part = where.with_suffix(".part")
                    part.write_bytes(pickle.dumps(_flown[m]))
                    part.replace(where)
    got = [copy.deepcopy(_flown[m]) for m in ms]
    while len(_flown) > FLOWN_KEPT:
        del _flown[next(iter(_flown))]  # the oldest
    return got


def fly_log(m: Mission) -> tuple[dict[str, Any], FlightLog]:
    """gcs sim's summary and its log in memory, without files or the exports' process (the
    flight is the one gcs sim flies; tests/sim/test_sim_missions.py checks that log.csv is an
    export of these steps)."""
    return fly_batch([m])[0]


def gcs_cli(*args: Any, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """``python -m gcs ARGS`` as a separate process, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "gcs", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def skip_without_cores(cores: float, work: str) -> None:
    """Skipped, saying why, where this machine (a CPU quota counted, gcs.machine) has fewer
    usable cores than ``work`` needs: several machines' real-time work flown on one."""
    from gcs.machine import usable_cores

    have = usable_cores()
    if have < cores:
        pytest.skip(f"{work} need about {cores:g} cores of one machine; {have:g} usable here")


def port_args(n: int = 8) -> list[str]:
    """gcs run's port options, every port free (tests that run at once never meet)."""
    return free_port_args(n)


def log_tails(folder: Path, chars: int) -> list[str]:
    """The last ``chars`` of each ``*.log`` in ``folder``, each under its name: what the
    processes a test started said, to put beside its failure."""
    return [f"--- {p.name}:\n{p.read_text()[-chars:]}" for p in sorted(folder.glob("*.log"))]


def gcs_run(
    mission: Path, out: Path, *extra: str, timeout: float = 200, logs: Path | None = None
) -> dict[str, Any]:
    """``gcs run`` as a process (quiet): its summary, with its exit code and stderr. Where it
    wrote none, the failure shows its stderr and the ends of the ``*.log`` files in ``logs``
    (the vehicle simulators' of a test that started them itself)."""
    r = gcs_cli("run", str(mission), "--out", str(out), "--quiet", *extra, timeout=timeout)
    if not (out / "summary.json").exists():
        tails = log_tails(logs, 2000) if logs else []
        raise AssertionError("\n".join([r.stderr[-3000:], *tails]))
    s = json.loads((out / "summary.json").read_text())
    s["_rc"], s["_stderr"] = r.returncode, r.stderr
    return s


def start_gcs_run(mission: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    """``gcs run`` in the background (quiet), for tests that act on it while it flies."""
    return subprocess.Popen(
        [sys.executable, "-m", "gcs", "run", str(mission), "--out", str(out), "--quiet", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_log(
    out: Path,
    marker: str = ",coordinated,",
    timeout: float = 90,
    proc: subprocess.Popen[str] | None = None,
) -> None:
    """Until the run's log shows ``marker`` (by default: the coordinated phase has begun); with
    ``proc`` (the gcs run) a run that ended before is reported with what it said."""
    log = out / "log.csv"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and marker in log.read_text()[-20000:]:
            return
        if proc is not None and proc.poll() is not None:
            _, err = proc.communicate()
            raise AssertionError(f"gcs run ended ({proc.returncode}) before {marker!r}: {err}")
        time.sleep(0.2)
    raise AssertionError(f"{marker!r} not in {log} after {timeout} s")


def check_figures(s: dict[str, Any], arrival_spread_s: float = 0.1, mode: str = "run") -> None:
    """A gcs run summary (or gcs monitor's, ``mode``) of a flight that met the paper's
    figures."""
    assert s["status"] == "completed", s
    assert s["mode"] == mode
    assert s["arrival_spread_s"] < arrival_spread_s
    assert s["min_separation_m"] > 0.5
    assert s["gamma_spread_final"] < 1e-3
    for v in s["vehicles"].values():
        assert v["final_position_error_m"] < 0.05
    c = s["control"]
    assert c["commands_sent"] > 1000 and c["latency_ms"]["p50"] is not None
    n = s["network"]
    assert n["gamma_sent"] > 0 and n["gamma_received"] > 0


def mutate(rng: random.Random, valid: list[bytes]) -> bytes:
    """A fuzzing datagram: random bytes, or a valid one with bytes changed, cut, padded or
    repeated."""
    k = rng.random()
    if k < 0.3:
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, 300)))
    d = bytearray(rng.choice(valid))
    if k < 0.6:
        for _ in range(rng.randint(1, 5)):
            d[rng.randrange(len(d))] = rng.randrange(256)
    elif k < 0.75:
        d = d[: rng.randint(0, len(d))]
    elif k < 0.9:
        d = d + bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
    else:
        d = d * rng.randint(2, 4)
    return bytes(d)


def signed(mission: Path, out: Path) -> Path:
    """A copy of the mission in ``out`` naming a new key file beside it (as gcs keygen makes
    one): what gcs run needs to fly off loopback (a fleet file, --host, a router)."""
    key = out / "fleet.key"
    key.write_text(secrets.token_hex(32))
    copy = out / f"signed_{mission.name}"
    copy.write_text(mission.read_text() + f'\n[security]\nsigning_key_file = "{key.name}"\n')
    return copy


def fleet_toml(entries: list[tuple[str, str, int]], autopilot: str = "px4") -> str:
    """A fleet file (gcs run --fleet) of (vehicle, endpoint URL, system id) entries."""
    return "".join(
        f'[[vehicles]]\nname = "{n}"\nendpoint = "{url}"\nsysid = {sysid}\n'
        f'autopilot = "{autopilot}"\n\n'
        for n, url, sysid in entries
    )
