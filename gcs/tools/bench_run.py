"""``gcs bench run``: ``gcs run``'s figures as the fleet grows and the machine gets busy.

Figures, not assertions (these machines are shared and noisy). Every row is a real ``gcs run``
process flying spawned ``vehicle-sim`` processes over loopback, as a user runs it:

- fleets of N = 4, 16, 32, 64 on generated ring missions (``gcs generate ring``, no hold), two
  simulator processes each (``--count N/2``);
- ``configs/square_swap.toml`` on a quiet machine, beside K busy processes of the same
  priority (K = 2, 4: each a Python loop that never sleeps), and with the ground service frozen
  once (SIGSTOP, then SIGCONT 100, 300 or 500 ms later, 3 s into the coordinated phase);
- the largest ring and square_swap beside 4 busy processes again with ``--no-realtime``
  (the control loop at normal priority, gcs.realtime).

Per row: the summary's status, arrival spread, min separation, coordinated-phase max ||e_x||,
last arrival, deadline misses, tick lateness and command latency p50/p99, the take-off after the
first heartbeat, CPU per vehicle of the service and of the simulators (share of one core over
the run's wall time) and the service's peak memory. The service reports its own CPU time and
memory in ``summary.json`` (``process``), the simulators on the last line of their logs.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.mission.generate import RingSpec, ring_mission
from gcs.run.ports import free_port_args
from gcs.summary import format_figure as fig

__all__ = ["RunCase", "run_cases", "default_cases"]

FREEZE_AFTER_S = 3.0
"""A frozen row stops the service this long after the coordinated phase began."""
_SIM_LINE = re.compile(r"^process: cpu ([0-9.]+) s, max rss ([0-9.]+) MB$", re.MULTILINE)


@dataclass(frozen=True)
class RunCase:
    label: str
    mission: Path
    vehicles: int
    count: int
    """Vehicles per vehicle-sim process."""
    busy: int = 0
    freeze_ms: float = 0.0
    realtime: bool = True
    """False: gcs run --no-realtime."""
    mcap: bool = True
    """False: gcs run --no-mcap (what writing flight.mcap costs the loop)."""
    gcs_links: bool = False
    """The simulators' GCS links too (gcs run's default, and PX4 SITL's), on free ports."""


def default_cases(work: Path, sizes: tuple[int, ...], quick: bool) -> list[RunCase]:
    cases = []
    for n in sizes:
        path = work / f"ring{n}.toml"
        path.write_text(ring_mission(RingSpec(count=n, hold_vehicle=None)), encoding="utf-8")
        cases.append(RunCase(f"ring {n}", path, n, max(1, math.ceil(n / 2))))
    if not quick:
        n = max(sizes)
        cases.append(
            RunCase(
                f"ring {n}, --no-realtime",
                work / f"ring{n}.toml",
                n,
                math.ceil(n / 2),
                realtime=False,
            )
        )
        cases.append(
            RunCase(f"ring {n}, --no-mcap", work / f"ring{n}.toml", n, math.ceil(n / 2), mcap=False)
        )
    sq = Path("configs/square_swap.toml")
    cases.append(RunCase("square_swap quiet", sq, 4, 1))
    for k in (2,) if quick else (2, 4):
        cases.append(RunCase(f"square_swap, {k} busy", sq, 4, 1, busy=k))
    if not quick:
        cases.append(
            RunCase("square_swap, 4 busy, --no-realtime", sq, 4, 1, busy=4, realtime=False)
        )
    for ms in (300,) if quick else (100, 300, 500):
        cases.append(RunCase(f"square_swap, frozen {ms} ms", sq, 4, 1, freeze_ms=ms))
    return cases


def _wait_for_coordinated(out: Path, proc: subprocess.Popen[bytes], timeout: float) -> bool:
    log, end = out / "log.csv", time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if log.exists() and ",coordinated," in log.read_text()[-20000:]:
            return True
        time.sleep(0.1)
    return False


