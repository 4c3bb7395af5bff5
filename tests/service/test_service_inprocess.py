"""gcs run's service flown in-process on a virtual clock (tests/inprocess.py): its real parts,
real MAVLink over loopback to vehicle-sim hosts, gamma on an in-memory bus. A flight takes
the CPU it needs and no wall time beyond it, and a busy machine changes nothing, so these run
beside anything. What only real processes show (zenoh between processes, signals, a CPU
quota, Foxglove's live server) stays in test_gcs_run.py."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as m2

from gcs.flightlog import read_log
from gcs.mavlink.conventions import MISSION_START_COMMAND
from gcs.mission import load_mission
from gcs.network.payload import GammaMessage, encode, gamma_key
from gcs.run import service as service_module
from gcs.summary import build_summary
from tests.helpers import CONFIGS, TWO_IDEAL, check_figures, fly_log, mission
from tests.inprocess import InProcessLauncher, InProcessRun, fly_in_process, fly_shards_in_process

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def without_hold(folder: Path, keep_apart: bool = False) -> object:
    """square_swap with the fleet hold off, for the tests that stop one vehicle mid-flight
    (see test_gcs_run.square_swap_without_hold: it stands 0.495-0.499 m from another's path)."""
    extra = "" if keep_apart else "keep_apart_m = 0.0\n"
    p = folder / "square_swap_no_hold.toml"
    p.write_text(
        (CONFIGS / "square_swap.toml")
        .read_text()
        .replace("[mission]\n", f"[mission]\nhold_separation_m = 0.0\n{extra}")
    )
    return load_mission(p)


def assert_completed_but_for(s: dict, name: str) -> None:
    """The rest completed; the only limits crossed are near approaches of ``name``."""
    assert s["status"] == ("degraded" if s["warnings"] else "completed"), s.get("reason")
    for w in s["warnings"]:
        pair = w.split(" came within ")[0]
        assert pair.startswith("vehicles ") and name in pair.split()[1:], w
    for other in {"A", "B", "C", "D"} - {name}:
        assert s["vehicles"][other]["final_position_error_m"] < 0.05


def c_phases(out: Path) -> list[str]:
    log = (out / "log.csv").read_text().splitlines()
    return [ln.split(",")[2] for ln in log[1:] if ln.split(",")[1] == "C"]


# ------------------------------------------------------------------ flights
def test_gcs_run_flies_square_swap_as_gcs_sim_does(tmp_path):
    """The same mission flown by gcs sim (the model in lockstep, forward Euler at 500 Hz) and
    by gcs run's service (vehicle-sim over MAVLink, forward Euler at SIH's 250 Hz, ODOMETRY at
    its 100 Hz): the paper's figures, and the same arrival to 50 ms, the same closest approach
    to 2 cm and the same final errors to 1 cm (measured: 0-10 ms, under 1 cm and 1 mm)."""
    m = mission("square_swap")
    run = fly_in_process(m, tmp_path / "run")
    s, (sim, _) = run.summary, fly_log(m)
    check_figures(s)
    assert s["control"]["deadline_misses"] == 0 and s["vehicles_lost"] == {}
    assert run.said == ["take-off; control loop at normal priority"]
    for name, v in s["vehicles"].items():
        w = sim["vehicles"][name]
        assert abs(v["arrival_time_s"] - w["arrival_time_s"]) < 0.05, (name, v, w)
        assert abs(v["final_position_error_m"] - w["final_position_error_m"]) < 0.01
    assert abs(s["min_separation_m"] - sim["min_separation_m"]) < 0.02
    assert s["landed_at_exit"] == {"A": True, "B": True, "C": True, "D": True}
    # the summary comes from the steps in memory; log.csv, their export, gives the same figures
    plan = run.service.record.plan
    assert plan is not None
    again = build_summary(
        read_log(tmp_path / "run" / "log.csv"),
        plan.paths,
        status=s["status"],
        mode="run",
        coordination=m.coordination.mode,
        section=m.mission,
        sim_time_s=s["sim_time_s"],
        wall_time_s=0.0,
    )
    for key in ("arrival_spread_s", "min_separation_m", "gamma_spread_final"):
        assert again[key] == pytest.approx(s[key], rel=1e-9, abs=1e-9), key
    # the truth, as vehicle-sim sends it (HIL_STATE_QUATERNION, as PX4 SIH): these vehicles
    # report their true state, so through PX4's map, the frame offsets and the carrying forward
    # it stands where ODOMETRY does, to the message's 1e-7 degrees (measured: 6.7 mm at most)
    log = read_log(tmp_path / "run" / "log.csv")
    coord = np.any(log.phase == "coordinated", axis=1)
    apart = np.linalg.norm(log.vec("true")[coord] - log.vec("pos")[coord], axis=2)
    assert np.isfinite(apart).all() and apart.max() < 0.02, apart.max()
    t = s["truth"]
    assert abs(t["arrival_spread_s"] - s["arrival_spread_s"]) < 0.05
    assert abs(t["max_position_error_settled_m"] - s["max_position_error_settled_m"]) < 0.02
    pre = s["realtime"]["preflight"]  # a machine that keeps up passes the real-time gate
    assert pre["refused"] is None and pre["deadline_miss_fraction"] == 0.0
    assert all(f > 0.9 for f in pre["odometry_rate_fraction"].values())


def test_dropouts_loss_lag_and_a_gust(tmp_path):
    s = fly_in_process(load_mission(CONFIGS / "square_swap_dropouts.toml"), tmp_path).summary
    check_figures(s, arrival_spread_s=0.2)
    assert s["network"]["gamma_dropped_by_schedule"] > 0
    assert s["network"]["gamma_dropped_by_loss"] > 0


def test_a_range_radio_in_gcs_run_drops_what_gcs_sim_drops_and_flies_alike(tmp_path):
    """The range model in gcs run's gamma bus: the same reception rule as gcs sim (each message
    judged at its sender's gamma), so the share lost to the range and the coordination figures
    agree with gcs sim's within the draws (measured: 58 % lost in both; passage spread 0.002 s)."""
    import dataclasses

    from gcs.mission.schema import RadioConfig

    m = mission("square_swap")
    m = dataclasses.replace(
        m, network=dataclasses.replace(m.network, radio=RadioConfig(range_m=4.0))
    )
    s = fly_in_process(m, tmp_path / "run").summary
    sim, _ = fly_log(m)
    check_figures(s)
    lost = {
        who: f["network"]["gamma_dropped_by_range"]
        / (f["network"]["gamma_dropped_by_range"] + f["network"]["gamma_received"])
        for who, f in (("run", s), ("sim", sim))
    }
    assert abs(lost["run"] - lost["sim"]) < 0.05 and lost["run"] > 0.3, lost
    assert abs(s["passage_spread_s"] - sim["passage_spread_s"]) < 0.02
    assert s["gamma_spread_final"] < 1e-3


def test_half_loss_200_ms_delay_and_a_session_closed_and_reopened(tmp_path):
    """square_swap_faults: 50 % loss, 200 ms delay, the dropouts, C's session closed at t = 4 s
    and reopened at t = 6 s: the fleet still arrives together, and C's neighbours use its
    gamma again after the outage."""
    run = fly_in_process(load_mission(CONFIGS / "square_swap_faults.toml"), tmp_path)
    s = run.summary
    assert s["status"] == "completed" and s["vehicles_lost"] == {}
    assert s["arrival_spread_s"] < 1.0 and s["gamma_spread_final"] < 0.05
    assert s["min_separation_m"] > 0.5
    n = s["network"]
    assert n["gamma_dropped_by_loss"] > 0.3 * (n["gamma_received"] + n["gamma_dropped"])
    (o,) = n["session_outages"]
    assert o["vehicle"] == "C" and 3.9 < o["closed_at_s"] < 4.1 and 5.9 < o["reopened_at_s"] < 6.1
    assert o["first_gamma_after_reopen_s"] is not None and o["first_gamma_after_reopen_s"] < 1.0
    assert "zenoh session of C reopened (scripted)" in run.said
    log = read_log(tmp_path / "log.csv")
    b = log.names.index("B")
    used = [(float(t), n[b]) for t, n in zip(log.t, log.neighbours, strict=True)]
    assert not any("C" in u for t, u in used if 4.8 < t < 5.9)  # stale after 0.5 s
    assert any("C" in u for t, u in used if 6.5 < t < 8.0)


def test_through_the_faults_while_the_whole_process_stalls(tmp_path):
    """square_swap_faults with every part of the process frozen for 70 ms twice a second (a
    machine that has no CPU to give): deadline misses counted, the overtaken ticks skipped
    rather than run back to back, and the fleet still arrives together, high above ground."""

    async def stall(run: InProcessRun) -> None:
        await run.at(-2.0)
        await run.stall(0.5, 0.07)

    run = fly_in_process(load_mission(CONFIGS / "square_swap_faults.toml"), tmp_path, stall)
    s = run.summary
    assert s["status"] == "completed" and s["vehicles_lost"] == {} and s["vehicles_held"] == {}
    c = s["control"]
    assert c["deadline_misses"] > 20 and c["ticks_skipped"] >= c["deadline_misses"]
    assert s["arrival_spread_s"] < 1.0 and s["gamma_spread_final"] < 0.05
    assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())
    log = read_log(tmp_path / "log.csv")
    assert float(np.min(log.num["z"][log.phase == "coordinated"])) > 0.8


