"""gcs run --fleet: vehicles reached over MAVLink endpoints of every kind, as real fleets are
(a telemetry radio's serial port carrying several system ids, vehicles on WiFi that send first
to the ground's one UDP port), with vehicle-sim processes started by the test on those links."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs.check import mission_signing_key
from gcs.mavlink.signing import KEY_ENV
from gcs.mission import Mission, load_mission
from gcs.netutil import free_port_block
from gcs.processes import end_processes
from gcs.run.ports import Ports
from gcs.run.spawn import group_args
from tests.helpers import (
    CONFIGS,
    NO_FLIGHT,
    REALTIME,
    REALTIME_B,
    TWO_TRUE_STATE,
    check_figures,
    fleet_toml,
    gcs_cli,
    gcs_run,
    log_tails,
    port_args,
    signed,
    skip_without_cores,
)
from tests.serial_link import PtyCable

pytestmark = [pytest.mark.timeout(240), pytest.mark.slow]


@contextlib.contextmanager
def vehicle_sims(
    m: Mission, groups: list[list[str]], links: list[str], out: Path, *extra: str
) -> Iterator[list[subprocess.Popen[bytes]]]:
    """One vehicle-sim process per group of the mission's vehicles, each on its link (a
    vehicle-sim as gcs run would start it, but on --link instead of PX4's UDP ports; the
    mission's key in its environment, as gcs run hands it over)."""
    by_name = {v.name: v for v in m.vehicles}
    key = mission_signing_key(m)
    env = dict(os.environ)
    key_args: list[str] = []
    if key is not None:
        env[KEY_ENV] = key.hex()
        key_args = ["--signing-key-env", KEY_ENV]
    out.mkdir(parents=True, exist_ok=True)
    procs = []
    try:
        for names, link in zip(groups, links, strict=True):
            group = [by_name[n] for n in names]
            args = group_args(m, group, Ports(sim_gcs_base=0), out)
            log = open(out / f"{names[0]}.log", "wb")  # noqa: SIM115 (closed with the process)
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "vehicle_sim", *args, "--link", link, *key_args, *extra],
                    stderr=log,
                    env=env,
                )
            )
            log.close()
        yield procs
    except AssertionError as exc:
        # what the simulators said (their report comes at their exit), beside the failure
        end_processes(procs)
        raise AssertionError("\n".join([str(exc), *log_tails(out, 1500)])) from exc
    finally:
        end_processes(procs)


def run_fleet(
    mission: Path, fleet: Path, out: Path, *extra: str
) -> subprocess.CompletedProcess[str]:
    """``gcs run MISSION --fleet FLEET`` as a process (quiet), on free ports."""
    return gcs_cli(
        "run", mission, "--fleet", fleet, "--out", out, "--quiet", *extra, *port_args(), timeout=120
    )


@REALTIME
@pytest.mark.heavy_fleet  # four vehicles, their radios' pump and the service at SCHED_FIFO:
# with a two-vehicle flight beside it on a slow day, a CPU's real-time budget ran out (the
# kernel's RT throttling) and the gate measured D's round trip past 90 ms (5.5 ms alone)
def test_square_swap_over_two_serial_radios_of_two_vehicles_each(tmp_path):
    """Two pty cables at 921,600 baud, each carrying two system ids (A, B on one; C, D on the
    other), one vehicle-sim process at the far end of each: the paper's figures, as over UDP;
    every frame reached its own vehicle. Signed: a serial link leaves the host (a radio), and
    gcs run refuses it without a key."""
    mission_file = signed(CONFIGS / "square_swap.toml", tmp_path)
    m = load_mission(mission_file)
    with PtyCable() as radio1, PtyCable() as radio2:
        fleet = tmp_path / "fleet.toml"
        fleet.write_text(
            fleet_toml(
                [
                    ("A", radio1.url(0), 1),
                    ("B", radio1.url(0), 2),
                    ("C", radio2.url(0), 3),
                    ("D", radio2.url(0), 4),
                ]
            )
        )
        sims = [["A", "B"], ["C", "D"]]
        with vehicle_sims(m, sims, [radio1.url(1), radio2.url(1)], tmp_path / "sims"):
            s = gcs_run(mission_file, tmp_path / "run", "--fleet", str(fleet), *port_args())
        carried = radio1.bytes[1] + radio2.bytes[1]  # from the vehicles' ends
    assert s["_rc"] == 0, (s["status"], s["warnings"], s["_stderr"][-2000:])
    check_figures(s)
    links = {ln["endpoint"]: ln for ln in s["mavlink_links"]}
    assert set(links) == {radio1.url(0), radio2.url(0)}
    for ln in links.values():
        # the vehicles stream before the ground opens its port: at most the torn frame it
        # finds waiting there (measured 0 and 14 bytes)
        assert len(ln["vehicles"]) == 2 and ln["skipped_bytes"] < 280 and ln["dropped_out"] == 0
        assert ln["frames_in"] > 2000 and ln["frames_out"] > 2000
    # what the cables carried from the vehicles reached the ground, but for what they sent
    # before its ports opened and after they closed (the simulators outlive the run)
    got = sum(links[r.url(0)]["bytes_in"] for r in (radio1, radio2))
    assert 0.95 * carried < got <= carried
    for v in s["vehicles"].values():
        assert "message from another system" not in v["mavlink_rejected"]


