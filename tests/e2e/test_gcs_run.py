"""``gcs run`` end to end on loopback: real vehicle-sim processes, real UDP MAVLink, real zenoh
sessions. Timing figures (latency, deadline misses) are reported in the summary, not asserted:
these machines are shared and noisy."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.flightlog import FlightLog, read_log
from gcs.netutil import free_port_block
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
from tests.helpers import (
    CONFIGS,
    NO_FLIGHT,
    REALTIME,
    REALTIME_B,
    TWO,
    check_figures,
    gcs_cli,
    gcs_run,
    port_args,
    start_gcs_run,
    wait_for_log,
)
from tests.netns import namespaces_unavailable
from tests.shards import assert_they_waited_for_b, fly_shards

pytestmark = [pytest.mark.timeout(240), pytest.mark.slow]
# each flight: REALTIME or REALTIME_B; a refusal before anything starts: NO_FLIGHT


def min_coordinated_z(log: FlightLog) -> float:
    """Lowest height of any vehicle in the coordinated phase, m."""
    return float(np.min(log.num["z"][log.phase == "coordinated"]))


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
def test_run_through_half_loss_200_ms_delay_and_a_session_restart(tmp_path):
    """square_swap_faults: 50 % loss, 200 ms delay, the dropouts, and C's zenoh session really
    closed at t = 4 s and opened again at t = 6 s. The fleet still arrives together (the
    consensus gains follow the age of the gamma), a little less tightly than on a clean net."""
    s = gcs_run(CONFIGS / "square_swap_faults.toml", tmp_path / "run", "--count", "4", *port_args())
    assert s["_rc"] == 0, (s["status"], s["warnings"], s["_stderr"][-2000:])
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
def test_kill_9_of_the_service_lands_the_vehicles_ends_the_simulators_and_keeps_its_logs(
    tmp_path,
):
    """kill -9 of gcs run mid-mission (no landing, no summary, no goodbye): every vehicle
    leaves OFFBOARD after COM_OF_LOSS_T for Hold, lands after SIM_OBL_LAND_T 10 s and
    disarms (PX4's offboard failsafe, seen on the ground ports that are free now); the
    simulators it started then end instead of living on as orphans that hold their ports;
    log.csv was flushed within a second and flight.mcap keeps its chunks but the last."""
    from tests.mavclient import GroundLink

    ports = port_args()
    gbase, vbase = int(ports[1]), int(ports[3])
    out = tmp_path / "run"
    proc = start_gcs_run(CONFIGS / "square_swap.toml", out, "--count", "2", *ports)
    sims: list[int] = []
    links: list[GroundLink] = []
    try:
        wait_for_log(out, proc=proc)
        sims = list(spawned_simulators(out))
        assert len(sims) == 2, sims  # --count 2: two simulator processes
        time.sleep(1.5)
        proc.kill()
        proc.wait()
        killed = time.monotonic()
        links = [GroundLink(gbase + i, vbase + i) for i in range(4)]
        modes: list[list[tuple[float, int]]] = [[] for _ in links]
        landed = [False] * 4
        while time.monotonic() < killed + 40 and not all(landed):
            for i, g in enumerate(links):
                for msg in g.poll(0.05):
                    if msg.get_type() == "HEARTBEAT":
                        main, sub = (msg.custom_mode >> 16) & 0xFF, msg.custom_mode >> 24
                        modes[i].append((time.monotonic() - killed, main * 10 + sub))
                        if not msg.base_mode & 128 and (main, sub) == (4, 6):
                            landed[i] = True
        assert all(landed), modes
        for seq in modes:
            kinds = [k for _, k in seq]
            assert 43 in kinds and 46 in kinds  # AUTO.LOITER (Hold), then AUTO.LAND
            assert next(t for t, k in seq if k == 43) < 1.0 + 1.2  # COM_OF_LOSS_T = 1 s
        while any(_running(p) for p in sims) and time.monotonic() - killed < 45.0:
            time.sleep(0.5)
        took = time.monotonic() - killed
        assert not any(_running(p) for p in sims), f"simulators still running after {took:.0f} s"
        assert took < 30.0, took
        for log in (out / "vehicles").glob("instance*.log"):
            text = log.read_text()
            assert "exiting without the process that started it: every vehicle disarmed" in text
        assert not (out / "summary.json").exists()
        rows = log_rows(out / "log.csv")["A"]
        counts, _ = read_truncated(out / MCAP_NAME)
        kept = counts["/vehicles/A"]
        assert kept > 0 and abs(counts["/tf"] - kept) <= 1, counts
        assert (len(rows) - kept) / 100.0 < 1.5, (len(rows), kept)  # steps at 100 Hz
        log = read_log(out / "log.csv")
        assert len(log.t) > 100 and "coordinated" in set(log.phase.ravel())
    finally:
        for g in links:
            g.close()
        if proc.poll() is None:
            proc.kill()
        for p in sims:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p, signal.SIGKILL)


@pytest.mark.parametrize("held", ["vehicle", "ground", "zenoh"])
@NO_FLIGHT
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


@NO_FLIGHT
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


@pytest.mark.skipif(
    namespaces_unavailable() is None,
    reason="tests/e2e/test_shards_netns.py flies these shards on two hosts, through a router",
)
@REALTIME
def test_two_shards_coordinate_over_zenoh_only(tmp_path):
    """Where no network namespaces can be made (no root): the two shards on loopback."""
    sa, sb = fly_shards(tmp_path, ["--count", "2", *port_args()], [], [])
    assert_they_waited_for_b(sa, sb)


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


@REALTIME_B  # two vehicles of one simulator process: light enough beside a REALTIME fleet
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
