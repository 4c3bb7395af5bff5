"""The ground monitor (gcs monitor) beside shards of a fleet that publish their steps
(gcs run --publish-state, as gcs agent does), in-process on a virtual clock on one gamma bus:
its summary against the shards' own, what it refuses to believe, and what the shards do when
the zenoh network is lost."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from gcs.check import mission_signing_key
from gcs.flightlog import read_log
from gcs.mission import load_mission
from gcs.monitor.options import MonitorOptions
from gcs.network.state_payload import encode_states, encode_summary, monitor_key
from gcs.summary import SETTLED_FROM_S
from tests.helpers import TWO_IDEAL, mission
from tests.inprocess import InProcessRun, fly_shards_with_monitor
from tests.unit.test_monitor_parts import batch

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

SHARDS = [("A", "B"), ("C", "D")]


def test_the_monitor_sums_up_the_fleet_as_gcs_run_of_the_whole_fleet_would(tmp_path):
    """TWO (the paper's vehicle) as two shards of one vehicle each that publish every step:
    the monitor's summary has every section of gcs run's, its figures are the fleet's (each
    vehicle's arrival within one control step of what its shard computed onboard), and its
    log holds every vehicle."""
    p = tmp_path / "two.toml"
    p.write_text(TWO_IDEAL)
    m = load_mission(p)
    runs, mon = fly_shards_with_monitor(
        m, tmp_path, [("A",), ("B",)], MonitorOptions(tmp_path / "monitor"), publish_state_hz=100.0
    )
    assert mon is not None
    s = json.loads((tmp_path / "monitor" / "summary.json").read_text())
    shard = runs[0].summary
    assert set(shard) - {"monitor_feed"} <= set(s), set(shard) - set(s)
    assert s["status"] == "completed" and s["mode"] == "monitor", s.get("reason")
    assert s["shard"] == ["A", "B"] and s["monitor"]["summaries_from"] == ["A", "B"]
    dt = 1.0 / m.mission.control_rate_hz
    for n, v in s["vehicles"].items():
        assert abs(v["arrival_time_s"] - v["arrival_time_s_onboard"]) <= dt + 1e-9, n
        assert v["mavlink_rejected"] == {}  # the shard's own section, as it sent it
    assert s["arrival_spread_s"] < 0.05
    # the fleet's figures are over every vehicle: separation too, which no shard sees (its
    # one vehicle's lines are 3 m from the other's)
    assert [r.summary["min_separation_m"] for r in runs] == [None, None]
    assert s["min_separation_m"] == pytest.approx(3.0, abs=1e-3)
    assert s["control"]["steps"] == max(r.summary["control"]["steps"] for r in runs)
    assert s["network"]["gamma_sent"] == sum(r.summary["network"]["gamma_sent"] for r in runs)
    fed = s["monitor"]["vehicles"]
    steps = {n: f["rows"] for n, f in fed.items()}
    assert all(f["late"] == 0 and f["filled"] <= 2 for f in fed.values()), fed
    assert min(steps.values()) >= runs[0].summary["control"]["steps"] - 1
    log = read_log(tmp_path / "monitor" / "log.csv")
    assert log.names == ["A", "B"] and not np.isnan(log.num["x"]).any()
    assert s["max_position_error_settled_m"] < 0.1 and SETTLED_FROM_S == 3.0


def test_forged_states_and_summaries_are_counted_and_change_nothing(tmp_path):
    """With a mission key, an outsider on the bus sends the monitor unauthenticated and
    wrongly keyed steps for A (far from its path) and a summary for B that says aborted: the
    monitor counts each and sums up the flight as it was (TWO on the paper's vehicle, a
    shard each: what is refused is the point, not the flight)."""
    (tmp_path / "key.hex").write_text(bytes(range(40, 72)).hex())
    p = tmp_path / "signed.toml"
    p.write_text(TWO_IDEAL + '\n[security]\nsigning_key_file = "key.hex"\n')
    m = load_mission(p)
    key = mission_signing_key(m)
    assert key is not None
    sent = 0

    async def attack(run: InProcessRun) -> None:
        nonlocal sent
        await run.at(1.0)
        hub, wrong = run.transport, monitor_key(b"\x07" * 32)
        for k in range(20):
            t = 1.0 + 0.05 * k
            far = batch("A", [t], seq=10_000 + k, fleet=2, value=50.0)
            hub.to_taps("state", "A", encode_states(far))
            hub.to_taps("state", "A", encode_states(far, wrong))
            sent += 2
            await asyncio.sleep(0.05)
        hub.to_taps("summary", "B", encode_summary("B", {"status": "aborted"}, wrong))
        sent += 1

    runs, _ = fly_shards_with_monitor(
        m,
        tmp_path,
        [("A",), ("B",)],
        MonitorOptions(tmp_path / "monitor", signing_key=key),
        attack,
        publish_state_hz=100.0,
    )
    s = json.loads((tmp_path / "monitor" / "summary.json").read_text())
    assert s["status"] == "completed", s.get("reason")
    assert s["monitor"]["authenticated"] is True
    assert s["monitor"]["rejected_by_kind"] == {"unauthenticated": 20, "bad MAC": 21}
    assert s["monitor"]["rejected"] == sent
    assert s["max_position_error_settled_m"] < 0.1


def test_shards_that_lose_the_zenoh_network_hold_then_land_and_say_so(tmp_path):
    """At t = 4 s the first shard's zenoh session goes away (its network, not the mission's
    script): neither shard hears the other's gamma any more; 3 s later each holds its
    vehicles, then lands them, and says why; the monitor, which hears the second shard only,
    calls the flight aborted and names the shard it lost."""
    m = mission("square_swap")

    async def cut(run: InProcessRun) -> None:
        await run.at(4.0)
        for session in run.service.bus.sessions:
            await session.close()

    runs, _ = fly_shards_with_monitor(
        m, tmp_path, SHARDS, MonitorOptions(tmp_path / "monitor"), cut, publish_state_hz=20.0
    )
    for run in runs:
        s = run.summary
        assert s["status"] == "aborted", s.get("reason")
        assert "the zenoh network is lost" in s["reason"], s["reason"]
        assert "hold_gamma_silence_s" in s["reason"]
        held_at = s["realtime"]["held"]
        assert held_at is not None and all(s["landed_at_exit"].values()), s["landed_at_exit"]
        said = [x for x in run.said if "zenoh network is lost" in x]
        assert len(said) == 1 and said[0].startswith("fleet held:"), run.said
        log = read_log(run.service.opt.out_dir / "log.csv")
        coordinated = log.t[np.any(log.phase == "coordinated", axis=1)]
        # 3 s after the last gamma heard (just before t = 4 s), then the hold
        assert 6.9 <= coordinated.max() < 7.2, coordinated.max()
    mon = json.loads((tmp_path / "monitor" / "summary.json").read_text())
    assert mon["status"] == "aborted"
    assert mon["monitor"]["summaries_from"] == ["C"]
    assert mon["reason"].startswith("no summary from A, B"), mon["reason"]


def test_an_agent_that_loses_its_autopilot_says_so_and_the_others_fly_on(tmp_path):
    """Four shards of one vehicle each (as four agents): A's autopilot goes silent at t = 3 s.
    A's agent says its vehicle is lost (its autopilot's offboard failsafe has it now; the
    machine's ODOMETRY hold, a median over two vehicles or more, does not blame the machine),
    and ends its flight, aborted, rather than running to the time limit; the three others
    hear A's gamma stop, fly on with each other and arrive together; the monitor names A as
    lost."""
    m = mission("square_swap")

    async def silence_a(run: InProcessRun) -> None:
        await run.at(3.0)
        await run.launcher.end("A", code=None)

    shards = [("A",), ("B",), ("C",), ("D",)]
    runs, _ = fly_shards_with_monitor(
        m,
        tmp_path,
        shards,
        MonitorOptions(tmp_path / "monitor"),
        silence_a,
        publish_state_hz=20.0,
        vehicle_timeout_s=1.0,
    )
    a = runs[0].summary
    assert list(a["vehicles_lost"]) == ["A"], a["vehicles_lost"]
    assert any(x.startswith("vehicle A lost: ") for x in runs[0].said), runs[0].said
    assert a["status"] == "aborted" and a["reason"].startswith("vehicle A lost: no heartbeat")
    assert a["sim_time_s"] < 10.0, a["sim_time_s"]  # ended soon after the loss
    rest = [r.summary for r in runs[1:]]
    assert all(s["status"] in ("completed", "degraded") for s in rest), [
        s.get("reason") for s in rest
    ]
    arrivals = [v["arrival_time_s"] for s in rest for v in s["vehicles"].values()]
    assert max(arrivals) - min(arrivals) < 0.1, arrivals
    mon = json.loads((tmp_path / "monitor" / "summary.json").read_text())
    assert list(mon["vehicles_lost"]) == ["A"]
    # the agent's typed event reaches the ground's summary as the agent recorded it
    assert [(e["vehicle"], e["kind"]) for e in mon["vehicle_events"]] == [("A", "silent")]
    assert mon["vehicle_events"] == a["vehicle_events"]