@NO_FLIGHT
def test_a_vehicle_of_another_autopilot_or_firmware_is_refused_before_take_off(tmp_path):
    """The fleet file says ArduPilot, or PX4 1.15; vehicle-sim's heartbeat says PX4, its
    AUTOPILOT_VERSION 1.16.0: refused at start-up with one line each time, nothing armed;
    with "1.16" it is not refused there."""
    mission_file = tmp_path / "two.toml"
    mission_file.write_text(TWO_TRUE_STATE)
    mission_file = signed(mission_file, tmp_path)
    m = load_mission(mission_file)
    cases = [
        ("ardupilot", None, "A: its HEARTBEAT says autopilot 12 (px4), the fleet file says 3"),
        ("px4", "1.15", "A: its AUTOPILOT_VERSION says firmware 1.16.0, the fleet file says 1.15"),
    ]
    with PtyCable() as radio:
        entries = [("A", radio.url(0), 1), ("B", radio.url(0), 2)]
        with vehicle_sims(m, [["A", "B"]], [radio.url(1)], tmp_path / "sims"):
            for k, (autopilot, firmware, said) in enumerate(cases):
                fleet = tmp_path / f"fleet{k}.toml"
                text = fleet_toml(entries, autopilot)
                if firmware is not None:
                    text = text.replace("sysid = ", f'firmware = "{firmware}"\nsysid = ')
                fleet.write_text(text)
                r = run_fleet(mission_file, fleet, tmp_path / f"run{k}")
                assert r.returncode == 3 and said in r.stderr, r.stderr
                assert "arm" not in r.stderr.lower(), r.stderr


@NO_FLIGHT
def test_a_vehicle_that_does_not_sign_is_refused_with_why_before_take_off(tmp_path):
    """The mission signs; the vehicle has no key (as PX4 v1.16, which has no MAVLink signing):
    its heartbeats, allowed unsigned, come, the rest is rejected; gcs run says so in one line
    and arms nothing, rather than waiting out a parameter read."""
    plain = tmp_path / "two.toml"
    plain.write_text(TWO_TRUE_STATE)
    mission_file = signed(plain, tmp_path)
    with PtyCable() as radio:
        entries = [("A", radio.url(0), 1), ("B", radio.url(0), 2)]
        with vehicle_sims(load_mission(plain), [["A", "B"]], [radio.url(1)], tmp_path / "sims"):
            fleet = tmp_path / "fleet.toml"
            fleet.write_text(fleet_toml(entries))
            r = run_fleet(mission_file, fleet, tmp_path / "run")
    assert r.returncode == 3, r.stderr
    assert "its MAVLink comes unsigned (" in r.stderr and "PX4 v1.16 has no MAVLink" in r.stderr
    assert "arm" not in r.stderr.lower(), r.stderr


@NO_FLIGHT
def test_a_vehicle_on_another_link_than_the_fleet_file_says_is_named_with_where_it_was_heard(
    tmp_path,
):
    """B's vehicle-sim is on the first radio, the fleet file puts B on the second: the start
    fails in one line that says where B's system id was heard instead."""
    mission_file = tmp_path / "two.toml"
    mission_file.write_text(TWO_TRUE_STATE)
    mission_file = signed(mission_file, tmp_path)
    m = load_mission(mission_file)
    with PtyCable() as radio1, PtyCable() as radio2:
        fleet = tmp_path / "fleet.toml"
        fleet.write_text(fleet_toml([("A", radio1.url(0), 1), ("B", radio2.url(0), 2)]))
        with vehicle_sims(m, [["A", "B"]], [radio1.url(1)], tmp_path / "sims"):
            r = run_fleet(mission_file, fleet, tmp_path / "run", "--heartbeat-timeout-s", "3")
    assert r.returncode == 3, r.stderr
    assert f"from B (sysid 2 on {radio2.url(0)}, but heard on {radio1.url(0)})" in r.stderr, (
        r.stderr
    )


