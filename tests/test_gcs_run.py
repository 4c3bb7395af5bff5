"""``gcs run`` end to end on loopback: real vehicle-sim processes, real UDP MAVLink, real zenoh
sessions. Timing figures (latency, deadline misses) are reported in the summary, not asserted:
these machines are shared and noisy."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as m2

from gcs.flightlog import FlightLog, read_log
from gcs.mission import load_mission
from gcs.netutil import free_port_block
from gcs.run.spawn import Ports, config_toml, free_port_args, vehicle_sim_argv
from gcs.viewer.recorder import MCAP_NAME
from gcs.viewer.series import SCHEMA_NAME
from tests import cpu_quota
from tests.foxglove_reading import (
    live_messages,
    log_rows,
    read_mcap,
    read_truncated,
    ros2_decoder,
)
from tests.helpers import CONFIGS, REALTIME, REALTIME_B, fly, gcs_cli, mission
from tests.shards import assert_they_waited_for_b, fly_shards

pytestmark = [pytest.mark.timeout(240), pytest.mark.slow]  # each test: REALTIME or REALTIME_B


def port_args(n: int = 8) -> list[str]:
    return free_port_args(n)


def gcs_run(mission: Path, out: Path, *extra: str, timeout: float = 200) -> dict[str, Any]:
    r = gcs_cli("run", str(mission), "--out", str(out), "--quiet", *extra, timeout=timeout)
    assert (out / "summary.json").exists(), r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    s["_rc"], s["_stderr"] = r.returncode, r.stderr
    return s


def start_gcs_run(mission: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    """``gcs run`` in the background (quiet), for tests that act on it while it flies."""
    return subprocess.Popen(
        [sys.executable, "-m", "gcs", "run", str(mission), "--out", str(out), "--quiet", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_log(
    out: Path,
    marker: str = ",coordinated,",
    timeout: float = 90,
    proc: subprocess.Popen[str] | None = None,
) -> None:
    """Until the run's log shows ``marker`` (by default: the coordinated phase has begun); with
    ``proc`` (the gcs run) a run that ended before is reported with what it said."""
    log = out / "log.csv"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and marker in log.read_text()[-20000:]:
            return
        if proc is not None and proc.poll() is not None:
            _, err = proc.communicate()
            raise AssertionError(f"gcs run ended ({proc.returncode}) before {marker!r}: {err}")
        time.sleep(0.2)
    raise AssertionError(f"{marker!r} not in {log} after {timeout} s")


def square_swap_without_hold(folder: Path, keep_apart: bool = False) -> Path:
    """square_swap with the fleet hold off (``hold_separation_m = 0``), for the tests that stop
    one vehicle mid-flight: it stands where another's path passes 0.495-0.499 m from it
    (measured), at the hold's default limit of 0.5 m, so whether the fleet would be held is a
    matter of millimetres. Those tests are about the one vehicle; the hold has its own
    (test_two_vehicles_below_the_hold_separation_hold_the_fleet_then_land_it). The keep-apart
    barrier is off unless ``keep_apart``: with it, A waits 1 m from a held C that stands
    next to A's end (test_the_others_keep_apart_from_a_vehicle_held_in_their_way)."""
    mission = folder / "square_swap_no_hold.toml"
    extra = "" if keep_apart else "keep_apart_m = 0.0\n"
    mission.write_text(
        (CONFIGS / "square_swap.toml")
        .read_text()
        .replace("[mission]\n", f"[mission]\nhold_separation_m = 0.0\n{extra}")
    )
    return mission