def fly(case: RunCase, out: Path) -> dict[str, Any]:
    """One row: fly the case, return its figures."""
    cmd = [
        sys.executable,
        "-m",
        "gcs",
        "run",
        str(case.mission),
        "--out",
        str(out),
        "--quiet",
        "--count",
        str(case.count),
        *free_port_args(case.vehicles, gcs_links=case.gcs_links),
        *([] if case.realtime else ["--no-realtime"]),
        *([] if case.mcap else ["--no-mcap"]),
    ]
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(case.busy)]
    out.mkdir(parents=True, exist_ok=True)
    try:
        with open(out / "gcs-run.log", "wb") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
            try:
                froze = False
                if case.freeze_ms > 0 and _wait_for_coordinated(out, proc, 120.0):
                    time.sleep(FREEZE_AFTER_S)
                    os.kill(proc.pid, signal.SIGSTOP)
                    time.sleep(case.freeze_ms / 1000.0)
                    os.kill(proc.pid, signal.SIGCONT)
                    froze = True
                proc.wait(timeout=900)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    finally:
        for b in busy:
            b.kill()
            b.wait()
    return _figures(case, out, proc.returncode, froze)


def _figures(case: RunCase, out: Path, code: int, froze: bool) -> dict[str, Any]:
    row: dict[str, Any] = {"case": case.label, "vehicles": case.vehicles, "exit_code": code}
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        tail = (out / "gcs-run.log").read_text(errors="replace").strip().splitlines()[-1:]
        row["status"] = f"no summary ({tail[0] if tail else 'no output'})"
        return row
    c = s["control"]
    wall = s.get("wall_time_s") or math.nan
    sims = [
        (float(a), float(b))
        for log in (out / "vehicles").glob("instance*.log")
        for a, b in _SIM_LINE.findall(log.read_text(errors="replace"))
    ]
    arrivals = [v.get("arrival_time_s") for v in s.get("vehicles", {}).values()]
    known = [a for a in arrivals if a is not None]
    row.update(
        status=s["status"],
        froze=froze if case.freeze_ms else None,
        arrival_spread_s=s.get("arrival_spread_s"),
        min_separation_m=s.get("min_separation_m"),
        max_path_error_m=s.get("max_position_error_settled_m"),
        last_arrival_s=max(known) if len(known) == len(arrivals) and known else None,
        deadline_misses=c["deadline_misses"],
        steps=c["steps"],
        lateness_ms=(c["tick_lateness_ms"]["p50"], c["tick_lateness_ms"]["p99"]),
        latency_ms=(c["latency_ms"]["p50"], c["latency_ms"]["p99"]),
        takeoff_after_heartbeat_s=s.get("startup", {}).get("first_heartbeat_to_takeoff_s"),
        service_cpu_per_vehicle=s["process"]["cpu_s"] / wall / case.vehicles,
        sim_cpu_per_vehicle=sum(a for a, _ in sims) / wall / case.vehicles if sims else None,
        service_rss_mb=s["process"]["max_rss_mb"],
        lost=len(s.get("vehicles_lost", {})),
        reason=s.get("reason"),
    )
    return row


def run_cases(cases: list[RunCase], keep: Path | None = None) -> list[dict[str, Any]]:
    rows = []
    print(HEADER, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        base = keep if keep is not None else Path(tmp)
        for k, case in enumerate(cases):
            rows.append(fly(case, base / f"{k:02d}"))
            print_row(rows[-1])
    return rows


HEADER = (
    f"{'case':<36} {'status':<10} {'spread':>6} {'min sep':>7} {'max ex':>6} {'last':>6} "
    f"{'misses':>11} {'late p50/p99':>13} {'lat p50/p99':>12} {'t/o':>5} "
    f"{'svc cpu/v':>9} {'sim cpu/v':>9} {'svc MB':>6}"
)


def _pct(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f} %"


def print_row(r: dict[str, Any]) -> None:
    if "deadline_misses" not in r:
        print(f"{r['case']:<36} {r['status']}", flush=True)
        return
    late, lat = r["lateness_ms"], r["latency_ms"]
    misses = f"{r['deadline_misses']}/{r['steps']}"
    print(
        f"{r['case']:<36} {r['status']:<10} {fig(r['arrival_spread_s'], '.2f'):>6} "
        f"{fig(r['min_separation_m'], '.2f'):>7} {fig(r['max_path_error_m'], '.2f'):>6} "
        f"{fig(r['last_arrival_s'], '.2f'):>6} {misses:>11} "
        f"{fig(late[0], '.1f') + '/' + fig(late[1], '.0f'):>13} "
        f"{fig(lat[0], '.1f') + '/' + fig(lat[1], '.0f'):>12} "
        f"{fig(r['takeoff_after_heartbeat_s'], '.1f'):>5} {_pct(r['service_cpu_per_vehicle']):>9} "
        f"{_pct(r['sim_cpu_per_vehicle']):>9} {fig(r['service_rss_mb'], '.0f'):>6}",
        flush=True,
    )