def _two_at(rate_hz: float, tmp_path: Path) -> Path:
    """The two-vehicle mission at a control rate, signed."""
    f = tmp_path / f"two_{rate_hz:g}.toml"
    f.write_text(
        TWO_TRUE_STATE.replace("[mission]\n", f"[mission]\ncontrol_rate_hz = {rate_hz:g}\n", 1)
    )
    return signed(f, tmp_path)


@REALTIME_B  # two vehicles: light enough beside a REALTIME fleet
def test_radios_of_115200_baud_refuse_100_hz_and_fly_the_20_hz_their_budget_allows(tmp_path):
    """One 115,200-baud radio per vehicle (pty cables that carry baud / 10 bytes a second each
    way and drop what does not fit, vehicle-sim sending at most PX4's baud / 20): at 100 Hz
    the link budget refuses before anything starts and names the rate that fits, 20 Hz with
    ODOMETRY at 20 Hz; at that rate the mission flies, ODOMETRY at the rate asked, nothing
    dropped on the way."""
    with PtyCable(115200) as radio1, PtyCable(115200) as radio2:
        fleet = tmp_path / "fleet.toml"
        entries = [("A", radio1.url(0), 1), ("B", radio2.url(0), 2)]
        fleet.write_text(fleet_toml(entries))
        fast = _two_at(100, tmp_path)
        r = gcs_cli("run", fast, "--fleet", fleet, "--out", tmp_path / "fast", "--quiet")
        assert r.returncode == 2 and not (tmp_path / "fast").exists(), r.stderr
        (line,) = r.stderr.strip().splitlines()
        assert f"{fleet}: vehicles[0].endpoint: {radio1.url(0)} carries 11,520 B/s" in line
        assert "20 Hz would with ODOMETRY at that rate too" in line
        fleet.write_text(fleet_toml(entries).replace("sysid = ", "odometry_hz = 20\nsysid = "))
        slow = _two_at(20, tmp_path)
        m = load_mission(slow)
        with vehicle_sims(m, [["A"], ["B"]], [radio1.url(1), radio2.url(1)], tmp_path / "sims"):
            s = gcs_run(slow, tmp_path / "run", "--fleet", str(fleet), *port_args())
        dropped = radio1.dropped + radio2.dropped
    assert s["_rc"] == 0, (s["status"], s["warnings"], s["_stderr"][-2000:])
    # measured: arrival spread 0.05 s (three runs), final errors 0.04-0.18 m, one sample at
    # the end of the hold at 20 Hz through a radio whose command latency is 40 ms (p50),
    # against under 0.05 s and 0.01 m at 100 Hz over UDP
    assert s["status"] == "completed" and not s["warnings"]
    assert s["arrival_spread_s"] < 0.2 and s["min_separation_m"] > 2.0
    assert all(v["final_position_error_m"] < 0.25 for v in s["vehicles"].values())
    pre = s["realtime"]["preflight"]
    assert all(f > 0.9 for f in pre["odometry_rate_fraction"].values()), pre
    assert dropped == [0, 0, 0, 0]
    for ln in s["mavlink_links"]:
        assert ln["bytes_in"] / s["wall_time_s"] < 115200 / 20  # PX4's data rate, not more


@REALTIME_B  # two vehicles: light enough beside a REALTIME fleet
def test_fleet_discover_finds_the_simulators_and_gcs_run_flies_the_fleet_file_it_wrote(tmp_path):
    """Two vehicles whose GCS links send to one ground port (as PX4 on WiFi sends to 14550):
    gcs fleet discover lists them (PX4, v1.16.0, their mode, position and battery) and writes
    a fleet file named after the mission's vehicles; gcs run --fleet flies it over udpin."""
    mission_file = tmp_path / "two.toml"
    mission_file.write_text(TWO_TRUE_STATE)
    m = load_mission(mission_file)
    ground = free_port_block(1)
    ports = Ports(free_port_block(2), free_port_block(2), sim_gcs_base=free_port_block(2))
    args = group_args(m, list(m.vehicles), ports, tmp_path)
    cmd = [sys.executable, "-m", "vehicle_sim", *args, "--gcs-remote-port", str(ground)]
    sim = subprocess.Popen(cmd, stderr=subprocess.DEVNULL)
    try:
        fleet = tmp_path / "fleet.toml"
        url = f"udpin://127.0.0.1:{ground}"
        r = gcs_cli(
            "fleet",
            "discover",
            "--listen",
            url,
            "--seconds",
            "3",
            "--mission",
            mission_file,
            "--out",
            fleet,
        )
        assert r.returncode == 0, r.stderr
        rows = [ln for ln in r.stdout.splitlines() if ln.startswith(("| 1 ", "| 2 "))]
        assert len(rows) == 2 and all(
            f"| {url} |" in ln and "| px4 | 1.16.0 |" in ln for ln in rows
        )
        assert all("disarmed" in ln and "100 %" in ln for ln in rows), rows
        assert f"wrote {fleet}: A, B" in r.stdout
        s = gcs_run(mission_file, tmp_path / "run", "--fleet", str(fleet), *port_args())
    finally:
        end_processes([sim])
    assert s["_rc"] == 0, (s["status"], s["warnings"], s["_stderr"][-2000:])
    # the true state (TWO_TRUE_STATE): 0.00 s on loopback
    assert s["arrival_spread_s"] < 0.3 and s["min_separation_m"] > 2.0
    (link,) = s["mavlink_links"]
    assert link["endpoint"] == url and link["vehicles"] == ["A", "B"]