def test_says_live_when_two_vehicles_come_too_close(tmp_path):
    """The clock baseline flies A into B's way: one line in and one out per approach, and the
    closest distance said is the summary's min separation."""
    import re

    p = tmp_path / "clock.toml"
    p.write_text(
        (CONFIGS / "square_swap_held.toml")
        .read_text()
        .replace('mode = "tcpf"', 'mode = "clock"')
        .replace("[mission]\n", "[mission]\nkeep_apart_m = 0\n")
    )
    run = fly_in_process(load_mission(p), tmp_path / "run")
    s = run.summary
    assert s["status"] == "degraded"
    said = "\n".join(run.said)
    assert "separation: vehicles A and B within " in said
    closest = [float(c) for c in re.findall(r"apart again .* closest ([0-9.]+) m", said)]
    assert closest and abs(min(closest) - s["min_separation_m"]) < 0.01


def test_two_vehicles_below_the_hold_separation_hold_the_fleet_then_land_it(tmp_path):
    """hold_separation_m = 2.3 above square_swap's closest 2.26 m: said, every vehicle to the
    autopilot's Hold (it brakes and stands), landed after the hold time, aborted."""
    p = tmp_path / "tight.toml"
    p.write_text(
        (CONFIGS / "square_swap.toml")
        .read_text()
        .replace(
            "[mission]\n",
            "[mission]\nmin_separation_m = 2.5\nhold_separation_m = 2.3\nkeep_apart_m = 0\n",
        )
    )
    run = fly_in_process(load_mission(p), tmp_path / "run")
    s = run.summary
    assert s["status"] == "aborted"
    held = s["fleet_held"]
    assert held["distance_m"] < 2.3 and held["limit_m"] == 2.3 and len(held["pair"]) == 2
    assert s["reason"].endswith("below mission.hold_separation_m = 2.3: holding the fleet")
    assert s["reason"] in run.said
    assert s["landed_at_exit"] == {"A": True, "B": True, "C": True, "D": True}
    host = run.launcher.host_of("A")  # all four in one: on the ground, where they held
    assert np.all(host.fleet.pos_ned[:, 2] > -0.05)


