"""flight.mcap and the live view, read back by readers we did not write (tests/foxglove_reading).

The fast tests record steps of gcs run's tick in-process; the slow one flies gcs sim and checks
the file against the run's log.csv. gcs run's file and its live view: tests/e2e/test_gcs_run.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gcs.cli import main
from gcs.fleet.plan import build_plan
from gcs.fleet.tick import FleetTick, TickIn, standing_odometry
from gcs.flightlog import StepRecord, step_frame
from gcs.mission import load_mission
from gcs.sim.runner import run_sim
from gcs.viewer.layout import panel_ids, plot_paths
from gcs.viewer.recorder import LAYOUT_NAME, MCAP_NAME, MISSION_EVERY_S, FoxgloveRecorder
from gcs.viewer.series import SCALARS, SCHEMA_NAME
from tests.foxglove_reading import log_rows, read_mcap
from tests.helpers import CONFIGS, ROOT

SCENE = {
    "/tf": ("foxglove.FrameTransforms", "protobuf"),
    "/mission": ("foxglove.SceneUpdate", "protobuf"),
    "/references": ("foxglove.SceneUpdate", "protobuf"),
    "/links": ("foxglove.SceneUpdate", "protobuf"),
}


def mission_messages(times: list[float]) -> int:
    """/mission: at the first step and then once MISSION_EVERY_S of mission time has passed."""
    n, due = 0, -math.inf
    for t in times:
        if t >= due:
            n, due = n + 1, t + MISSION_EVERY_S
    return n


def test_steps_of_the_tick_read_back_field_for_field(tmp_path):
    m = load_mission(CONFIGS / "square_swap.toml")
    names = [v.name for v in m.vehicles]
    plan = build_plan(m)
    tick = FleetTick(m, plan, names, np.zeros((4, 3)))
    odo = standing_odometry(m)
    # A pitched 20 degrees (about east), B turned 180 degrees about down: their quaternions
    # take other branches of the conversion than the level ones
    odo[0, 6:10] = [math.cos(math.radians(10)), 0.0, math.sin(math.radians(10)), 0.0]
    odo[1, 6:10] = [0.0, 0.0, 0.0, 1.0]
    flags = np.zeros(4, dtype=bool)
    links = np.ones((4, 4), dtype=bool) & ~np.eye(4, dtype=bool)
    links[0, 1] = links[1, 0] = False
    rec = FoxgloveRecorder(names, plan.paths, mcap_path=tmp_path / MCAP_NAME)
    dt = 1.0 / m.mission.control_rate_hz
    times, outs = [], []
    for k in range(250):
        t = -plan.pre_s + k * dt
        out = tick(k, TickIn(t, odo, flags, ~flags, []))
        logged = StepRecord(out.step, out.x, out.v, out.R, out.rates_frd, out.thrust, links)
        rec.write(step_frame(logged), k * 10**7, 1e9 + t)
        times.append(t)
        outs.append(out)
    rec.close()
    got = read_mcap(tmp_path / MCAP_NAME, ("/tf", "/links", "/vehicles/A", "/vehicles/B"))
    assert got.header_profile == "tcpf"
    for topic, schema in SCENE.items():
        assert got.schemas[topic] == schema and got.encodings[topic] == "protobuf"
    for n in names:
        assert got.schemas[f"/vehicles/{n}"] == (SCHEMA_NAME, "ros2msg")
        assert got.encodings[f"/vehicles/{n}"] == "cdr"
    expected = {"/tf": 250, "/references": 250, "/links": 250, "/mission": mission_messages(times)}
    expected |= {f"/vehicles/{n}": 250 for n in names}
    assert got.counts == expected == got.stat_counts
    # the vehicle's state, field for field, as the tick computed it
    for k in (0, 120, 249):
        ns, a = got.decoded["/vehicles/A"][k]
        out = outs[k]
        assert ns == k * 10**7 and a.vehicle == "A" and a.t == times[k]
        assert a.wall_time == 1e9 + times[k]
        assert a.gamma == out.step.gamma[0] and a.gamma_dot == out.step.gamma_dot[0]
        assert a.e_x == pytest.approx(np.linalg.norm(out.step.out.pf.e_x[0]), rel=1e-15)
        assert [a.position.x, a.position.y, a.position.z] == out.x[0].tolist()
        assert [a.rates_frd.x, a.rates_frd.y, a.rates_frd.z] == out.rates_frd[0].tolist()
        assert a.f_n == out.step.out.pf.f[0] and a.thrust_norm == out.thrust[0]
        assert a.phase == ("takeoff" if times[k] < 0 else "coordinated")
        assert a.links_up == ["C", "D"] and a.links_up_count == 2
        assert a.clipped == bool(out.step.out.pf.thrust_clipped[0])
        _, b = got.decoded["/vehicles/B"][k]
        assert b.vehicle == "B" and b.links_up == ["C", "D"]
    # the frames: where the vehicles are, and their attitude as a unit quaternion
    _, tf = got.decoded["/tf"][100]
    assert [f.child_frame_id for f in tf.transforms] == names
    assert all(f.parent_frame_id == "world" for f in tf.transforms)
    for f, p, R in zip(tf.transforms, outs[100].x, outs[100].R, strict=True):
        assert [f.translation.x, f.translation.y, f.translation.z] == pytest.approx(p.tolist())
        w, x, y, z = f.rotation.w, f.rotation.x, f.rotation.y, f.rotation.z
        assert w * w + x * x + y * y + z * z == pytest.approx(1.0)
        # the quaternion turns the body's x axis where R's first column points
        fwd = [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)]
        assert fwd == pytest.approx(R[:, 0].tolist(), abs=1e-9)
    # the links: every pair up but A-B, once each: 5 lines between the 4 vehicles' points
    _, lk = got.decoded["/links"][0]
    line = lk.entities[0].lines[0]
    pairs = {tuple(sorted(line.indices[k : k + 2])) for k in range(0, len(line.indices), 2)}
    assert pairs == {(0, 2), (0, 3), (1, 2), (1, 3), (2, 3)} and len(line.indices) == 10
    assert [p.x for p in line.points] == pytest.approx(outs[0].x[:, 0].tolist())
    # beside the file, the layout for these vehicles: what it plots is in the file
    layout = json.loads((tmp_path / LAYOUT_NAME).read_text())
    check_layout(layout)
    fields = set(SCALARS) | {"links_up_count", "neighbours_count"}
    for path in plot_paths(layout):
        topic, field = path.rsplit(".", 1)
        assert topic in got.counts and field in fields, path
    for topic, cfg in layout["configById"][panel_ids(layout["layout"])[0]]["topics"].items():
        assert got.counts[topic] > 0 and cfg["visible"]


def check_layout(layout: dict) -> None:
    """Every panel that the tree (and each tab's tree) shows is configured, and only those."""
    shown = panel_ids(layout["layout"])
    for pid in list(shown):
        if pid.startswith("Tab!"):
            for tab in layout["configById"][pid]["tabs"]:
                shown += panel_ids(tab["layout"])
    assert sorted(shown) == sorted(layout["configById"])
    assert [p.split("!")[0] for p in panel_ids(layout["layout"])] == ["3D", "Tab"]


def test_the_repository_layout_is_the_one_gcs_layout_writes(tmp_path):
    assert (
        main(["layout", str(CONFIGS / "square_swap.toml"), "--out", str(tmp_path / "l.json")]) == 0
    )
    committed = (ROOT / "docs" / "foxglove-layout.json").read_text()
    assert committed == (tmp_path / "l.json").read_text()
    check_layout(json.loads(committed))


@pytest.mark.slow
def test_gcs_sim_writes_flight_mcap_that_matches_its_log(tmp_path):
    # its paths in 8 s, not 12, with a short hover: the dropouts, every 3 s, still show
    shorter = {"mission.duration_s": 8.0, "mission.hold_s": 0.5}
    m = load_mission(CONFIGS / "square_swap_dropouts.toml", shorter)
    s = run_sim(m, tmp_path / "a").summary
    got = read_mcap(tmp_path / "a" / MCAP_NAME, ("/vehicles/C", "/links"))
    rows = log_rows(tmp_path / "a" / "log.csv")
    steps = s["control"]["steps"]
    times = [float(r["t"]) for r in rows["A"]]
    expected = {t: steps for t in ("/tf", "/references", "/links")}
    expected |= {"/mission": mission_messages(times)}
    expected |= {f"/vehicles/{n}": len(r) for n, r in rows.items()}
    assert got.counts == expected == got.stat_counts
    assert all(len(r) == steps for r in rows.values())
    c = got.decoded["/vehicles/C"]
    for k in (0, steps // 2, steps - 1):
        r, (ns, msg) = rows["C"][k], c[k]
        # log time: the simulation's own, from the take-off; t: mission time; CSV: 12 digits
        assert ns == round(k / m.mission.control_rate_hz * 1e9)
        assert msg.t == pytest.approx(float(r["t"]), abs=1e-9)
        assert math.isnan(msg.wall_time)
        for field in ("gamma", "gamma_dot", "alpha_bar", "f_n"):
            assert getattr(msg, field) == pytest.approx(float(r[field]), rel=1e-11, abs=1e-12)
        assert msg.position.z == pytest.approx(float(r["z"]), rel=1e-11, abs=1e-12)
        assert msg.phase == r["phase"]
        assert "+".join(msg.links_up) == r["links_up"]
        assert "+".join(msg.neighbours) == r["neighbours"]
    # the dropouts show in the scene: fewer lines while links are down
    lines = {len(u.entities[0].lines[0].indices) // 2 for _, u in got.decoded["/links"]}
    assert len(lines) > 1
    # gcs sim is deterministic: the same mission (its seeded loss, dropouts and gust) gives
    # the same files, byte for byte, and the same summary but the wall time
    again = run_sim(m, tmp_path / "b").summary
    for name in (MCAP_NAME, "log.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    wall = ("wall_time_s", "real_time_factor")
    assert {k: v for k, v in again.items() if k not in wall} == {
        k: v for k, v in s.items() if k not in wall
    }