@REALTIME_B  # two vehicles: light enough beside a REALTIME fleet
def test_through_a_lossy_late_radio_the_fleet_flies_and_through_a_slower_one_it_is_refused(
    tmp_path,
):
    """vehicle-sim's API link impaired both ways as a radio would (loss, latency, jitter):
    at 10 % loss and 10-20 ms the two vehicles fly the mission; at 120 ms, past what the law
    holds (docs/results.md: the rate loop loses the attitude at 90 ms), the real-time gate
    measures the round trip (TIMESYNC) in the hover and refuses the coordinated phase, and the
    fleet lands instead of flying on 4 m off its paths."""
    two = tmp_path / "two.toml"
    two.write_text(TWO_TRUE_STATE)
    mission_file = signed(two, tmp_path)
    m = load_mission(mission_file)
    results = {}
    for name, impair in (
        ("lossy", ["--link-loss", "0.1", "--link-latency-ms", "10", "--link-jitter-ms", "10"]),
        ("late", ["--link-latency-ms", "120"]),
    ):
        with PtyCable() as radio:
            fleet = tmp_path / f"fleet_{name}.toml"
            fleet.write_text(fleet_toml([("A", radio.url(0), 1), ("B", radio.url(0), 2)]))
            sims = tmp_path / f"sims_{name}"
            with vehicle_sims(m, [["A", "B"]], [radio.url(1)], sims, *impair):
                out = tmp_path / name
                results[name] = gcs_run(
                    mission_file, out, "--fleet", str(fleet), *port_args(), logs=sims
                )
    lossy, late = results["lossy"], results["late"]
    sims = log_tails(tmp_path / "sims_lossy", 1500)
    assert lossy["_rc"] == 0, (lossy["status"], lossy["warnings"], lossy["_stderr"][-2000:], sims)
    # gcs sim gives this short mission 0.09 s on a clean link
    assert lossy["arrival_spread_s"] < 0.5 and lossy["min_separation_m"] > 2.0
    trips = lossy["realtime"]["preflight"]["round_trip_p95_ms"]
    assert all(20 < v < 90 for v in trips.values()), trips  # 2 x (10 + 0..10) ms
    # 120 ms each way: ODOMETRY arrives on time, 120 ms old (its age by arrival was 2 ms,
    # measured); without the round trip the fleet flew 4 m off its paths (aborted)
    assert late["_rc"] == 1 and late["status"] == "refused", late["_stderr"][-2000:]
    refused = late["realtime"]["preflight"]["refused"]
    # the round trip is measured past its limit; the line names the first figure over its
    # limit, which under CI's load was once ODOMETRY's age (117 ms) instead
    assert "(limit 90 ms)" in refused, refused
    assert all(v > 230 for v in late["realtime"]["preflight"]["round_trip_p95_ms"].values())
    assert late["landed_at_exit"] == {"A": True, "B": True}
    report = (tmp_path / "sims_lossy" / "A.log").read_text()
    assert "impaired link" in report and " lost 0," not in report.split("impaired link")[1]


