"""gcs generate transition (gcs.mission.transition): CAPT's assignment and straight lines,
their closest approach at equal gamma, and the refusals."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcs.check import check_report
from gcs.mission import load_mission
from gcs.mission.transition import (
    TransitionError,
    TransitionSpec,
    assign,
    closest_on_lines,
    formation,
    read_positions,
    transition_mission,
)
from tests.helpers import gcs_cli


def test_the_assignment_is_the_least_cost_one():
    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 7):
        for _ in range(10):
            c = rng.random((n, n))
            got = assign(c)
            assert sorted(got) == list(range(n))
            best = min(itertools.permutations(range(n)), key=lambda p: c[range(n), p].sum())
            assert c[range(n), got].sum() == pytest.approx(c[range(n), list(best)].sum())


def test_the_closest_approach_of_lines_flown_in_step_is_found_exactly():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(6, 3)) * 4, rng.normal(size=(6, 3)) * 4
    d, i, j, s = closest_on_lines(a, b)
    grid = np.linspace(0.0, 1.0, 20001)[:, None, None]
    p = a[None] + grid * (b - a)[None]  # (S, n, 3)
    dist = np.linalg.norm(p[:, :, None] - p[:, None], axis=3) + np.eye(6) * 1e9
    assert d == pytest.approx(dist.min(), abs=1e-6)
    assert dist[round(s * 20000), i, j] == pytest.approx(d, abs=1e-3)


@pytest.mark.slow  # gcs check of 64 vehicles: about 10 s
def test_a_grid_into_a_circle_keeps_the_spacing_capt_promises_and_checks_clean(tmp_path):
    """CAPT: synchronized straight lines of the least-squares assignment stay at least the
    smaller spacing / sqrt 2 apart; gcs check's closest approach at equal gamma agrees."""
    for n in (16, 64):
        grid, circle = formation("grid", n, 3.0, 2.0), formation("circle", n, 3.0, 3.0)
        for a, b in ((grid, circle), (circle, grid)):
            text, fig = transition_mission(a, b, TransitionSpec(min_separation_m=1.5))
            assert fig["closest_approach_m"] >= 3.0 / np.sqrt(2.0)
            assert fig["peak_speed_mps"] <= 2.0
            path = tmp_path / f"t{n}.toml"
            path.write_text(text)
            r = check_report(load_mission(path))
            assert r["closest_approach"]["distance_m"] == pytest.approx(
                fig["closest_approach_m"], abs=0.01
            )
            assert not r["warnings"], r["warnings"]


def test_positions_that_lines_cannot_keep_apart_are_refused_with_the_pair_and_the_cure():
    a = np.array([[0.0, 0.0, 2.0], [1.2, 0.0, 2.0]])
    b = np.array([[0.0, 5.0, 2.0], [1.2, 5.0, 2.0]])
    too_close = r"V00 and V01 would come within 1\.20 m.*2\.12 m apart"
    with pytest.raises(TransitionError, match=too_close):
        transition_mission(a, b, TransitionSpec(min_separation_m=1.5))
    with pytest.raises(TransitionError, match="needs .* m/s at its peak in 2 s"):
        transition_mission(a, b + [0, 20, 0], TransitionSpec(min_separation_m=1.0, duration_s=2.0))
    with pytest.raises(TransitionError, match="in the air"):
        transition_mission(a * [1, 1, 0], b, TransitionSpec())


def test_position_files_and_their_mistakes(tmp_path):
    assert read_positions("x,y,z\n1,2,3\n4,5,6\n", "p.csv").tolist() == [[1, 2, 3], [4, 5, 6]]
    assert read_positions("positions_m = [[1, 2, 3]]\n", "p.toml").tolist() == [[1, 2, 3]]
    for text, source, what in (
        ("1,2,3\n4,x,6\n", "p.csv", "line 2"),
        ("1,2\n", "p.csv", "three finite numbers"),
        ("points = []\n", "p.toml", "positions_m: is required"),
    ):
        with pytest.raises(TransitionError, match=what):
            read_positions(text, source)
    starts = tmp_path / "s.csv"
    starts.write_text("0,0,2\n1.0,0,2\n")
    r = gcs_cli("generate", "transition", "--from", starts, "--to", starts, "--min-separation-m", 2)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "V00 and V01" in r.stderr
    r = gcs_cli("generate", "transition", "--from", tmp_path / "none.csv", "--to", starts)
    assert r.returncode == 2 and "none.csv" in r.stderr and "Traceback" not in r.stderr
