"""CI has no PX4, so what PX4 taught us must live in vehicle-sim: the shipped missions flown on
PX4-like vehicles (PX4's rate controller on SIH's moments, the EKF2-like estimate, SIH's drag,
MPC_THR_HOVER 0.5, PX4's land detector) give figures within a factor of two of those PX4 v1.16
SITL (SIH) gave, as kept in ``tests/data/px4_sih_reference.json`` (written by ``gcs autopilots
... --px4 --json``, with the date and command that measured them).

The flights here are ``gcs sim``'s, the same vehicle model as ``vehicle-sim`` in one process.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gcs.autopilots import figures
from tests.helpers import fly, mission, with_vehicle_params

pytestmark = pytest.mark.slow  # flies whole missions (pyproject.toml)

REFERENCE = Path(__file__).parent / "data" / "px4_sih_reference.json"


def within_two(ours: float, px4: float) -> bool:
    return 0.5 * px4 <= ours <= 2.0 * px4


@pytest.mark.parametrize("name", ["square_swap", "square_swap_dropouts"])
def test_vehicle_sim_flies_like_px4_sih_did(tmp_path, name):
    ref_all = json.loads(REFERENCE.read_text(encoding="utf-8"))
    px4: dict[str, Any] = ref_all["missions"][name]["px4"]
    m = with_vehicle_params(mission(name), autopilot="rate_loop", estimator="ekf2")
    f = figures(fly(m, tmp_path))
    print(f"\n{name}: vehicle-sim {f}\n{name}: PX4 SIH {px4} ({ref_all['measured']})")
    assert f["status"] == px4["status"] == "completed"
    assert within_two(f["max_position_error_settled_m"], px4["max_position_error_settled_m"])
    assert within_two(f["final_position_error_max_m"], px4["final_position_error_max_m"])
    # gamma_dot's dips below 1 (the estimate's errors read as lag by eq 29)
    assert within_two(1.0 - f["gamma_dot_min_settled"], 1.0 - px4["gamma_dot_min_settled"])
    assert abs(f["coordinated_phase_s"] - px4["coordinated_phase_s"]) < 1.5
    assert within_two(f["landing_s"], px4["landing_s"])
