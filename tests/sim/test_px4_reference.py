"""CI has no PX4, so what PX4 taught us must live in vehicle-sim: the shipped missions flown on
PX4-like vehicles (PX4's rate controller on SIH's moments, the EKF2-like estimate, SIH's drag,
MPC_THR_HOVER 0.5, PX4's land detector) give figures within a factor of two of those PX4 v1.16
SITL (SIH) gave, as kept in ``tests/data/px4_sih_reference.json`` (written by ``gcs autopilots
... --px4 --json``, with the date and command that measured them). PX4's figures differ from one
flight to the next (EKF2's estimate errors): ``px4_runs`` keeps every PX4 flight of a mission,
and a figure of ours is within a factor of two of the range they span.

The flights here are ``gcs sim``'s, the same vehicle model as ``vehicle-sim`` in one process.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gcs.tools.autopilots import figures
from tests.helpers import fly_log, mission, with_vehicle_params

pytestmark = pytest.mark.slow  # flies whole missions (pyproject.toml)

REFERENCE = Path(__file__).parent.parent / "data" / "px4_sih_reference.json"


def within_two(ours: float, px4: list[float]) -> bool:
    """Within a factor of two of the range of PX4's flights."""
    return 0.5 * min(px4) <= ours <= 2.0 * max(px4)


@pytest.mark.parametrize("name", ["square_swap", "square_swap_dropouts"])
def test_vehicle_sim_flies_like_px4_sih_did(tmp_path, name):
    ref_all = json.loads(REFERENCE.read_text(encoding="utf-8"))
    runs: list[dict[str, Any]] = ref_all["px4_runs"][name]
    px4 = {k: [r[k] for r in runs] for k in runs[0] if k != "status"}
    m = with_vehicle_params(mission(name), autopilot="rate_loop", estimator="ekf2")
    f = figures(fly_log(m)[0])
    print(f"\n{name}: vehicle-sim {f}\n{name}: PX4 SIH {px4} ({ref_all['measured']})")
    assert f["status"] == "completed" and all(r["status"] == "completed" for r in runs)
    assert within_two(f["max_position_error_settled_m"], px4["max_position_error_settled_m"])
    assert within_two(f["final_position_error_max_m"], px4["final_position_error_max_m"])
    # gamma_dot's dips below 1 (the estimate's errors read as lag by eq 29)
    dips = [1.0 - g for g in px4["gamma_dot_min_settled"]]
    assert within_two(1.0 - f["gamma_dot_min_settled"], dips)
    assert all(abs(f["coordinated_phase_s"] - c) < 1.5 for c in px4["coordinated_phase_s"])
    assert within_two(f["landing_s"], px4["landing_s"])