# --------------------------------------------------------- one vehicle's fate
def test_a_simulator_that_ends_mid_flight_is_lost_at_once_and_named(tmp_path):
    async def end_c(run: InProcessRun) -> None:
        await run.at(1.0)
        await run.launcher.end("C")

    run = fly_in_process(without_hold(tmp_path), tmp_path / "run", end_c, count=1)
    s = run.summary
    why = s["vehicles_lost"]["C"]
    assert why.startswith("its vehicle-sim (instance 2) ended with code -9, at mission t = 1.0")
    assert f"vehicle C lost: {why}" in run.said
    assert_completed_but_for(s, "C")
    (e,) = s["vehicle_events"]  # the typed event behind the line and the summary
    assert (e["vehicle"], e["kind"], e["held"], e["why"]) == ("C", "process_ended", False, why)
    assert 1.0 <= e["t"] < 1.2


def test_a_silent_vehicle_is_lost_after_its_timeout_and_the_rest_complete(tmp_path):
    """C's simulator goes without its launcher knowing (a vehicle started elsewhere): lost when
    its telemetry has been silent for --vehicle-timeout-s."""

    async def end_c(run: InProcessRun) -> None:
        await run.at(3.0)
        await run.launcher.end("C", code=None)

    run = fly_in_process(
        without_hold(tmp_path), tmp_path / "run", end_c, count=1, vehicle_timeout_s=1.0
    )
    s = run.summary
    assert list(s["vehicles_lost"]) == ["C"] and "lost" in s["vehicles"]["C"]
    assert "telemetry for 1.0" in s["vehicles_lost"]["C"]
    assert_completed_but_for(s, "C")
    assert s["figures_over"] == ["A", "B", "D"] and s["arrival_spread_s"] < 0.1