def act_mid_flight(
    out: Path, act: Callable[[Path], None], *extra: str, keep_apart: bool = False
) -> tuple[dict[str, Any], str]:
    """Fly square_swap (without the fleet hold); 1 s into the coordinated phase ``act(out)``;
    the summary and stderr."""
    proc = start_gcs_run(square_swap_without_hold(out.parent, keep_apart), out, *extra)
    try:
        wait_for_log(out, proc=proc)
        time.sleep(1.0)
        act(out)
        _, err = proc.communicate(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
    return json.loads((out / "summary.json").read_text()), err


def min_coordinated_z(log: FlightLog) -> float:
    """Lowest height of any vehicle in the coordinated phase, m."""
    return float(np.min(log.num["z"][log.phase == "coordinated"]))


def check_figures(s: dict[str, Any], arrival_spread_s: float = 0.1) -> None:
    assert s["status"] == "completed", s
    assert s["mode"] == "run"
    assert s["arrival_spread_s"] < arrival_spread_s
    assert s["min_separation_m"] > 0.5
    assert s["gamma_spread_final"] < 1e-3
    for v in s["vehicles"].values():
        assert v["final_position_error_m"] < 0.05
    c = s["control"]
    assert c["commands_sent"] > 1000 and c["latency_ms"]["p50"] is not None
    n = s["network"]
    assert n["gamma_sent"] > 0 and n["gamma_received"] > 0


@REALTIME
def test_run_square_swap_served_live_to_foxglove_and_in_flight_mcap(tmp_path):
    out = tmp_path / "run"
    port = free_port_block(1, socket.SOCK_STREAM)
    proc = start_gcs_run(
        CONFIGS / "square_swap.toml", out, "--count", "4", "--foxglove", str(port), *port_args()
    )
    try:
        # a client that connects before the take-off, as a user opens Foxglove and then flies
        channels, live = asyncio.run(live_messages(port, ("/vehicles/A", "/tf"), 100))
        received_at = time.time()
        _, err = proc.communicate(timeout=200)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err[-3000:]
    assert f"Foxglove live view on ws://127.0.0.1:{port}" in err
    s = json.loads((out / "summary.json").read_text())
    check_figures(s)
    assert s["vehicles_lost"] == {}
    # live: the channels with their schemas, and the state as it flew, stamped in wall time
    a = channels["/vehicles/A"]
    assert (a["encoding"], a["schemaEncoding"], a["schemaName"]) == ("cdr", "ros2msg", SCHEMA_NAME)
    assert (channels["/tf"]["schemaName"], channels["/tf"]["encoding"]) == (
        "foxglove.FrameTransforms",
        "protobuf",
    )
    decode = ros2_decoder(SCHEMA_NAME, a["schema"])
    states = [(ts, decode(p)) for ts, p in live["/vehicles/A"]]
    assert all(m.vehicle == "A" for _, m in states)
    assert all(abs(ts / 1e9 - m.wall_time) < 1e-6 for ts, m in states)
    assert all(0 < received_at - m.wall_time < 120 for _, m in states)
    ts_live = [m.t for _, m in states]
    assert ts_live == sorted(ts_live)
    # the file: every step of every vehicle of log.csv, in wall time; the live ones among them
    rows = log_rows(out / "log.csv")
    got = read_mcap(out / MCAP_NAME, ("/vehicles/A",))
    assert {n: got.counts[f"/vehicles/{n}"] for n in rows} == {n: len(r) for n, r in rows.items()}
    assert got.counts["/tf"] == got.counts["/links"] == len(rows["A"]) == s["control"]["steps"]
    assert got.counts == got.stat_counts
    in_file = {ns: m for ns, m in got.decoded["/vehicles/A"]}
    for ts, m in states:
        assert in_file[ts].t == m.t and in_file[ts].gamma == m.gamma
    first = got.decoded["/vehicles/A"][0][1]
    assert first.t == pytest.approx(float(rows["A"][0]["t"]), abs=1e-9)


@REALTIME
def test_run_dropouts_loss_lag_gust(tmp_path):
    s = gcs_run(
        CONFIGS / "square_swap_dropouts.toml", tmp_path / "run", "--count", "4", *port_args()
    )
    assert s["_rc"] == 0, s["_stderr"][-2000:]
    # rate loops, loss and a gust, on a VM whose loop stalls reach 100 ms: 0.01-0.11 s measured
    check_figures(s, arrival_spread_s=0.2)
    assert s["network"]["gamma_dropped_by_schedule"] > 0
    assert s["network"]["gamma_dropped_by_loss"] > 0


@REALTIME
def test_run_steady_wind_neither_stalls_nor_biases_the_fleet(tmp_path):
    """B in a steady 2 N wind for the whole flight, on real vehicle-sim processes: the force
    observer takes the bias out of e_x, so eq 29 does not read it as lag (without it the
    fleet crawls: 66 s instead of 10 s in gcs sim). Measured: arrival 9.73 s as in the windless
    sim, B's max |e_x| after 3 s 0.016 m, final errors 1e-4 m."""
    s = gcs_run(CONFIGS / "square_swap_wind.toml", tmp_path / "run", "--count", "4", *port_args())
    assert s["_rc"] == 0, s["_stderr"][-2000:]
    check_figures(s)
    assert s["vehicles"]["B"]["max_position_error_settled_m"] < 0.1
    windless = fly(mission("square_swap"), tmp_path / "windless")
    last = max(v["arrival_time_s"] for v in s["vehicles"].values())
    assert abs(last - max(v["arrival_time_s"] for v in windless["vehicles"].values())) < 0.5


@REALTIME
def test_run_says_live_when_two_vehicles_come_too_close(tmp_path):
    """The held mission flown by the clock baseline, which flies A into B's way: gcs run says
    so while it happens, one line in and one out per approach, and the closest distance it
    reports is the summary's min separation (0.84 m measured)."""
    import re

    m = tmp_path / "clock.toml"
    m.write_text(
        (CONFIGS / "square_swap_held.toml")
        .read_text()
        .replace('mode = "tcpf"', 'mode = "clock"')
        .replace("[mission]\n", "[mission]\nkeep_apart_m = 0\n")  # A brakes behind B with it
    )
    s = gcs_run(m, tmp_path / "run", "--count", "4", *port_args())
    assert s["_rc"] == 1 and s["status"] == "degraded", s["_stderr"][-2000:]
    err = s["_stderr"]
    assert "gcs run: separation: vehicles A and B within " in err
    closest = [float(c) for c in re.findall(r"apart again .* closest ([0-9.]+) m", err)]
    assert closest and abs(min(closest) - s["min_separation_m"]) < 0.01


@REALTIME
def test_run_through_half_loss_200_ms_delay_and_a_session_restart(tmp_path):
    """square_swap_faults: 50 % loss, 200 ms delay, the dropouts, and C's zenoh session really
    closed at t = 4 s and opened again at t = 6 s. The fleet still arrives together (the
    consensus gains follow the age of the gamma), a little less tightly than on a clean net."""
    s = gcs_run(CONFIGS / "square_swap_faults.toml", tmp_path / "run", "--count", "4", *port_args())
    assert s["_rc"] == 0, s["_stderr"][-2000:]
    assert s["status"] == "completed" and s["vehicles_lost"] == {}
    # measured 0.00-0.18 s over fifteen runs here (sim: 0.07 s): the septic ends are slow, and
    # C, pushed by its gust while cut off, finishes a little behind in space although gamma
    # agree: their final spread was 5.5e-4 to 5.9e-3 s; 0.05 s catches a ringing consensus
    # (0.26 s in gcs sim with fixed consensus gains and gamma_ddot unbounded)
    assert s["arrival_spread_s"] < 1.0 and s["gamma_spread_final"] < 0.05
    assert s["min_separation_m"] > 0.5
    assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())
    n = s["network"]
    assert n["gamma_dropped_by_loss"] > 0.3 * (n["gamma_received"] + n["gamma_dropped"])
    (o,) = n["session_outages"]
    assert o["vehicle"] == "C" and 3.9 < o["closed_at_s"] < 4.5 and 5.9 < o["reopened_at_s"] < 6.5
    # the reopened session heard its neighbours again (real zenoh reconnection time)
    assert o["first_gamma_after_reopen_s"] is not None and o["first_gamma_after_reopen_s"] < 2.0
    assert "zenoh session of C reopened" in s["_stderr"]
    # nobody came near the ground in the coordinated phase (paths at 1.5-2 m)
    log = read_log(tmp_path / "run" / "log.csv")
    assert min_coordinated_z(log) > 0.8
    # and C's neighbours used its gamma again after the outage (log: links used in eq 29)
    b = log.names.index("B")
    b_used = [(float(t), n[b]) for t, n in zip(log.t, log.neighbours, strict=True)]
    during = [u for t, u in b_used if 4.8 < t < 5.9]  # stale after 0.5 s
    after = [u for t, u in b_used if 6.5 < t < 8.0]
    assert during and not any("C" in u for u in during)
    assert any("C" in u for u in after)


