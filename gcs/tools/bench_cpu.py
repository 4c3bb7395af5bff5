"""``gcs bench cpu``: what the simulators and the ground service cost per vehicle, idle and in
flight, at 1, 4, 16 and 64 vehicles, with PX4 SITL SIH's beside them when it is built.

Figures, not assertions. Every figure is a share of one core, read from /proc (user + system
time) over a stated window, for processes started as ``gcs run`` starts them:

- idle: the vehicle-sim processes of N vehicles, grouped as ``gcs run`` groups them
  (gcs.run.spawn.vehicles_per_process), disarmed on the ground with no ground station, their
  streams going to free ports, over ``IDLE_S`` after ``WARMUP_S``;
- in flight: ``gcs run`` of a generated ring of N (square_swap for 4), its default grouping,
  over the whole run (the service's own ``process`` figures and the simulators' last log line:
  take-off, flight and landing);
- PX4 (with ``TCPF_PX4_SITL`` or ``--px4-dir``): one idle SIH instance over the same window,
  and square_swap flown by ``gcs run --px4``, its px4 processes sampled from /proc;
- the service's cost as a fixed part and a part per vehicle, by least squares over the rows;
- the machine's speed beside them, as these machines differ from week to week: a bare asyncio
  loop waking at 100 Hz (share of a core) and one RK4 physics step of one vehicle (µs);
- why a flight did not complete (the real-time gate refuses what the machine cannot hold).
"""

from __future__ import annotations

import asyncio
import math
import os
import subprocess
import sys
import tempfile
import time
import timeit
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs.machine import whole_cores
from gcs.mission.generate import RingSpec, ring_mission
from gcs.netutil import free_port_block
from gcs.processes import end_processes
from gcs.run.ports import Ports
from gcs.run.px4_sitl import SIH_MODEL
from gcs.run.spawn import vehicle_sim_argv, vehicles_per_process
from gcs.tools.bench_run import RunCase, fly

__all__ = ["CpuRow", "cpu_rows", "format_cpu", "machine_speed"]

SIZES = (1, 4, 16, 64)
WARMUP_S = 5.0
IDLE_S = 15.0
_TICK = os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class CpuRow:
    vehicles: int
    processes: int
    sim_idle: float
    """vehicle-sim, disarmed on the ground: share of a core per vehicle."""
    sim_flight: float | None
    service_flight: float | None
    status: str
    reason: str | None = None
    """Why the flight did not complete (the summary's reason)."""


def _cpu_s(pids: list[int]) -> float:
    """User + system CPU time of the processes, s (0 for one that has gone)."""
    total = 0.0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / _TICK
    return total


def _share(pids: list[int], warmup_s: float, window_s: float) -> float:
    """Share of one core the processes take over a window after a warm-up."""
    time.sleep(warmup_s)
    c0, t0 = _cpu_s(pids), time.monotonic()
    time.sleep(window_s)
    return (_cpu_s(pids) - c0) / (time.monotonic() - t0)


@contextmanager
def _started(argvs: list[list[str]], **kw: object) -> Iterator[list[int]]:
    procs = [
        subprocess.Popen(a, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)  # type: ignore[call-overload]
        for a in argvs
    ]
    try:
        yield [p.pid for p in procs]
    finally:
        end_processes(procs)


def _sim_argvs(n: int) -> list[list[str]]:
    """vehicle-sim processes for n vehicles as gcs run groups them, on free ports, their
    streams (the GCS links' to QGroundControl's port on the same loopback) going nowhere."""
    per = vehicles_per_process(n, whole_cores())
    ports = Ports(free_port_block(n), free_port_block(n), sim_gcs_base=free_port_block(n))
    return [vehicle_sim_argv(first, min(per, n - first), ports) for first in range(0, n, per)]


def machine_speed() -> tuple[float, float]:
    """A bare asyncio loop waking at 100 Hz (share of a core over 5 s) and one RK4 step of one
    vehicle of the physics (best of 5 x 200, µs): the two costs everything here scales with."""

    async def loop(seconds: float) -> None:
        t0 = time.monotonic()
        for k in range(int(seconds * 100)):
            await asyncio.sleep(max(0.0, t0 + (k + 1) * 0.01 - time.monotonic()))

    c0, t0 = time.process_time(), time.monotonic()
    asyncio.run(loop(5.0))
    bare = (time.process_time() - c0) / (time.monotonic() - t0)
    from vehicle_sim.model import QuadParams, QuadrotorFleet  # the simulator's, for its speed

    f = QuadrotorFleet([QuadParams()], np.array([[0.0, 0.0, -2.0]]), np.zeros(1), integrator="rk4")
    f.set_armed(True)
    f.command(0.0, np.zeros((1, 3)), np.array([0.5]))
    step = min(timeit.repeat(lambda: f.step(0.0, 0.002), number=200, repeat=5)) / 200
    return bare, step * 1e6


