"""The law onboard: four ``gcs agent``s, each on a "companion computer" of its own (a network
namespace with its own address), each with a serial link of its own to its autopilot (a
vehicle-sim at the far end of a pty cable), zenoh through a router in the namespace that made
them, and ``gcs monitor`` on the ground beside the router. Skipped, saying why, where
namespaces cannot be made (not root, no ``ip``)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from contextlib import ExitStack

import pytest

from gcs.mission import load_mission
from gcs.netutil import free_port_block
from tests.e2e.test_fleet_links import vehicle_sims
from tests.helpers import CONFIGS, REALTIME, check_figures, signed, skip_without_cores
from tests.netns import make_hosts, zenoh_router
from tests.serial_link import PtyCable

pytestmark = [pytest.mark.timeout(400), pytest.mark.slow, REALTIME, pytest.mark.heavy_fleet]

FLEET_CORES = 1.5
"""What four companion computers' work needs of this one machine: the four agents, their four
simulators and the monitor took 1.16 cores over the flight at 50 Hz, 0 deadline misses (this
2-core VM, 2026-12-25); the whole suite inside a one-core quota flew it with 105-128 misses
an agent (5-6 %), and the monitor had to fill 94 of 970 steps."""


def test_four_agents_in_four_namespaces_and_a_ground_monitor_fly_square_swap(tmp_path):
    """Each agent flies its vehicle over its serial link and meets the others through the
    router only; the monitor, which commands nothing, sums the fleet up with gcs run's
    figures and sections, from the steps and summaries the agents published."""
    skip_without_cores(
        FLEET_CORES,
        "four agents, four simulators and a monitor (four companion computers' work)",
    )
    rate = tmp_path / "square_swap.toml"  # four agents at 100 Hz and four simulators: 2 cores
    text = (CONFIGS / "square_swap.toml").read_text()
    rate.write_text(text.replace("control_rate_hz = 100\n", "control_rate_hz = 50\n"))
    mission = signed(rate, tmp_path)
    m = load_mission(mission)
    names = [v.name for v in m.vehicles]
    port = free_port_block(1, socket.SOCK_STREAM)
    with make_hosts(4) as hosts, ExitStack() as stack:
        cables = [stack.enter_context(PtyCable()) for _ in names]
        stack.enter_context(zenoh_router(port, hosts[0][2]))
        stack.enter_context(
            vehicle_sims(
                m,
                [[n] for n in names],
                [c.url(1) for c in cables],
                tmp_path / "sims",
            )
        )
        monitor = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "gcs",
                "monitor",
                str(mission),
                "--zenoh-router",
                f"tcp/127.0.0.1:{port}",
                "--out",
                str(tmp_path / "ground"),
                "--quiet",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        agents = {
            name: subprocess.Popen(
                [
                    *("ip", "netns", "exec", ns),
                    *(sys.executable, "-m", "gcs", "agent", str(mission)),
                    *("--vehicle", name, "--link", cable.url(0)),
                    *("--sysid", str(v.instance + 1)),
                    *("--zenoh-router", f"tcp/{gateway}:{port}"),
                    *("--out", str(tmp_path / name), "--quiet"),
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for (ns, _, gateway), cable, v, name in zip(
                hosts, cables, m.vehicles, names, strict=True
            )
        }
        said = {n: p.communicate(timeout=200) for n, p in agents.items()}
        ground = monitor.communicate(timeout=60)
    codes = {n: p.returncode for n, p in agents.items()}
    assert codes == dict.fromkeys(names, 0), {n: s[1][-1500:] for n, s in said.items()}
    assert monitor.returncode == 0, ground[1][-2000:]
    assert ground[0].startswith("completed: arrival spread"), ground[0]
    own = {n: json.loads((tmp_path / n / "summary.json").read_text()) for n in names}
    s = json.loads((tmp_path / "ground" / "summary.json").read_text())
    # gcs run's figures, over the whole fleet, as its checks of a loopback flight want them
    check_figures(s, mode="monitor")
    assert set(own["A"]) - {"figures_over"} <= set(s), set(own["A"]) - set(s)
    assert s["monitor"]["summaries_from"] == names and s["monitor"]["authenticated"]
    assert s["monitor"]["rejected"] == 0
    for n in names:
        fed = s["monitor"]["vehicles"][n]
        assert fed["late"] == 0 and fed["filled"] < 50, fed  # of about 2,000 steps
        v = s["vehicles"][n]
        # the same tick: the grid's instant, and the agent's own as late as that tick was (a
        # loaded CI machine's 20.4 ms once); a step the monitor filled puts its arrival later
        late_max = own[n]["control"]["tick_lateness_ms"]["max"] / 1e3
        dt = 1.0 / m.mission.control_rate_hz
        ahead = v["arrival_time_s_onboard"] - v["arrival_time_s"]
        assert -fed["filled"] * dt - 1e-6 <= ahead <= late_max + 1e-6, (ahead, late_max, fed)
        assert own[n]["shard"] == [n] and own[n]["network"]["gamma_received"] > 0
        assert own[n]["monitor_feed"]["rate_hz"] == m.mission.control_rate_hz
        assert s["mavlink_links"] and own[n]["mavlink_links"][0]["endpoint"].startswith("serial")
    assert s["control"]["commands_sent"] == sum(x["control"]["commands_sent"] for x in own.values())
    assert s["network"]["gamma_authenticated"] is True
    assert (tmp_path / "ground" / "flight.mcap").stat().st_size > 100_000