def stall_process(proc: subprocess.Popen[str], stop: threading.Event, seed: int = 3) -> int:
    """Freeze ``proc`` (SIGSTOP) for 40-90 ms every 0.3-1.0 s until ``stop``; the stall count.

    The loop stalls measured on shared 2-core VMs (tick lateness p99 50-100 ms), made
    reproducible: only the ground service stops, the vehicles fly on with its last commands.
    """
    rng = random.Random(seed)
    n = 0
    while not stop.wait(rng.uniform(0.3, 1.0)) and proc.poll() is None:
        proc.send_signal(signal.SIGSTOP)
        time.sleep(rng.uniform(0.04, 0.09))
        proc.send_signal(signal.SIGCONT)
        n += 1
    return n


@REALTIME
def test_run_through_the_faults_while_the_ground_service_stalls(tmp_path):
    """square_swap_faults with the gcs run process frozen for 40-90 ms about twice a second.
    Before the gamma_ddot bound was smooth and lowered to 1, a rejoining C caught up hard,
    its body-rate feedforward stepped where the bound let go, and under these stalls it lost
    its height (to 0.00, 1.25 and 1.47 m in three runs); now its lowest is its path's 1.5 m."""
    out = tmp_path / "run"
    proc = start_gcs_run(CONFIGS / "square_swap_faults.toml", out, "--count", "4", *port_args())
    stop = threading.Event()
    stalls: list[int] = []
    staller = threading.Thread(target=lambda: stalls.append(stall_process(proc, stop)))
    staller.start()
    try:
        _, err = proc.communicate(timeout=200)
    finally:
        stop.set()
        staller.join()
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["vehicles_lost"] == {} and s["vehicles_held"] == {}
    # the stalls happened and the service saw them
    assert stalls[0] > 10 and s["control"]["deadline_misses"] > 10
    # a stall of 40 ms or more leaves ticks over a period overdue: dropped, not run back to back
    assert s["control"]["ticks_skipped"] >= stalls[0]
    assert s["arrival_spread_s"] < 1.0 and s["gamma_spread_final"] < 0.05
    assert s["min_separation_m"] > 0.5
    assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())
    assert min_coordinated_z(read_log(out / "log.csv")) > 0.8