def test_a_restarted_vehicle_is_reported_and_held_not_flown_again(tmp_path):
    """C's simulator ends and starts again mid-mission (same instance, same ports): its boot
    time went back, so it is said, held out of the graph and never armed or steered again."""

    async def restart_c(run: InProcessRun) -> None:
        await run.at(3.0)
        await run.launcher.restart("C")

    run = fly_in_process(
        without_hold(tmp_path), tmp_path / "run", restart_c, count=1, vehicle_timeout_s=6.0
    )
    s = run.summary
    assert_completed_but_for(s, "C")
    assert list(s["vehicles_held"]) == ["C"] and "restarted" in s["vehicles_held"]["C"]
    assert [e["kind"] for e in s["vehicle_events"]] == ["restarted"]
    assert any(ln.startswith("vehicle C held out of the coordinated phase") for ln in run.said)
    assert s["figures_over"] == ["A", "B", "D"] and s["arrival_spread_s"] < 0.1
    phases = c_phases(tmp_path / "run")
    assert set(phases[phases.index("held") :]) == {"held"}
    c = run.launcher.host_of("C")  # the restarted one: nobody armed or flew it
    assert not c.fleet.armed.any() and c.fleet.pos_ned[0, 2] > -0.01


def test_a_vehicle_that_answers_again_after_its_loss_is_held(tmp_path):
    async def freeze_c(run: InProcessRun) -> None:
        await run.at(3.0)
        await run.launcher.freeze("C", 3.0)

    run = fly_in_process(
        without_hold(tmp_path), tmp_path / "run", freeze_c, count=1, vehicle_timeout_s=1.0
    )
    s = run.summary
    assert_completed_but_for(s, "C")
    assert list(s["vehicles_lost"]) == ["C"] and list(s["vehicles_held"]) == ["C"]
    assert "answered again" in s["vehicles_held"]["C"]
    events = [(e["vehicle"], e["kind"], e["held"]) for e in s["vehicle_events"]]
    assert events == [("C", "silent", False), ("C", "answered_again", True)], events
    lost_at, back_at = (e["t"] for e in s["vehicle_events"])
    assert 4.0 <= lost_at < back_at <= 6.5  # frozen at 3 s for 3 s, its timeout 1 s
    phases = c_phases(tmp_path / "run")
    k = phases.index("held")
    assert "lost" in phases[:k] and set(phases[k:]) == {"held"}


