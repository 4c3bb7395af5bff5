"""``gcs run --px4``: the shipped missions flown by real PX4 v1.16 SITL (SIH quadrotors), the
autopilot our users fly. Skipped, saying why, unless ``TCPF_PX4_SITL`` names a PX4 SITL build
folder (``bin/px4``, ``etc/``); CI has none.

What PX4 bounds (docs/results.md, "Flying PX4"): every position the ground service sees is EKF2's
estimate, whose errors (4-7 cm per axis, wandering over ~1 s; SIH's GNSS says it is good to
0.9 m where its noise is 0.2 m, and EKF2 weighs it by what it says) the law cannot tell from
motion. Near its end a path moves 1 cm in its last second (the septic timing law), so a few
cm of error shift the instant a vehicle comes within arrival_radius_m (0.15 m) of its end by
tenths of a second: the arrival spread on PX4 SIH was 0.07-0.43 s over five flights, however
closely the gamma agree (1e-3 s), and the final errors, one sample of that error at the end of
the hold, 0.05-0.13 m. The test asserts the issue's targets where PX4's estimate leaves them
reachable (gamma_dot >= 0.8 from t = 3 s, max |e_x| < 0.2 m, landed within 10 s), and the
measured floors with a margin for the rest, and prints the figures.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import CONFIGS, REALTIME, gcs_cli

PX4 = os.environ.get("TCPF_PX4_SITL", "")
pytestmark = [
    pytest.mark.skipif(
        not (PX4 and (Path(PX4) / "bin" / "px4").is_file()),
        reason="TCPF_PX4_SITL does not name a PX4 SITL build folder (bin/px4, etc/)",
    ),
    pytest.mark.timeout(400),
    pytest.mark.slow,
    REALTIME,  # PX4's fixed ports (14540+i, 14580+i, 14550): one PX4 test at a time
]


def fly_px4(mission: Path, out: Path) -> dict[str, Any]:
    r = gcs_cli("run", mission, "--px4", PX4, "--out", out, "--quiet", timeout=360)
    assert (out / "summary.json").exists(), r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    s["_rc"], s["_stderr"] = r.returncode, r.stderr
    return s


@pytest.mark.parametrize("name", ["square_swap", "square_swap_dropouts"])
def test_px4_sih_flies_the_mission_without_crawling_and_lands(tmp_path, name):
    s = fly_px4(CONFIGS / f"{name}.toml", tmp_path / name)
    print(
        f"\n{name} on PX4 SIH: arrival spread {s['arrival_spread_s']:.2f} s, max |e_x| from "
        f"t = 3 s {s['max_position_error_settled_m']:.3f} m, min gamma_dot "
        f"{s['gamma_dot_min_settled']:.2f}, coordinated {s['coordinated_phase_s']:.1f} s, "
        f"landing {s['landing_s']:.1f} s, final errors "
        + ", ".join(f"{v['final_position_error_m']:.3f}" for v in s["vehicles"].values())
    )
    t = s["truth"]  # SIH's own truth (HIL_STATE_QUATERNION), beside EKF2's estimate
    print(
        f"against SIH's truth: passage spread {t['passage_spread_s']:.2f} s (estimate "
        f"{s['passage_spread_s']:.2f}), max |x - x_d| from t = 3 s "
        f"{t['max_position_error_settled_m']:.3f} m, min separation {t['min_separation_m']:.2f} m, "
        "final errors "
        + ", ".join(f"{v['final_position_error_m']:.3f}" for v in t["vehicles"].values())
    )
    assert s["_rc"] == 0, (s["status"], s["warnings"], s["_stderr"][-2000:])
    assert s["status"] == "completed"
    assert s["autopilot"]["kind"] == "px4_sitl_sih"
    # no crawl: the fleet keeps its nominal pace (it waited 30 s for 12 before the fixes)
    assert s["gamma_dot_min_settled"] >= 0.8
    assert s["coordinated_phase_s"] < s["sim_time_s"]
    assert abs(s["coordinated_phase_s"] - 12.0) < 1.5
    assert s["gamma_spread_final"] < 5e-3
    # measured 0.11-0.15 m (0.13-0.23 m with the velocity blended over 0.5 s)
    assert s["max_position_error_settled_m"] < 0.2
    for v in s["vehicles"].values():
        # one sample of the estimate-frame error at the end of the hold: 0.05-0.13 m measured
        assert v["final_position_error_m"] < 0.15
        # PX4's land detector recognised the touchdown, well within 10 s of the hold's end
        assert v["landed_after_s"] is not None and v["landed_after_s"] < 10.0
        # SIH's thrust is linear: hover at 9.80665 / 20 = 0.490, where MPC_THR_HOVER says 0.5
        assert 0.46 < v["hover_throttle_estimate"] < 0.50
    assert all(s["landed_at_exit"].values())
    # EKF2's floor (module docstring): 0.07-0.43 s measured
    assert s["arrival_spread_s"] is not None and s["arrival_spread_s"] < 1.0
    # in truth the vehicles fly where the mission puts them, to EKF2's errors: the frames
    # aligned before EKF2 settled flew B 0.9 m low (measured since: 0.27 m at most, passages
    # within 0.24 s)
    assert t["max_position_error_settled_m"] < 0.5
    assert t["min_separation_m"] > 1.5
    assert t["passage_spread_s"] < 0.5


def test_fleet_discover_finds_px4_sitl_and_gcs_run_flies_the_fleet_file_it_wrote(tmp_path):
    """Two PX4 SITL SIH instances, as gcs run --px4 starts them, whose GCS links send to the
    ground's 14550 (PX4's own default, as on WiFi): gcs fleet discover lists them as PX4
    v1.16.0, and gcs run --fleet flies the two-vehicle mission over that one udpin port,
    asking the GCS links for ODOMETRY at the control rate (they do not stream it by
    themselves)."""
    import asyncio

    from gcs.mission import load_mission
    from gcs.run.launcher import Px4Launcher
    from tests.helpers import TWO

    mission_file = tmp_path / "two.toml"
    mission_file.write_text(TWO)
    m = load_mission(mission_file)
    fleet = tmp_path / "fleet.toml"
    url = "udpin://127.0.0.1:14550"

    async def discover_and_fly() -> tuple[Any, dict[str, Any]]:
        launcher = Px4Launcher(Path(PX4), m, list(m.vehicles), tmp_path / "sitl", (), False)
        await launcher.start(print)
        try:
            args = ("--listen", url, "--seconds", "8", "--mission", mission_file, "--out", fleet)
            found = await asyncio.to_thread(gcs_cli, "fleet", "discover", *args)
            s = await asyncio.to_thread(fly_px4_fleet, mission_file, fleet, tmp_path / "run")
        finally:
            await launcher.stop()
        return found, s

    found, s = asyncio.run(discover_and_fly())
    assert found.returncode == 0, found.stderr
    rows = [ln for ln in found.stdout.splitlines() if ln.startswith(("| 1 ", "| 2 "))]
    assert len(rows) == 2 and all("| px4 | 1.16.0 |" in ln for ln in rows), found.stdout
    assert f"wrote {fleet}: A, B" in found.stdout
    print(
        f"\ndiscovered:\n{found.stdout}\nflown: {s['status']}, arrival spread "
        f"{s['arrival_spread_s']}, max |e_x| {s['max_position_error_settled_m']}"
    )
    assert s["_rc"] == 0, (s["status"], s["warnings"], s["_stderr"][-2000:])
    assert s["arrival_spread_s"] < 1.0 and s["min_separation_m"] > 2.0
    (link,) = s["mavlink_links"]
    assert link["endpoint"] == url and link["vehicles"] == ["A", "B"]


def fly_px4_fleet(mission: Path, fleet: Path, out: Path) -> dict[str, Any]:
    r = gcs_cli(
        "run", mission, "--fleet", fleet, "--align-origins", "--out", out, "--quiet", timeout=300
    )
    assert (out / "summary.json").exists(), r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    s["_rc"], s["_stderr"] = r.returncode, r.stderr
    return s