def _running(pid: int) -> bool:
    """Alive and not a zombie waiting to be reaped."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def spawned_simulators(out: Path) -> dict[int, list[bytes]]:
    """pid -> argv of the vehicle-sim processes that the gcs run writing into ``out`` started."""
    sims = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError):
                argv = (d / "cmdline").read_bytes().split(b"\0")
                if b"vehicle_sim" in argv and str(out).encode() in b" ".join(argv):
                    sims[int(d.name)] = argv
    return sims


@REALTIME
def test_a_simulator_that_ends_mid_flight_is_lost_at_once_and_named(tmp_path):
    """A vehicle-sim that gcs run started and that ends (here kill -9) is known lost from its
    exit, not after its telemetry timed out, and the line names its instance and its log."""

    def kill_c(out: Path) -> None:
        sims = spawned_simulators(out)
        c = [pid for pid, argv in sims.items() if argv[argv.index(b"--instance") + 1] == b"2"]
        assert len(sims) == 4 and len(c) == 1, sims
        os.kill(c[0], signal.SIGKILL)

    out = tmp_path / "run"
    s, err = act_mid_flight(out, kill_c, "--count", "1", *port_args())  # a process each
    why = s["vehicles_lost"]["C"]
    assert why.startswith("its vehicle-sim process (instance 2) exited with code -9"), why
    assert str(out / "vehicles" / "instance2.log") in why
    assert f"vehicle C lost: {why}" in err
    assert_completed_but_for(s, "C", err)


def hold_c_from_another_ground_station(ports: list[str]) -> Callable[[Path], None]:
    """What pymavlink on C's GCS link does as QGroundControl's user would: C to Hold."""
    gcs_base = int(ports[ports.index("--sim-gcs-port-base") + 1])

    def hold_c(out: Path) -> None:
        qgc = m2.MAVLink(None, 255, 190)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            hold = qgc.command_long_encode(3, 1, 176, 0, 1.0, 4.0, 3.0, 0, 0, 0, 0)  # AUTO LOITER
            for _ in range(3):
                sock.sendto(hold.pack(qgc), ("127.0.0.1", gcs_base + 2))
                time.sleep(0.05)

    return hold_c


@REALTIME
def test_a_vehicle_switched_out_of_offboard_is_held_and_said(tmp_path):
    """Another ground station switches C to Hold mid-flight: gcs run sees the mode in C's
    heartbeat, says so, keeps C out of the graph and sends it nothing more; the others
    finish."""
    ports = port_args()
    s, err = act_mid_flight(tmp_path / "run", hold_c_from_another_ground_station(ports), *ports)
    why = s["vehicles_held"]["C"]
    assert why.startswith("left OFFBOARD for AUTO at mission t = "), why
    assert f"vehicle C held out of the coordinated phase: {why}" in err
    assert list(s["vehicles_held"]) == ["C"] and not s["vehicles_lost"]
    assert_completed_but_for(s, "C", err)
    assert s["figures_over"] == ["A", "B", "D"] and s["arrival_spread_s"] < 0.1


@REALTIME
def test_the_others_keep_apart_from_a_vehicle_held_in_their_way(tmp_path):
    """The same hold of C with the keep-apart barrier on (its default, d_s = 1.1 m): C hovers
    where A's path ends 0.5 m from it, and A brakes and waits about 1 m away instead of flying
    past it at 0.5 m (measured on vehicle-sim: 0.97 m, A 0.87 m short of its end, braked 9.2 s);
    B and D finish. The summary says why A is off its path."""
    ports = port_args()
    hold_c = hold_c_from_another_ground_station(ports)
    s, err = act_mid_flight(tmp_path / "run", hold_c, *ports, keep_apart=True)
    assert list(s["vehicles_held"]) == ["C"], err[-2000:]
    assert s["min_separation_m"] > 0.85
    assert s["vehicles"]["A"]["kept_apart_s"] > 1.0
    assert any(
        w.startswith("vehicle A was") and "the keep-apart barrier braked it" in w
        for w in s["warnings"]
    )
    for name in ("B", "D"):
        assert s["vehicles"][name]["final_position_error_m"] < 0.05


class GcsLinkListener(threading.Thread):
    """What a ground station on the simulators' GCS links sees: it says hello on each
    vehicle's GCS port (vehicle-sim, like PX4, then streams to the sender) and records every
    HEARTBEAT's mode and every LOCAL_POSITION_NED, per system id."""

    def __init__(self, gcs_base: int, instances: range) -> None:
        super().__init__(daemon=True)
        self.targets = [("127.0.0.1", gcs_base + i) for i in instances]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.stop = threading.Event()
        self.modes: dict[int, list[tuple[int, int]]] = {}
        """sysid -> (PX4 main mode, sub mode) as they changed."""
        self.speeds: dict[int, list[tuple[tuple[int, int], float]]] = {}
        """sysid -> (mode then, horizontal speed m/s) per LOCAL_POSITION_NED."""

    def run(self) -> None:
        mav = m2.MAVLink(None, 254, 190)
        hello = m2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)
        last = 0.0
        while not self.stop.is_set():
            if time.monotonic() - last > 0.5:
                for t in self.targets:
                    self.sock.sendto(hello, t)
                last = time.monotonic()
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for msg in mav.parse_buffer(data) or []:
                sysid = msg.get_srcSystem()
                modes = self.modes.setdefault(sysid, [])
                if msg.get_type() == "HEARTBEAT":
                    mode = ((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF)
                    if not modes or modes[-1] != mode:
                        modes.append(mode)
                elif msg.get_type() == "LOCAL_POSITION_NED" and modes:
                    speed = float(np.hypot(msg.vx, msg.vy))
                    self.speeds.setdefault(sysid, []).append((modes[-1], speed))


@REALTIME
def test_two_vehicles_below_the_hold_separation_hold_the_fleet_then_land_it(tmp_path):
    """square_swap's vehicles pass 2.26 m apart; with mission.hold_separation_m = 2.3 that is a
    breach: gcs run says so, switches every vehicle to the autopilot's Hold, where it brakes
    and stays, lands them all after the mission's hold time, and the flight is aborted. (The
    keep-apart barrier, off here, would have kept them min_separation_m + 0.1 m apart.)"""
    m = tmp_path / "tight.toml"
    m.write_text(
        (CONFIGS / "square_swap.toml")
        .read_text()
        .replace(
            "[mission]\n",
            "[mission]\nmin_separation_m = 2.5\nhold_separation_m = 2.3\nkeep_apart_m = 0\n",
        )
    )
    ports = port_args()
    listener = GcsLinkListener(int(ports[ports.index("--sim-gcs-port-base") + 1]), range(4))
    listener.start()
    try:
        s = gcs_run(m, tmp_path / "run", "--count", "4", *ports)
    finally:
        listener.stop.set()
        listener.join(timeout=5)
    err = s["_stderr"]
    assert s["_rc"] == 1 and s["status"] == "aborted", err[-2000:]
    held = s["fleet_held"]
    assert held["distance_m"] < 2.3 and held["limit_m"] == 2.3 and len(held["pair"]) == 2
    assert s["reason"].startswith(f"separation: vehicles {held['pair'][0]} and {held['pair'][1]}")
    assert s["reason"].endswith("below mission.hold_separation_m = 2.3: holding the fleet")
    assert f"gcs run: {s['reason']}" in err
    assert s["landed_at_exit"] == {"A": True, "B": True, "C": True, "D": True}
    offboard, hold, land = (6, 0), (4, 3), (4, 6)
    for sysid in (1, 2, 3, 4):
        modes = listener.modes[sysid]  # it boots in Hold (AUTO.LOITER), as PX4 does
        assert offboard in modes and modes[modes.index(offboard) :] == [offboard, hold, land]
        # in Hold it braked and stood: the last samples before the landing
        in_hold = [v for mode, v in listener.speeds[sysid] if mode == hold]
        assert in_hold and max(in_hold[-5:]) < 0.2, in_hold


@REALTIME
def test_simulators_land_and_end_when_their_ground_service_is_killed(tmp_path):
    """kill -9 of gcs run mid-mission: the simulators it started fall back on PX4's offboard
    failsafe (Hold, then Land after SIM_OBL_LAND_T 10 s), disarm on the ground and then end,
    instead of living on as orphans that hold their ports."""
    out = tmp_path / "run"
    proc = start_gcs_run(CONFIGS / "square_swap.toml", out, "--count", "2", *port_args())
    sims: list[int] = []
    try:
        wait_for_log(out, proc=proc)
        sims = list(spawned_simulators(out))
        assert len(sims) == 2, sims  # --count 2: two simulator processes
        time.sleep(2.0)
        proc.kill()
        proc.wait()
        killed = time.monotonic()
        while any(_running(p) for p in sims) and time.monotonic() - killed < 45.0:
            time.sleep(0.5)
        took = time.monotonic() - killed
        assert not any(_running(p) for p in sims), f"simulators still running after {took:.0f} s"
        assert took < 30.0, took
        for log in (out / "vehicles").glob("instance*.log"):
            text = log.read_text()
            assert "exiting without the process that started it: every vehicle disarmed" in text
        # the logs of the killed service: log.csv flushed within a second, flight.mcap's
        # chunks but the one it was writing
        rows = log_rows(out / "log.csv")["A"]
        counts, _ = read_truncated(out / MCAP_NAME)
        kept = counts["/vehicles/A"]
        assert kept > 0 and abs(counts["/tf"] - kept) <= 1, counts
        lost_s = (len(rows) - kept) / 100.0  # control steps at 100 Hz
        assert lost_s < 1.5, (len(rows), kept)
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in sims:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p, signal.SIGKILL)