@REALTIME
@pytest.mark.heavy_fleet  # two agents at the control rate, two simulators, their radios
def test_two_agents_onboard_fly_their_vehicles_and_meet_only_through_gamma(tmp_path):
    """gcs agent, one per vehicle, each with a serial link of its own to its autopilot (a
    vehicle-sim at the far end of a pty cable), as on two companion computers: each flies its
    vehicle, they start together (the shards' barrier) and coordinate through zenoh only; a
    mistake in an agent's command line is one line. Two companion computers' work: on the
    whole machine 17.8 CPU-s in 18.3 s, with its simulators (CI, 2026-12-25); inside a
    one-core quota both agents held the fleet for a late control loop."""
    two = tmp_path / "two.toml"
    two.write_text(TWO_TRUE_STATE)
    mission_file = signed(two, tmp_path)
    m = load_mission(mission_file)
    zenoh = str(free_port_block(2, socket.SOCK_STREAM))
    bad = gcs_cli("agent", mission_file, "--vehicle", "Q", "--link", "serial:///dev/x")
    assert bad.returncode == 2 and "--vehicle: is none of A, B (got 'Q')" in bad.stderr
    skip_without_cores(
        1.5, "two agents, their simulators and radios (two companion computers' work)"
    )
    with PtyCable() as radio_a, PtyCable() as radio_b:
        sims = [["A"], ["B"]]
        with vehicle_sims(m, sims, [radio_a.url(1), radio_b.url(1)], tmp_path / "sims"):
            agents = {
                name: subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "gcs",
                        "agent",
                        str(mission_file),
                        "--vehicle",
                        name,
                        "--link",
                        radio.url(0),
                        "--sysid",
                        str(k + 1),
                        "--zenoh-base-port",
                        zenoh,
                        "--out",
                        str(tmp_path / name),
                        "--quiet",
                    ],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                )
                for k, (name, radio) in enumerate((("A", radio_a), ("B", radio_b)))
            }
            said = {name: p.communicate(timeout=200) for name, p in agents.items()}
    codes = {name: p.returncode for name, p in agents.items()}
    assert codes == {"A": 0, "B": 0}, {n: s[1][-1500:] for n, s in said.items()}
    sa, sb = (json.loads((tmp_path / n / "summary.json").read_text()) for n in ("A", "B"))
    assert sa["shard"] == ["A"] and sb["shard"] == ["B"]
    assert sa["network"]["gamma_received"] > 0 and sb["network"]["gamma_received"] > 0
    arrivals = [s["vehicles"][n]["arrival_time_s"] for s, n in ((sa, "A"), (sb, "B"))]
    assert abs(arrivals[0] - arrivals[1]) < 0.3, arrivals  # gcs sim: 0.09 s
    assert sa["mavlink_links"][0]["endpoint"] == radio_a.url(0)


@REALTIME_B  # two vehicles: light enough beside a REALTIME fleet
def test_vehicles_at_their_own_addresses_send_first_to_one_ground_port(tmp_path, two_hosts):
    """As on WiFi: each vehicle on a host of its own (a network namespace with its own
    address), sending first to the ground's one udpin port; the ground answers each at its
    own address. Signed: off loopback gcs run refuses to fly without a key."""
    (ns_a, addr_a, gw_a), (ns_b, addr_b, gw_b) = two_hosts
    two = tmp_path / "two.toml"
    two.write_text(TWO_TRUE_STATE)
    mission_file = signed(two, tmp_path)
    m = load_mission(mission_file)
    port = free_port_block(1)
    fleet = tmp_path / "fleet.toml"
    url = f"udpin://0.0.0.0:{port}"
    fleet.write_text(fleet_toml([("A", url, 1), ("B", url, 2)]))
    key = mission_signing_key(m)
    assert key is not None
    env = {**os.environ, KEY_ENV: key.hex()}
    sims = []
    try:
        for k, (ns, gw) in enumerate(((ns_a, gw_a), (ns_b, gw_b))):
            v = m.vehicles[k]
            args = group_args(m, [v], Ports(sim_gcs_base=0), tmp_path)
            sims.append(
                subprocess.Popen(
                    [
                        "ip",
                        "netns",
                        "exec",
                        ns,
                        sys.executable,
                        "-m",
                        "vehicle_sim",
                        *args,
                        "--link",
                        f"udp://{gw}:{port}",
                        "--signing-key-env",
                        KEY_ENV,
                    ],
                    stderr=subprocess.DEVNULL,
                    env=env,
                )
            )
        s = gcs_run(mission_file, tmp_path / "run", "--fleet", str(fleet), *port_args())
    finally:
        end_processes(sims)
    assert s["_rc"] == 0, (s["status"], s["warnings"], s["_stderr"][-2000:])
    assert s["arrival_spread_s"] < 0.3 and s["min_separation_m"] > 2.0  # truth: 0.00 s
    (link,) = s["mavlink_links"]
    # dropped: what the ground sent before a vehicle had spoken (nowhere to send it yet)
    assert link["endpoint"] == url and link["dropped_out"] < 50 and link["frames_in"] > 1000