async def _hold_c_from_another_ground_station(run: InProcessRun) -> None:
    """What QGroundControl's user does on C's GCS link: C to Hold (AUTO.LOITER)."""
    await run.at(1.0)
    ports = run.service.opt.ports
    port = ports.sim_gcs(2)
    assert port is not None
    qgc = m2.MAVLink(None, 255, 190)
    hold = qgc.command_long_encode(3, 1, 176, 0, 1.0, 4.0, 3.0, 0, 0, 0, 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for _ in range(3):
            sock.sendto(hold.pack(qgc), (ports.host, port))
            await asyncio.sleep(0.05)


def test_a_vehicle_switched_out_of_offboard_is_held_and_said(tmp_path):
    run = fly_in_process(
        without_hold(tmp_path),
        tmp_path / "run",
        _hold_c_from_another_ground_station,
        gcs_links=True,
    )
    s = run.summary
    why = s["vehicles_held"]["C"]
    assert why.startswith("left OFFBOARD for AUTO at mission t = "), why
    assert f"vehicle C held out of the coordinated phase: {why}" in run.said
    assert list(s["vehicles_held"]) == ["C"] and not s["vehicles_lost"]
    assert [e["kind"] for e in s["vehicle_events"]] == ["left_offboard"]
    assert_completed_but_for(s, "C")
    assert s["figures_over"] == ["A", "B", "D"] and s["arrival_spread_s"] < 0.1


def test_the_others_keep_apart_from_a_vehicle_held_in_their_way(tmp_path):
    """C held in Hold where A's path ends 0.5 m from it, the keep-apart barrier on (d_s =
    1.1 m): A brakes and waits about 1 m away; B and D finish; the summary says why A is off
    its path."""
    m = without_hold(tmp_path, keep_apart=True)
    run = fly_in_process(m, tmp_path / "run", _hold_c_from_another_ground_station, gcs_links=True)
    s = run.summary
    assert list(s["vehicles_held"]) == ["C"]
    assert s["min_separation_m"] > 0.85
    assert s["vehicles"]["A"]["kept_apart_s"] > 1.0
    assert any(
        w.startswith("vehicle A was") and "the keep-apart barrier braked it" in w
        for w in s["warnings"]
    )
    for name in ("B", "D"):
        assert s["vehicles"][name]["final_position_error_m"] < 0.05


# ----------------------------------------------------------------- the gamma bus
def test_two_shards_meet_only_through_gamma_and_arrive_together(tmp_path):
    """square_swap as two services of two vehicles each (gcs run --vehicles A,B and C,D), one
    bus: each waits at the start barrier for the other's, each hears the other's vehicles,
    and the fleet arrives together, as the whole fleet in one service does."""
    ab, cd = fly_shards_in_process(mission("square_swap"), tmp_path, [("A", "B"), ("C", "D")])
    for run, mine in ((ab, ["A", "B"]), (cd, ["C", "D"])):
        s = run.summary
        assert s["status"] == "completed" and s["shard"] == mine, s.get("reason")
        assert sorted(s["vehicles"]) == mine
        log = read_log(run.service.opt.out_dir / "log.csv")
        heard = {n for row in log.neighbours for cell in row for n in cell.split("+") if n}
        assert heard - set(mine), heard  # the other shard's vehicles were neighbours in eq 29
    last = [max(v["arrival_time_s"] for v in r.summary["vehicles"].values()) for r in (ab, cd)]
    assert abs(last[0] - last[1]) < 0.1


def test_forged_and_replayed_gamma_never_reach_the_law(tmp_path):
    """With a mission key gamma is authenticated: another party on the bus publishing
    unauthenticated, wrongly keyed and replayed gamma for B changes nothing."""
    (tmp_path / "key.hex").write_text(bytes(range(100, 132)).hex())
    p = tmp_path / "signed.toml"
    p.write_text(
        (CONFIGS / "square_swap.toml").read_text() + '\n[security]\nsigning_key_file = "key.hex"\n'
    )
    captured: list[bytes] = []
    sent = 0

    async def attack(run: InProcessRun) -> None:
        nonlocal sent
        m = run.service.m
        b = [v for v in m.vehicles if v.name == "B"]
        att = run.transport.session(b, lambda _r, data, _t: captured.append(data), lambda *a: None)
        await att.open()
        await run.at(0.5)
        wrong = gamma_key(bytes(32))
        for k in range(300):
            fake = GammaMessage("B", 10**9 + k, run.mission_time() or 0.0, 50.0, 5.0)
            att.publish("B", encode(fake))  # unauthenticated
            att.publish("B", encode(fake, wrong))  # another key
            if len(captured) > 20:
                att.publish("B", captured[-15])  # a genuine message again, later
            sent += 3
            await asyncio.sleep(0.02)

    run = fly_in_process(load_mission(p), tmp_path / "run", attack)
    s = run.summary
    check_figures(s)
    kinds = s["network"]["gamma_rejected_by_kind"]
    assert s["network"]["gamma_authenticated"] is True
    assert kinds.get("unauthenticated", 0) > 250 and kinds.get("bad MAC", 0) > 250, kinds
    assert kinds.get("replayed or out of order", 0) > 100, kinds
    assert sent == 900


# ------------------------------------------------------------ the real-time gate
def test_a_machine_that_stalls_in_the_hover_is_refused_before_t0_and_lands(tmp_path, monkeypatch):
    """The pre-flight gate, judged on a process that stalls 120 ms every 0.2 s through the
    hover (a machine far too slow; before the gate counted the periods that stalls overtook,
    this one passed, and the fleet crawled to its time limit): refused at t = 0 with one line
    naming the figure, its limit and the cure; the fleet holds and lands, and never starts
    the coordinated phase. The loop's priority (gcs.realtime; a stand-in here) is raised once
    the simulators are started, so that none starts at it, and given back once the fleet is
    down, before the simulators stop and the summary is made."""
    events: list[str] = []

    class Granted:
        said = "SCHED_FIFO priority 10 (stand-in)"

        def restore(self) -> None:
            events.append("restore")

    def granted() -> Granted:
        events.append("raise")
        return Granted()

    monkeypatch.setattr(service_module, "raise_priority", granted)
    start, stop = InProcessLauncher.start, InProcessLauncher.stop

    async def started(self: InProcessLauncher, say: Callable[[str], None]) -> None:
        await start(self, say)
        events.append("simulators started")

    async def stopped(self: InProcessLauncher) -> None:
        events.append("simulators stopped")
        await stop(self)

    monkeypatch.setattr(InProcessLauncher, "start", started)
    monkeypatch.setattr(InProcessLauncher, "stop", stopped)

    async def slow(run: InProcessRun) -> None:
        await run.at(-2.5)
        await run.stall(0.2, 0.12)

    run = fly_in_process(mission("square_swap"), tmp_path / "run", slow, realtime=True)
    s = run.summary
    assert events == ["simulators started", "raise", "restore", "simulators stopped"]
    assert s["control"]["priority"] == Granted.said
    assert s["status"] == "refused", s.get("reason")
    lines = [ln for ln in run.said if ln.startswith("refused before t = 0")]
    assert len(lines) == 1 and "(limit " in lines[0] and "the cure:" in lines[0]
    pre = s["realtime"]["preflight"]
    assert pre["refused"] in lines[0] and pre["skipped_fraction"] > 0.3
    assert all(s["landed_at_exit"].values())
    log = read_log(tmp_path / "run" / "log.csv")
    assert not np.any(log.phase == "coordinated")


def test_px4_style_local_frames_need_align_origins(tmp_path):
    """PX4 SITL starts every instance's local frame at its spawn point: B reports (0, 0, 0)
    although the mission has it 3 m north. The service refuses that, in one line that names
    the cure, unless told to align; aligned, it flies them in the mission's frame."""
    from gcs.run.errors import StartupError

    p = tmp_path / "two.toml"
    # vehicle-sim's paper-like vehicles, as the real-process test started them by hand
    p.write_text(TWO_IDEAL)
    m = load_mission(p)
    with pytest.raises(StartupError) as refused:
        fly_in_process(m, tmp_path / "refused", count=2, own_frames=True)
    why = str(refused.value)
    assert "B (3.00 m)" in why and "--align-origins" in why and "\n" not in why
    s = fly_in_process(m, tmp_path / "aligned", count=2, own_frames=True, align_origins=True)
    s = s.summary
    assert s["status"] == "completed"
    assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())
    assert s["min_separation_m"] > 2.9  # flown in the mission frame: 3 m apart