@pytest.mark.parametrize("held", ["vehicle", "ground", "zenoh"])
@REALTIME_B
def test_run_refuses_at_once_a_port_that_another_program_holds(tmp_path, held):
    """A leftover simulator (or anything else) on a simulator's port would answer in place of
    the one gcs run starts; on the ground's port the link cannot open, on a zenoh port the
    session cannot listen (that was a traceback after the simulators had started): one line,
    exit 3, naming the vehicle and the port, and no simulator started."""
    ports = port_args()
    port = int(ports[{"vehicle": 3, "ground": 1, "zenoh": 5}[held]]) + 1  # vehicle B, instance 1
    tcp = held == "zenoh"
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM if tcp else socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", port))
    if tcp:
        holder.listen()
    try:
        r = gcs_cli("run", CONFIGS / "square_swap.toml", "--out", tmp_path / "run", *ports)
    finally:
        holder.close()
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    proto = "tcp" if tcp else "udp"
    assert lines[0].startswith("gcs run: ") and f"{proto} 127.0.0.1:{port}" in lines[0]
    expect = {
        "vehicle": "B (instance 1)",
        "ground": "B: cannot bind",
        "zenoh": "B's zenoh session (instance 1)",
    }[held]
    assert expect in lines[0], lines[0]
    assert not (tmp_path / "run" / "vehicles").exists()  # nothing was started


