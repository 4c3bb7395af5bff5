"""gcs bench run reads what the simulators and the service report about their processes."""

from __future__ import annotations

import json
from pathlib import Path

from gcs.tools.bench_run import _SIM_LINE, RunCase, _figures
from vehicle_sim.host import InstanceConfig, VehicleHost
from vehicle_sim.instance import Ports


def test_simulator_report_line_is_the_one_the_bench_reads(tmp_path: Path):
    host = VehicleHost([InstanceConfig(0, 1, Ports("127.0.0.1", 0, "127.0.0.1", 0))])
    ((cpu, rss),) = _SIM_LINE.findall(host.report())
    assert float(cpu) > 0.0 and float(rss) > 10.0


def test_figures_from_a_summary_and_the_simulator_logs(tmp_path: Path):
    summary = {
        "status": "completed",
        "arrival_spread_s": 0.01,
        "min_separation_m": 2.2,
        "max_position_error_settled_m": 0.05,
        "wall_time_s": 20.0,
        "control": {
            "deadline_misses": 3,
            "steps": 2000,
            "tick_lateness_ms": {"p50": 1.0, "p99": 9.0},
            "latency_ms": {"p50": 4.0, "p99": 12.0},
        },
        "startup": {"first_heartbeat_to_takeoff_s": 3.5},
        "process": {"cpu_s": 4.0, "max_rss_mb": 70.0},
        "vehicles": {"A": {"arrival_time_s": 9.7}, "B": {"arrival_time_s": 9.8}},
        "vehicles_lost": {},
    }
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "vehicles").mkdir()
    for k in (0, 1):
        (tmp_path / "vehicles" / f"instance{k}.log").write_text(
            "physics: ...\nprocess: cpu 5.00 s, max rss 40.0 MB\ninstance 0 (sysid 1): 9\n"
        )
    row = _figures(RunCase("x", Path("m.toml"), 2, 1), tmp_path, 0, False)
    assert row["service_cpu_per_vehicle"] == 4.0 / 20.0 / 2
    assert row["sim_cpu_per_vehicle"] == 10.0 / 20.0 / 2
    assert row["last_arrival_s"] == 9.8 and row["deadline_misses"] == 3


def test_the_batched_physics_benchmark_steps_our_fleet_and_says_when_rotorpy_is_missing():
    from gcs.tools.bench_batch import format_batch, ours

    rate = ours(4, steps=5, repeats=1)
    assert rate > 0.0
    text = format_batch([(4, 4 * rate, None)])
    assert "(rotorpy[batched] not installed)" in text and "ratio =" not in text
    text = format_batch([(4, 4 * rate, 2 * rate)])
    assert text.splitlines()[-2].endswith("2.0x") and text.endswith("more vehicles a second)")


def test_the_cpu_bench_groups_simulators_as_gcs_run_and_fits_the_services_cost():
    from gcs.machine import whole_cores
    from gcs.run.spawn import vehicles_per_process
    from gcs.tools.bench_cpu import CpuRow, _sim_argvs, format_cpu, service_fit

    argvs = _sim_argvs(16)
    per = vehicles_per_process(16, whole_cores())  # inside a CPU quota too
    counts = [int(a[a.index("--count") + 1]) for a in argvs]
    assert sum(counts) == 16 and max(counts) == per
    firsts = [int(a[a.index("--instance") + 1]) for a in argvs]
    assert firsts == list(range(0, 16, per))
    # the service as a + b N, from rows made so: 0.05 + 0.02 N
    rows = [CpuRow(n, 1, 0.01, 0.07, (0.05 + 0.02 * n) / n, "completed") for n in (1, 4, 16)]
    a, b = service_fit(rows)  # type: ignore[misc]
    assert abs(a - 0.05) < 1e-9 and abs(b - 0.02) < 1e-9
    text = format_cpu(rows, (0.02, 300.0), (0.10, 0.101, "completed"))
    assert "| 16 | 1 | 1.0 % | 7.0 % | 2.3 % | completed |" in text
    assert "| PX4 SIH | one per vehicle | 10.0 % | 10.1 %" in text
    assert "| 5.0 % of a core + 2.0 % per vehicle |" in text
    assert "waking at 100 Hz | 2.0 % of a core |" in text


def test_the_cpu_bench_flies_one_vehicle_of_square_swap_alone(tmp_path: Path):
    from gcs.mission import load_mission
    from gcs.tools.bench_cpu import _flight_mission

    assert load_mission(_flight_mission(1, tmp_path)).names == ["A"]
    assert len(load_mission(_flight_mission(16, tmp_path)).names) == 16