@pytest.mark.parametrize("lost_tries", [1, 99])
def test_a_mission_start_told_again_does_not_cut_the_take_off(tmp_path, lost_tries):
    """A's MISSION_START commands (this simulator's "t = 0 is this far from now") are lost,
    as on a lossy radio: the first, whose retry 0.5 s later runs beside the take-off (awaited
    before the loop, it took the loop's start past the fleet's common start, and the
    take-off's first half second of ticks was skipped: three flights in nine through a radio
    of 10 % loss), and both vehicles are told the same t = 0; or every try, and the fleet
    flies all the same, A's line saying it was never told."""
    lost: list[float] = []

    async def lose_mission_starts(run: InProcessRun) -> None:
        while not run.launcher.groups:
            await asyncio.sleep(0.01)
        links = run.launcher.host_of("A").links
        deliver = links.deliver

        def lossy(inst: Any, data: bytes, addr: Any, link: str) -> None:
            msg_id = int.from_bytes(data[7:10], "little") if data[:1] == b"\xfd" else None
            command = int.from_bytes(data[38:40], "little") if msg_id == 76 else None
            if command == MISSION_START_COMMAND and inst.sysid == 1 and len(lost) < lost_tries:
                lost.append(run.loop.time())
                return
            deliver(inst, data, addr, link)

        links.deliver = lossy

    p = tmp_path / "two.toml"
    p.write_text(TWO_IDEAL)
    run = fly_in_process(load_mission(p), tmp_path / "run", lose_mission_starts, count=2)
    s = run.summary
    assert lost and s["status"] == "completed", s.get("reason")
    assert s["control"]["ticks_skipped"] == 0 and s["control"]["deadline_misses"] == 0
    host = run.launcher.host_of("A")
    t0 = [inst.mission_t0 for inst in host.instances]
    untold = [ln for ln in run.said if ln.startswith("mission start not acknowledged")]
    if lost_tries == 1:
        assert None not in t0 and abs(t0[0] - t0[1]) < 0.01 and not untold, (t0, untold)
    else:
        assert t0[0] is None and t0[1] is not None, t0
        assert len(untold) == 1 and "A:" in untold[0] and "B:" not in untold[0], untold