@REALTIME_B
def test_a_live_view_port_in_use_is_one_line_before_anything_starts(tmp_path):
    port = free_port_block(1, socket.SOCK_STREAM)
    holder = socket.socket()
    holder.bind(("127.0.0.1", port))
    holder.listen()
    try:
        r = gcs_cli(
            "run", CONFIGS / "square_swap.toml", "--out", tmp_path / "run",
            "--foxglove", port, *port_args(),
        )  # fmt: skip
    finally:
        holder.close()
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"gcs run: cannot serve Foxglove on 127.0.0.1:{port}: "), lines
    assert not (tmp_path / "run" / "vehicles").exists()  # nothing was started
    assert not (tmp_path / "run" / MCAP_NAME).exists()


@REALTIME
def test_two_shards_coordinate_over_zenoh_only(tmp_path):
    sa, sb = fly_shards(tmp_path, ["--count", "2", *port_args()], [], [])
    assert_they_waited_for_b(sa, sb)


def vehicle_argv(m: Any, v: Any, cfg_dir: Path, gbase: int, vbase: int) -> list[str]:
    """The command line of one mission vehicle's own vehicle-sim process."""
    cfg = cfg_dir / f"{v.name}.toml"
    cfg.write_text(config_toml(m, [v]))
    # gcs run's own command line, without a GCS link (its fixed default port would be shared)
    layout = Ports(gbase, vbase, sim_gcs_base=0)
    return [*vehicle_sim_argv(v.instance, 1, layout), "--config", str(cfg)]


