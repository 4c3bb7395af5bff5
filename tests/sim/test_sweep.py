"""gcs sweep and gcs sim --seed/--set: seeded runs, their statistics, and any run reproduced."""

from __future__ import annotations

import json

import pytest

from gcs.cli import main
from gcs.mission import MissionError, load_mission
from gcs.mission.overrides import apply_overrides, parse_key_path, parse_value
from gcs.tools.sweep import Vary, parse_vary, percentiles, run_overrides
from tests.helpers import CONFIGS


def test_key_paths_and_values():
    assert parse_key_path("vehicles[1].initial_position_m[0]") == [
        "vehicles",
        1,
        "initial_position_m",
        0,
    ]
    with pytest.raises(ValueError):
        parse_key_path("a..b")
    assert parse_value("3") == 3 and parse_value("0.25") == 0.25
    assert parse_value("true") is True and parse_value("ekf2") == "ekf2"


def test_overrides_are_validated_like_the_file():
    f = CONFIGS / "square_swap_dropouts.toml"
    m = load_mission(
        f,
        {
            "network.seed": 5,
            "disturbances[0].force_n[0]": 1.5,
            "vehicle.autopilot_tau_s": 0.07,
            "gains.k_x": 7.0,  # a table the file leaves at its defaults is created
        },
    )
    assert m.network.seed == 5 and m.disturbances[0].force_n == (1.5, 0.0, 0.0)
    assert m.vehicles[2].params.autopilot_tau_s == 0.07 and m.gains.k_x == 7.0
    with pytest.raises(MissionError, match=r"vehicles\[9\]: names no value of the file"):
        load_mission(f, {"vehicles[9].name": "Q"})
    with pytest.raises(MissionError, match=r"network.loss_probability: .*\(got 1.5\)"):
        load_mission(f, {"network.loss_probability": 1.5})
    data = {"a": {"b": [1, 2]}}
    assert apply_overrides(data, {"a.b[1]": 5}, "x.toml") == {"a": {"b": [1, 5]}}
    assert data == {"a": {"b": [1, 2]}}  # a copy


def test_runs_draw_their_variations_from_their_seed():
    v = [Vary("network.loss_probability", 0.1, 0.3), Vary("gains.k_x", 5.0, 7.0)]
    a, b = run_overrides(3, v), run_overrides(3, v)
    assert a == b and a["network.seed"] == 3
    assert 0.1 <= a["network.loss_probability"] <= 0.3 and 5.0 <= a["gains.k_x"] <= 7.0
    assert run_overrides(4, v) != a
    assert parse_vary("gains.k_x=5:7") == Vary("gains.k_x", 5.0, 7.0)
    for bad in ("gains.k_x", "gains.k_x=5", "gains.k_x=7:5", "gains.k_x=a:b", "a..b=1:2"):
        with pytest.raises(ValueError):
            parse_vary(bad)


def test_percentiles_leave_out_runs_without_the_figure():
    rows = [
        {"mode": "tcpf", "arrival_spread_s": x, **dict.fromkeys(_other(), 1.0)}
        for x in (0.1, 0.2, None, 0.4)
    ]
    p = percentiles(rows, "tcpf")["arrival_spread_s"]
    assert p["n"] == 3 and p["max"] == 0.4 and p["p50"] == pytest.approx(0.2)


def _other():
    from gcs.tools.sweep import FIGURES

    return [k for k in FIGURES if k != "arrival_spread_s"]


