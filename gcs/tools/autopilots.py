"""``gcs autopilots MISSION ... [--px4 DIR]``: the same missions flown by ``gcs run`` on
``vehicle-sim`` with each inner-loop model and on PX4 v1.16 SITL (SIH), side by side.

vehicle-sim rows fly PX4-like vehicles (EKF2-like estimate errors, SIH's drag, MPC_THR_HOVER
0.5, PX4's land detector) with the mission's autopilot replaced by ``ideal``, ``first_order``
and ``rate_loop`` (PX4's rate controller on SIH's moments); the PX4 row is ``gcs run --px4``.
Every row is a real ``gcs run`` in a process of its own: separate vehicle processes, MAVLink
over UDP, zenoh; the table shows how late the service's ticks were (p99), the machine's
load as the flight saw it: past ~60 ms of lateness the PX4-like rate loop loses the attitude
(docs/results.md, "Flying PX4"). The
docs/results.md's PX4 table is this command's output; ``--json FILE`` keeps the figures (the CI test
``tests/sim/test_px4_reference.py`` compares vehicle-sim against the PX4 figures kept there).
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import multiprocessing
import socket
import tempfile
from pathlib import Path
from typing import Any

from gcs.mission import Mission, load_mission
from gcs.netutil import free_port_block
from gcs.run.ports import Ports
from gcs.run.service import RunOptions, run_mission
from gcs.vehicle_spec import AUTOPILOTS

__all__ = ["ROWS", "fly_row", "figures", "format_table"]

ROWS = (*AUTOPILOTS, "px4")


def _px4_like(m: Mission, autopilot: str) -> Mission:
    vs = tuple(
        dataclasses.replace(
            v,
            params=dataclasses.replace(
                v.params,
                autopilot=autopilot,  # type: ignore[arg-type]
                estimator="ekf2",
            ),
        )
        for v in m.vehicles
    )
    return dataclasses.replace(m, vehicles=vs)


def _row_main(mission_path: str, row: str, out: str, px4: str | None) -> None:
    """A row in a process of its own: a fresh ground service (no zenoh runtime, threads or
    sockets left over from the row before), as a user's ``gcs run`` would be."""
    s = fly_row(load_mission(mission_path), row, Path(out), Path(px4) if px4 else None)
    (Path(out) / "row.json").write_text(json.dumps(figures(s)), encoding="utf-8")


def fly_row_in_process(mission_path: Path, row: str, out: Path, px4: Path | None) -> dict[str, Any]:
    """:func:`fly_row` in a separate (spawned) process; the row's figures."""
    ctx = multiprocessing.get_context("spawn")
    p = ctx.Process(target=_row_main, args=(str(mission_path), row, str(out), str(px4 or "")))
    p.start()
    p.join()
    done = out / "row.json"
    if not done.exists():
        raise RuntimeError(f"{mission_path}: the {row} row did not finish (exit {p.exitcode})")
    return dict(json.loads(done.read_text(encoding="utf-8")))


def fly_row(m: Mission, row: str, out: Path, px4: Path | None) -> dict[str, Any]:
    """One ``gcs run`` of the mission for one row; its summary."""
    n = max(v.instance for v in m.vehicles) + 1
    if row == "px4":
        assert px4 is not None
        opt = RunOptions(out_dir=out, px4_dir=px4, count=1)
        mission = m
    else:
        ports = Ports(free_port_block(n), free_port_block(n), sim_gcs_base=0)
        opt = RunOptions(
            out_dir=out,
            ports=ports,
            count=n,
            zenoh_base_port=free_port_block(n, socket.SOCK_STREAM),
        )
        mission = _px4_like(m, row)
    return asyncio.run(run_mission(mission, opt))


def figures(s: dict[str, Any]) -> dict[str, Any]:
    """The figures the table shows, from one summary."""
    vs = list(s["vehicles"].values())
    finals = [v["final_position_error_m"] for v in vs]
    landed = [v.get("landed_after_s") for v in vs]
    late = (s.get("control") or {}).get("tick_lateness_ms") or {}
    return {
        "status": s["status"],
        "tick_lateness_p99_ms": late.get("p99"),
        "arrival_spread_s": s.get("arrival_spread_s"),
        "max_position_error_settled_m": s.get("max_position_error_settled_m"),
        "gamma_dot_min_settled": s.get("gamma_dot_min_settled"),
        "final_position_error_max_m": None if None in finals else max(finals),
        "coordinated_phase_s": s.get("coordinated_phase_s"),
        "landing_s": None if None in landed else max(landed),
    }


def _f(x: Any, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def format_table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    head = (
        "| mission | autopilot | status | arrival spread [s] | max e_x from t = 3 s [m] | "
        "min gamma_dot from t = 3 s | max final error [m] | coordinated phase [s] | "
        "landing [s] | tick lateness p99 [ms] |"
    )
    lines = [head, "|" + "---|" * 10]
    for mission, rows in results.items():
        for row, f in rows.items():
            label = "PX4 v1.16 SITL (SIH)" if row == "px4" else f"vehicle-sim {row}"
            lines.append(
                f"| {mission} | {label} | {f['status']} | {_f(f['arrival_spread_s'], '.2f')} | "
                f"{_f(f['max_position_error_settled_m'], '.3f')} | "
                f"{_f(f['gamma_dot_min_settled'], '.2f')} | "
                f"{_f(f['final_position_error_max_m'], '.3f')} | "
                f"{_f(f['coordinated_phase_s'], '.1f')} | {_f(f['landing_s'], '.1f')} | "
                f"{_f(f.get('tick_lateness_p99_ms'), '.0f')} |"
            )
    return "\n".join(lines)


def run_autopilots(
    missions: list[Path], px4: Path | None, json_out: Path | None = None, out: Path | None = None
) -> str:
    """Every row of every mission; the runs' folders go to ``out`` (kept) or a temporary one."""
    results: dict[str, dict[str, dict[str, Any]]] = {}
    rows = [r for r in ROWS if r != "px4" or px4 is not None]
    with tempfile.TemporaryDirectory() as d:
        base = out if out is not None else Path(d)
        for path in missions:
            name = load_mission(path).mission.name
            results[name] = {}
            for row in rows:
                results[name][row] = fly_row_in_process(path, row, base / name / row, px4)
    if json_out is not None:
        json_out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return format_table(results)