def fly_and_act_on_c(
    tmp_path: Path, act: Any, *extra: str, after: Any = None
) -> tuple[dict[str, Any], str]:
    """square_swap with one vehicle-sim process per vehicle; ``act(procs, argv)`` runs three
    seconds into the coordinated phase, ``after(gbase, vbase)`` once gcs run has exited and
    before the simulators are stopped. Returns the summary and gcs run's stderr. Without the
    fleet hold, as act_mid_flight."""
    m = load_mission(CONFIGS / "square_swap.toml")
    ports = port_args()
    gbase, vbase = int(ports[1]), int(ports[3])
    vdir = tmp_path / "vehicles"
    vdir.mkdir()
    argv = {v.name: vehicle_argv(m, v, vdir, gbase, vbase) for v in m.vehicles}
    procs = {
        n: subprocess.Popen(a, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for n, a in argv.items()
    }
    run = start_gcs_run(
        square_swap_without_hold(tmp_path), tmp_path / "run", "--no-spawn", *extra, *ports
    )
    try:
        wait_for_log(tmp_path / "run")
        time.sleep(3.0)
        act(procs, argv)
        _, err = run.communicate(timeout=150)
        if after is not None:
            after(gbase, vbase)
        return json.loads((tmp_path / "run" / "summary.json").read_text()), err
    finally:
        if run.poll() is None:
            run.kill()
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()


def assert_completed_but_for(s: dict[str, Any], name: str, err: str) -> None:
    """The rest completed; the only limits crossed are near approaches of ``name``, left at
    its last known position on a circle that the others still fly (gcs.summary)."""
    assert s["status"] == ("degraded" if s["warnings"] else "completed"), err[-2000:]
    for w in s["warnings"]:
        pair = w.split(" came within ")[0]
        assert pair.startswith("vehicles ") and name in pair.split()[1:], w


@REALTIME
def test_killed_vehicle_is_detected_and_the_rest_complete(tmp_path):
    def kill_c(procs, argv):
        procs["C"].send_signal(signal.SIGKILL)

    s, err = fly_and_act_on_c(tmp_path, kill_c, "--vehicle-timeout-s", "1.0")
    assert "C" in s["vehicles_lost"] and list(s["vehicles_lost"]) == ["C"], s["vehicles_lost"]
    assert_completed_but_for(s, "C", err)
    assert "lost" in s["vehicles"]["C"]
    for name in ("A", "B", "D"):
        assert s["vehicles"][name]["final_position_error_m"] < 0.05
    assert s["figures_over"] == ["A", "B", "D"] and s["arrival_spread_s"] < 0.1
    assert "gcs run: vehicle C lost" in err


@REALTIME
def test_restarted_vehicle_is_reported_and_held_not_flown_again(tmp_path):
    """C's simulator is killed and started again mid-mission (same instance, same ports): the
    service sees its boot time go back, reports it, keeps it out of the graph and never arms
    or steers it again; the rest finish."""
    restarted: dict[str, Any] = {}

    def restart_c(procs, argv):
        procs["C"].send_signal(signal.SIGKILL)
        procs["C"].wait()
        procs["C"] = restarted["C"] = subprocess.Popen(
            argv["C"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )

    seen: dict[str, Any] = {}

    def ask_c(gbase: int, vbase: int) -> None:
        """The restarted simulator, asked directly after the run."""
        from tests.mavclient import GroundLink

        seen["alive"] = restarted["C"].poll() is None
        inst = load_mission(CONFIGS / "square_swap.toml").vehicles[2].instance
        g = GroundLink(gbase + inst, vbase + inst)
        try:
            seen["hb"] = g.wait_for("HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == inst + 1)
            seen["ess"] = g.wait_for("EXTENDED_SYS_STATE", 5.0)
        finally:
            g.close()

    # a vehicle timeout longer than the restart: seen as a restart, not first as a loss
    s, err = fly_and_act_on_c(tmp_path, restart_c, "--vehicle-timeout-s", "6.0", after=ask_c)
    assert_completed_but_for(s, "C", err)
    assert list(s["vehicles_held"]) == ["C"], s["vehicles_held"]
    assert "restarted" in s["vehicles_held"]["C"] and "held" in s["vehicles"]["C"]
    assert "gcs run: vehicle C held out of the coordinated phase" in err
    for name in ("A", "B", "D"):
        assert s["vehicles"][name]["final_position_error_m"] < 0.05
    assert s["figures_over"] == ["A", "B", "D"] and s["arrival_spread_s"] < 0.1
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    c_phases = [ln.split(",")[2] for ln in log[1:] if ln.split(",")[1] == "C"]
    k = c_phases.index("held")
    assert set(c_phases[k:]) == {"held"}  # once held, never back in the coordinated phase
    # still disarmed on the ground: nobody armed or flew it after its restart
    assert seen["alive"]
    assert not seen["hb"].base_mode & 128
    assert seen["ess"].landed_state == 1  # MAV_LANDED_STATE_ON_GROUND


@REALTIME
def test_vehicle_that_answers_again_after_its_loss_is_held(tmp_path):
    """C's simulator is frozen for 3 s (SIGSTOP) and then goes on: the service declares it
    lost, and when it answers again it is reported and held, not taken back into the graph."""

    def freeze_c(procs, argv):
        procs["C"].send_signal(signal.SIGSTOP)
        time.sleep(3.0)
        procs["C"].send_signal(signal.SIGCONT)

    s, err = fly_and_act_on_c(tmp_path, freeze_c, "--vehicle-timeout-s", "1.0")
    assert_completed_but_for(s, "C", err)
    assert list(s["vehicles_lost"]) == ["C"] and list(s["vehicles_held"]) == ["C"], err[-2000:]
    assert "answered again" in s["vehicles_held"]["C"]
    assert "gcs run: vehicle C lost" in err and "vehicle C held" in err
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    c_phases = [ln.split(",")[2] for ln in log[1:] if ln.split(",")[1] == "C"]
    k = c_phases.index("held")
    assert "lost" in c_phases[:k] and set(c_phases[k:]) == {"held"}
    for name in ("A", "B", "D"):
        assert s["vehicles"][name]["final_position_error_m"] < 0.05


@REALTIME
def test_ctrl_c_lands_the_fleet_before_exiting(tmp_path):
    out = tmp_path / "run"
    p = start_gcs_run(CONFIGS / "square_swap.toml", out, "--count", "4", *port_args())
    try:
        wait_for_log(out, proc=p)
        time.sleep(2.0)
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    s = json.loads((out / "summary.json").read_text())
    assert p.returncode == 1
    assert s["status"] == "aborted" and s["reason"] == "interrupted"
    assert s["landed_at_exit"] == {"A": True, "B": True, "C": True, "D": True}


TWO = """
[mission]
name = "two"
duration_s = 5.0
hold_s = 0.5

[[vehicles]]
name = "A"
initial_position_m = [0.0, 0.0, 0.0]
path = { kind = "line", from_m = [0, 0, 1.0], to_m = [3, 0, 1.0] }

[[vehicles]]
name = "B"
initial_position_m = [0.0, 3.0, 0.0]
path = { kind = "line", from_m = [0, 3, 1.0], to_m = [3, 3, 1.0] }
"""


@REALTIME
def test_px4_style_local_frames_need_align_origins(tmp_path):
    """PX4 SITL starts every instance's local frame at its spawn point: B reports (0, 0, 0)
    although the mission has it 3 m north. gcs run refuses that unless told to align."""
    mission = tmp_path / "two.toml"
    mission.write_text(TWO)
    ports = port_args()
    gbase, vbase = int(ports[1]), int(ports[3])
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "vehicle_sim",
                "--instance",
                str(i),
                "--autopilot",
                "ideal",
                "--estimator",
                "truth",
                "--bind-port",
                str(vbase + i),
                "--remote-port",
                str(gbase + i),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for i in range(2)
    ]
    try:
        r = gcs_cli(
            "run",
            str(mission),
            "--no-spawn",
            "--quiet",
            "--out",
            str(tmp_path / "refused"),
            *ports,
            timeout=60,
        )
        assert r.returncode == 3
        assert "B (3.00 m)" in r.stderr and "--align-origins" in r.stderr
        assert r.stderr.strip().count("\n") == 0
        s = gcs_run(mission, tmp_path / "aligned", "--no-spawn", "--align-origins", *ports)
        assert s["_rc"] == 0, s["_stderr"][-2000:]
        assert s["status"] == "completed"
        assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())
        assert s["min_separation_m"] > 2.9  # flown in the mission frame: 3 m apart
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=10)