def test_sweep_refuses_bad_arguments_in_one_line(tmp_path, capsys):
    f = str(CONFIGS / "square_swap.toml")
    assert main(["sweep", f, "--runs", "0", "--out", str(tmp_path)]) == 2
    assert "--runs must be at least 1" in capsys.readouterr().err
    assert main(["sweep", f, "--runs", "2", "--vary", "gains.k_x=7:5", "--out", str(tmp_path)]) == 2
    assert "LOW <= HIGH" in capsys.readouterr().err
    # a variation's end that the mission refuses is named before anything flies
    args = ["sweep", f, "--runs", "2", "--vary", "network.loss_probability=0:2"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "network.loss_probability" in capsys.readouterr().err
    assert main(["sim", f, "--set", "gains.k_x", "--out", str(tmp_path / "s")]) == 2
    assert "expected KEY=VALUE" in capsys.readouterr().err


@pytest.mark.slow
def test_a_sweeps_worst_run_is_reproduced_exactly_by_gcs_sim_seed(tmp_path, capsys):
    f = str(CONFIGS / "square_swap_dropouts.toml")
    out = tmp_path / "sweep"
    vary = "disturbances[0].force_n[0]=0:2"
    # one process: the three runs fly side by side in one batch, each reproduced alone below
    args = ["--runs", "3", "--seed", "11", "--vary", vary, "--jobs", "1", "--out", str(out)]
    assert main(["sweep", f, *args]) == 0
    assert "| tcpf | " in capsys.readouterr().out
    report = json.loads((out / "sweep.json").read_text())
    assert (out / "sweep.png").stat().st_size > 10_000
    assert [r["seed"] for r in report["runs"]] == [11, 12, 13]
    assert len({r["vary"]["disturbances[0].force_n[0]"] for r in report["runs"]}) == 3
    worst = max(report["runs"], key=lambda r: r["arrival_spread_s"])
    sets = [f"--set={k}={v!r}" for k, v in worst["vary"].items()]
    assert main(["sim", f, "--seed", str(worst["seed"]), *sets, "--out", str(tmp_path / "s")]) in (
        0,
        1,
    )
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    for k in ("arrival_spread_s", "progress_spread_max_s", "min_separation_m"):
        assert s[k] == worst[k]
    assert s["gamma_spread_final"] == worst["gamma_spread_final"]
    assert report["percentiles"]["tcpf"]["arrival_spread_s"]["max"] == worst["arrival_spread_s"]


def test_a_run_whose_drawn_values_cannot_be_flown_is_recorded_not_fatal():
    from gcs.tools.sweep import fly_run

    row = fly_run(
        (
            str(CONFIGS / "square_swap.toml"),
            {"network.seed": 1, "vehicle.max_thrust_n": 5.0},
            "tcpf",
        )
    )
    assert row["status"] == "invalid" and "max_thrust_n" in row["error"]
    assert row["arrival_spread_s"] is None and row["seed"] == 1


def test_runs_that_differ_in_their_mission_are_not_batched_together():
    from gcs.fleet.plan import build_plan, stack_plans
    from gcs.tools.sweep import batches

    f = str(CONFIGS / "square_swap.toml")
    a = build_plan(load_mission(f))
    b = build_plan(load_mission(f, {"mission.duration_s": 14.0}))
    with pytest.raises(ValueError, match="cannot be flown in one batch"):
        stack_plans([a, b])
    stacked = stack_plans([a, a])
    assert len(stacked.names) == 8 and stacked.params.runs == 2
    jobs = [(f, {"network.seed": s}, "tcpf") for s in range(5)]
    jobs += [(f, {"network.seed": 9, "mission.duration_s": 14.0}, "tcpf")]
    jobs += [(f, {"network.seed": 1}, "clock")]
    jobs += [(f, {"network.seed": 8, "coordination.a": 3.0, "gains.k_x": 7.0}, "tcpf")]
    # seeds 0-4 of one mission and the one with other gains (held per vehicle) in two batches
    # for two processes; the others alone
    assert batches(jobs, 2) == [[0, 1, 2], [3, 4, 7], [5], [6]]
    # at most 64 runs a batch: 130 runs in three
    many = [(f, {"network.seed": s}, "tcpf") for s in range(130)]
    assert [len(b) for b in batches(many, 2)] == [44, 44, 42]


@pytest.mark.slow
def test_the_progress_bar_moves_while_a_batch_flies():
    from gcs.tools.sweep import run_sweep

    seen: list[tuple[int, int]] = []
    report = run_sweep(
        str(CONFIGS / "square_swap.toml"), 2, [], jobs=1, progress=lambda d, n: seen.append((d, n))
    )
    assert [r["status"] for r in report["runs"]] == ["completed", "completed"]
    done = [d for d, _ in seen]
    assert done == sorted(done) and done[-1] == 2 and 1 in done  # before the batch ended
    assert {n for _, n in seen} == {2}


def test_a_batch_holds_at_most_1024_vehicles(tmp_path):
    from gcs.mission.generate import RingSpec, ring_mission
    from gcs.tools.sweep import batches

    ring = tmp_path / "ring32.toml"
    ring.write_text(ring_mission(RingSpec(count=32)))
    jobs = [(str(ring), {"network.seed": s}, "tcpf") for s in range(33)]
    assert [len(b) for b in batches(jobs, 1)] == [17, 16]  # 32 runs of 32 at most
