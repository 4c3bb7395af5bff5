"""``gcs autopilots MISSION ... [--px4 DIR]``: the same missions flown by ``gcs run`` on
``vehicle-sim`` with each inner-loop model and on PX4 v1.16 SITL (SIH), side by side.

vehicle-sim rows fly PX4-like vehicles (EKF2-like estimate errors, SIH's drag, MPC_THR_HOVER
0.5, PX4's land detector) with the mission's autopilot replaced by ``ideal``, ``first_order``
and ``rate_loop`` (PX4's rate controller on SIH's moments); the PX4 row is ``gcs run --px4``.
Every row is a real ``gcs run``: separate vehicle processes, MAVLink over UDP, zenoh. The
README's PX4 table is this command's output; ``--json FILE`` keeps the figures (the CI test
``tests/test_px4_reference.py`` compares vehicle-sim against the PX4 figures kept there).
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import socket
import tempfile
from pathlib import Path
from typing import Any

from gcs.mission import Mission, load_mission
from gcs.run.service import RunOptions, run_mission
from gcs.run.spawn import Ports
from vehicle_sim.netutil import free_port_block

__all__ = ["ROWS", "fly_row", "figures", "format_table"]

ROWS = ("ideal", "first_order", "rate_loop", "px4")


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
    return {
        "status": s["status"],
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
        "landing [s] |"
    )
    lines = [head, "|" + "---|" * 9]
    for mission, rows in results.items():
        for row, f in rows.items():
            label = "PX4 v1.16 SITL (SIH)" if row == "px4" else f"vehicle-sim {row}"
            lines.append(
                f"| {mission} | {label} | {f['status']} | {_f(f['arrival_spread_s'], '.2f')} | "
                f"{_f(f['max_position_error_settled_m'], '.3f')} | "
                f"{_f(f['gamma_dot_min_settled'], '.2f')} | "
                f"{_f(f['final_position_error_max_m'], '.3f')} | "
                f"{_f(f['coordinated_phase_s'], '.1f')} | {_f(f['landing_s'], '.1f')} |"
            )
    return "\n".join(lines)


def run_autopilots(missions: list[Path], px4: Path | None, json_out: Path | None = None) -> str:
    results: dict[str, dict[str, dict[str, Any]]] = {}
    rows = [r for r in ROWS if r != "px4" or px4 is not None]
    with tempfile.TemporaryDirectory() as d:
        for path in missions:
            m = load_mission(path)
            name = m.mission.name
            results[name] = {}
            for row in rows:
                s = fly_row(m, row, Path(d) / name / row, px4)
                results[name][row] = figures(s)
    if json_out is not None:
        json_out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return format_table(results)