def _flight_mission(n: int, work: Path) -> Path:
    """square_swap for 4, its vehicle A alone for 1, a generated ring otherwise."""
    square = Path("configs/square_swap.toml")
    if n == 4:
        return square
    path = work / f"fleet{n}.toml"
    if n == 1:
        text = square.read_text(encoding="utf-8")
        path.write_text(text[: text.index('[[vehicles]]\nname = "B"')], encoding="utf-8")
    else:
        path.write_text(ring_mission(RingSpec(count=n, hold_vehicle=None)), encoding="utf-8")
    return path


def cpu_rows(sizes: tuple[int, ...] = SIZES, idle_s: float = IDLE_S) -> list[CpuRow]:
    rows = []
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as work:
        for n in sizes:
            argvs = _sim_argvs(n)
            with _started(argvs) as pids:
                idle = _share(pids, WARMUP_S, idle_s) / n
            m = _flight_mission(n, Path(work))
            per = vehicles_per_process(n, cores)
            r = fly(RunCase(f"{n}", m, n, per, gcs_links=True), Path(work) / f"run{n}")
            rows.append(
                CpuRow(
                    n,
                    len(argvs),
                    idle,
                    r.get("sim_cpu_per_vehicle"),
                    r.get("service_cpu_per_vehicle"),
                    str(r.get("status")),
                    r.get("reason"),
                )
            )
            print(f"  {n} vehicles: done", file=sys.stderr, flush=True)
    return rows


def px4_figures(build: Path, idle_s: float = IDLE_S) -> tuple[float, float | None, str]:
    """One idle PX4 SIH instance, and the px4 processes of square_swap under gcs run --px4:
    shares of a core per instance."""
    px4 = str(build / "bin" / "px4")
    with tempfile.TemporaryDirectory() as work:
        wd = Path(work) / "idle"
        wd.mkdir()
        env = {**os.environ, "PX4_SIM_MODEL": SIH_MODEL, "PX4_PARAM_SDLOG_MODE": "-1"}
        argv = [px4, "-d", "-i", "7", "-w", str(wd), str(build / "etc")]
        with _started([argv], env=env, cwd=str(wd)) as pids:
            idle = _share(pids, 3 * WARMUP_S, idle_s)  # PX4 boots for ~10 s
        out = Path(work) / "flight"
        cmd = [sys.executable, "-m", "gcs", "run", "configs/square_swap.toml", "--quiet"]
        proc = subprocess.Popen(
            [*cmd, "--out", str(out), "--px4", str(build)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        seen: dict[int, tuple[float, float, float, float]] = {}
        while proc.poll() is None:
            for pid in _px4_pids(px4):
                c, now = _cpu_s([pid]), time.monotonic()
                first = seen.get(pid, (c, now, c, now))
                seen[pid] = (first[0], first[1], c, now)
            time.sleep(0.5)
        shares = [(c1 - c0) / (t1 - t0) for c0, t0, c1, t1 in seen.values() if t1 - t0 > 5.0]
        status = "completed" if proc.returncode == 0 else f"exit {proc.returncode}"
        return idle, (float(np.mean(shares)) if shares else None), status


def _px4_pids(px4: str) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                argv0 = (d / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
            except OSError:
                continue
            if argv0 == px4:
                pids.append(int(d.name))
    return pids


def service_fit(rows: list[CpuRow]) -> tuple[float, float] | None:
    """The service in flight as a + b N (shares of a core), least squares over the rows."""
    pts = [(r.vehicles, r.service_flight * r.vehicles) for r in rows if r.service_flight]
    if len(pts) < 2:
        return None
    n, total = np.array(pts, dtype=float).T
    b, a = np.polyfit(n, total, 1)
    return float(a), float(b)


def _pct(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f} %"


def format_cpu(
    rows: list[CpuRow],
    speed: tuple[float, float],
    px4: tuple[float, float | None, str] | None,
) -> str:
    lines = [
        "| vehicles | vehicle-sim processes | vehicle-sim idle, per vehicle | vehicle-sim in "
        "flight, per vehicle | service in flight, per vehicle | flight |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.vehicles} | {r.processes} | {_pct(r.sim_idle)} | {_pct(r.sim_flight)} | "
            f"{_pct(r.service_flight)} | {r.status} |"
        )
    if px4 is not None:
        lines.append(
            f"| PX4 SIH | one per vehicle | {_pct(px4[0])} | {_pct(px4[1])} (square_swap, "
            f"gcs run --px4) | - | {px4[2]} |"
        )
    lines += [
        "",
        "| figure | value |",
        "|---|---|",
        f"| this machine: a bare asyncio loop waking at 100 Hz | {_pct(speed[0])} of a core |",
        f"| this machine: one RK4 physics step of one vehicle | {speed[1]:.0f} us |",
    ]
    fit = service_fit(rows)
    if fit is not None:
        lines.append(
            f"| the service in flight, least squares over the rows (whole runs: take-off, "
            f"flight, landing) | {_pct(fit[0])} of a core + {_pct(fit[1])} per vehicle |"
        )
    for r in rows:
        if r.reason:
            lines.append(f"| {r.vehicles} vehicles: {r.status} | {r.reason} |")
    return "\n".join(lines)