@REALTIME
def test_repeat_flies_the_mission_again_in_one_process_and_prints_its_resources(tmp_path):
    """--repeat (the soak's entry point): each run in its own folder, the counts printed."""
    mission = tmp_path / "two.toml"
    mission.write_text(TWO)
    out = tmp_path / "rep"
    r = gcs_cli(
        "run",
        str(mission),
        "--out",
        str(out),
        "--quiet",
        "--repeat",
        "2",
        *port_args(),
        timeout=200,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    for k in ("01", "02"):
        assert json.loads((out / k / "summary.json").read_text())["status"] == "completed"
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("resources ")]
    assert [ln.split(":")[0] for ln in lines] == [
        "resources before run 1",
        "resources after run 1",
        "resources after run 2",
    ]
    assert all("child processes 0" in ln and "python blocks" in ln for ln in lines)
    bad = gcs_cli("run", str(mission), "--repeat", "0", timeout=60)
    assert bad.returncode == 2 and "--repeat: must be at least 1 (got 0)" in bad.stderr


@pytest.mark.skipif(cpu_quota.unavailable() is not None, reason=str(cpu_quota.unavailable()))
@REALTIME
def test_the_first_flight_completes_inside_a_one_core_cpu_quota(tmp_path):
    """The README's first command as it stands (its own vehicle-sim, default --count), held to
    one core of this 2-core machine with everything it starts: completed, fewer than 2 % of
    the control periods missed, never closer than 1.5 m."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "gcs", "run", str(CONFIGS / "square_swap.toml"), "--out"]
    with cpu_quota.CpuQuota(1.0) as q:
        proc = q.popen([*argv, str(out), "--quiet", *port_args()], stderr=subprocess.PIPE)
        _, err = proc.communicate(timeout=200)
        throttled = q.throttled_s()
    s = json.loads((out / "summary.json").read_text())
    steps = s["control"]["steps"]
    assert s["status"] == "completed", (s["status"], err[-2000:])
    assert s["control"]["deadline_misses"] < 0.02 * steps, (s["control"], throttled)
    assert s["min_separation_m"] >= 1.5


@REALTIME_B
def test_a_machine_that_misses_the_real_time_limits_is_refused_before_t0_and_lands(tmp_path):
    """The pre-flight gate on real processes: a [realtime] limit no machine meets (1 us of
    tick lateness) stands in for a machine too slow; the fleet takes off and hovers, is refused
    at t = 0 with one line naming the figure, its limit and the cure, holds and lands."""
    m = tmp_path / "strict.toml"
    m.write_text(
        (CONFIGS / "square_swap.toml").read_text()
        # the lateness alone judged first (a busy machine's misses would be named before it)
        + "\n[realtime]\nmax_tick_lateness_p95_ms = 0.001\nmax_deadline_miss_fraction = 1.0\n"
    )
    s = gcs_run(m, tmp_path / "run", *port_args())
    assert s["_rc"] == 1 and s["status"] == "refused"
    lines = [ln for ln in s["_stderr"].splitlines() if "refused before t = 0" in ln]
    assert len(lines) == 1 and "(limit 0.001 ms)" in lines[0] and "the cure:" in lines[0]
    pre = s["realtime"]["preflight"]
    assert pre["periods"] > 100 and pre["refused"] in lines[0]
    assert all(r > 0.5 for r in pre["odometry_rate_fraction"].values())
    assert all(s["landed_at_exit"].values())
    log = read_log(tmp_path / "run" / "log.csv")
    assert not np.any(log.phase == "coordinated")  # never started
