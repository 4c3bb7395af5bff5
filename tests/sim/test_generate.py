"""gcs generate ring: the N-vehicle missions of the large-fleet cases, and what gcs check says
of their consensus (lambda_2, settling time) and schedule."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from gcs.check import check_report
from gcs.cli import main
from gcs.control.analysis import closest_approach, consensus_settling
from gcs.control.coordination import TCParams, laplacian
from gcs.fleet.plan import build_plan
from gcs.mission import load_mission
from gcs.mission.generate import RingSpec, ring_mission
from gcs.network.schedule import LinkSchedule


def ring(tmp_path: Path, **kw) -> Path:
    f = tmp_path / "ring.toml"
    f.write_text(ring_mission(RingSpec(**kw)))
    return f


@pytest.mark.parametrize("count", [4, 16, 64])
def test_ring_missions_keep_their_spacing_at_equal_gamma(tmp_path, count):
    m = load_mission(ring(tmp_path, count=count))
    assert len(m.vehicles) == count and len(m.network.links) == count
    plan = build_plan(m)
    d, i, j, _ = closest_approach(plan.paths)
    # neighbours stand 2.2 m apart along the whole path (the chord), never closer
    assert d == pytest.approx(2.2, abs=0.02) and abs(i - j) in (1, count - 1)
    holds = [x for x in m.disturbances if x.kind == "hold"]
    assert [(h.vehicle, h.start_s, h.end_s) for h in holds] == [(m.vehicles[0].name, 5.6, 7.6)]
    # the hold falls between two dropouts of every link (5.0-5.5 s and 8.0-8.5 s)
    drop = m.network.dropouts[0]
    assert drop.start_s + drop.every_s + 0.5 <= 5.6 and drop.start_s + 2 * drop.every_s >= 7.6


def test_ring_reach_adds_links_and_lambda_2_grows(tmp_path):
    lam = []
    for reach in (1, 2, 3):
        m = load_mission(ring(tmp_path, count=64, reach=reach, dropouts=False))
        assert len(m.network.links) == 64 * reach
        lam.append(
            consensus_settling(
                laplacian(LinkSchedule(m.names, m.network).base), TCParams()
            ).lambda_2
        )
    assert lam[0] == pytest.approx(2 * (1 - math.cos(2 * math.pi / 64)), rel=1e-9)
    assert lam[0] < lam[1] < lam[2]


def test_check_warns_when_the_consensus_is_slower_than_the_mission(tmp_path):
    small = check_report(load_mission(ring(tmp_path, count=16)))
    assert small["consensus"]["settling_s"] < 12.0
    assert not any("consensus settles" in w for w in small["warnings"])
    big = check_report(load_mission(ring(tmp_path, count=64)))
    c = big["consensus"]
    # over the dropouts (every link down 1/6 of the time) lambda_2 is 5/6 of the base graph's
    assert c["lambda_2_mean"] == pytest.approx(c["lambda_2_base"] * 5 / 6, rel=0.02)
    assert c["settling_s"] > 40.0
    assert any(w.startswith("the consensus settles in") for w in big["warnings"])


def test_consensus_settling_is_the_slowest_root_of_the_mode_equations():
    tc = TCParams(a=20.0, b=2.0, d=4.0)
    ring4 = laplacian(np.array([[0, 1, 0, 1], [1, 0, 1, 0], [0, 1, 0, 1], [1, 0, 1, 0]]))
    r = consensus_settling(ring4, tc)
    # lambda = 2: s^2 + 10 s + 40 (complex, Re -5); lambda = 4: s^2 + 18 s + 80 (-8, -10)
    assert r.lambda_2 == pytest.approx(2.0) and r.rate == pytest.approx(5.0)
    assert r.settling_s == pytest.approx(0.8)
    slow = consensus_settling(ring4 * 0.01, tc)  # overdamped: about a lambda / b
    roots = np.roots([1.0, 2.0 + 4.0 * 0.02, 20.0 * 0.02])
    assert slow.rate == pytest.approx(float(np.min(-roots.real)))
    # the delay scaling (a s^2, d s) slows it down
    assert consensus_settling(ring4, tc, scale=0.5).rate < r.rate


def test_cli_generate_writes_a_mission_or_refuses_in_one_line(tmp_path, capsys):
    out = tmp_path / "r.toml"
    assert main(["generate", "ring", "--count", "8", "--reach", "2", "--out", str(out)]) == 0
    assert len(load_mission(out).network.links) == 16
    assert main(["generate", "ring", "--count", "2"]) == 2
    assert "at least 3 vehicles (got 2)" in capsys.readouterr().err
    assert main(["generate", "ring", "--count", "8", "--reach", "4"]) == 2
    assert "reach must be within 1..3" in capsys.readouterr().err
    assert main(["generate", "ring", "--count", "8", "--out", str(tmp_path / "no" / "r.toml")]) == 2
    assert "no such folder" in capsys.readouterr().err


@pytest.mark.slow
def test_a_16_ring_without_a_hold_flies_as_the_small_missions_do(tmp_path):
    """gcs sim of the generated 16-ring with dropouts and loss but nobody held: completed,
    together (measured 0.00 s) and apart (2.20 m); the held case is docs/results.md, "Large sparse
    fleets", where its targets are missed and why."""
    from tests.helpers import fly_log

    s, _ = fly_log(load_mission(ring(tmp_path, count=16, hold_s=0.0)))
    assert s["status"] == "completed" and s["warnings"] == []
    assert s["arrival_spread_s"] < 0.1 and s["min_separation_m"] > 1.5
    assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())


@pytest.mark.slow
def test_the_held_16_ring_keeps_its_separation_with_the_keep_apart_barrier(tmp_path):
    """V00 held 2 s on the 16-ring: its follower V15 brakes behind it (the keep-apart barrier,
    d_s = min_separation_m + 0.1 = 1.6 m by default) and the fleet still arrives together;
    without the barrier V15 follows its consensus-pulled reference to 0.61 m (measured)."""
    from tests.helpers import fly_log

    m = load_mission(ring(tmp_path, count=16))
    assert m.mission.min_separation_m == 1.5 and m.mission.keep_apart_distance_m == 1.6
    s, _ = fly_log(m)
    assert s["min_separation_m"] > 1.5
    # degraded only by the held vehicle's own distance from its path
    assert s["warnings"] and all(w.startswith("vehicle V00 was") for w in s["warnings"])
    assert s["arrival_spread_s"] < 0.2
    assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())
    off = dataclasses.replace(m, mission=dataclasses.replace(m.mission, keep_apart_m=0.0))
    s_off, _ = fly_log(off)
    assert s_off["min_separation_m"] < 1.0