def test_a_start_that_fails_once_the_fleet_is_armed_disarms_it(tmp_path, monkeypatch):
    """B's OFFBOARD not shown (a stand-in for its heartbeat lost over a radio): the start
    fails with B's line, and A, armed on the ground beside it, is disarmed by the ground
    instead of being left armed in OFFBOARD to its autopilot's failsafe."""
    from gcs.run.errors import StartupError
    from gcs.run.vehicle_agent import VehicleAgent

    take_control = VehicleAgent.take_control

    async def b_not_shown(self: VehicleAgent) -> None:
        await take_control(self)
        if self.name == "B":
            raise StartupError("B: heartbeat does not show OFFBOARD and armed (stand-in)")

    monkeypatch.setattr(VehicleAgent, "take_control", b_not_shown)
    seen: list[InProcessRun] = []

    async def keep(run: InProcessRun) -> None:
        seen.append(run)

    p = tmp_path / "two.toml"
    p.write_text(TWO_IDEAL)
    with pytest.raises(StartupError, match="B: heartbeat does not show"):
        fly_in_process(load_mission(p), tmp_path / "run", keep, count=2)
    host = seen[0].launcher.host_of("A")
    events = {inst.sysid: inst.commander.events for inst in host.instances}
    assert all(not inst.commander.armed for inst in host.instances), events
    assert all(any(e.startswith("armed") for e in ev) for ev in events.values()), events
