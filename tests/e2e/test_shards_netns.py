"""Two shards of one fleet on two "hosts": network namespaces of their own, each with its own
veth address, that reach nothing but a zenoh router (``gcs router``) in the namespace that
made them. Each shard's vehicles speak MAVLink on its own address. Skipped, saying why, where
namespaces cannot be made (not root, no ``ip``)."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from gcs.netutil import free_port_block
from gcs.run.ports import free_port_args
from tests.helpers import CONFIGS, REALTIME, signed, skip_without_cores
from tests.netns import zenoh_router
from tests.shards import assert_they_waited_for_b, fly_shards

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow, REALTIME]

SHARDS_CORES = 1.5
"""What two ground stations' work needs of this one machine: the two shards at 100 Hz, their
simulators, the router and the outsider took 25-32 CPU-s in 32-34 s (0.78-0.95 of a core,
this 2-core VM, 2026-12-25). The whole suite inside a one-core quota flew it once (gcs sim at
6.1x real time), and an hour later (4.6x) shard cd was refused at t = 0 by the real-time gate
(6 % of its periods late, limit 5 %), and shard ab held and landed without it."""


OUTSIDER = """
import json, os, sys, time
import zenoh
from gcs.network.payload import GammaMessage, encode, gamma_key
router, mission, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
c = zenoh.Config()
c.insert_json5("mode", '"client"')
c.insert_json5("connect/endpoints", json.dumps([router]))
c.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(c)
pubs = {v: session.declare_publisher(f"tcpf/{mission}/gamma/{v}") for v in "ABCD"}
wrong = gamma_key(os.urandom(32))
end, k, sent = time.time() + seconds, 0, 0
while time.time() < end:
    for v, pub in pubs.items():
        fake = GammaMessage(v, 10**9 + k, 0.0, 50.0, 5.0)  # "far ahead, racing"
        for payload in (encode(fake), encode(fake, wrong), os.urandom(40)):
            pub.put(payload)
            sent += 1
    k += 1
    time.sleep(0.02)
print(sent)
session.close()
"""
"""An outsider on the router's network: forged gamma on every agent's key, unauthenticated,
with another key, and garbage."""


def test_two_shards_on_two_hosts_meet_through_a_zenoh_router_only(tmp_path, three_hosts):
    """Besides the two hosts, an outsider in a third namespace on the same router publishes
    forged gamma on every vehicle's key throughout: the signed fleet is not moved by it, and
    each shard counts what it rejected."""
    skip_without_cores(
        SHARDS_CORES, "two shards, their simulators and a router (two ground stations' work)"
    )
    (ns_a, addr_a, router_a), (ns_b, addr_b, router_b), (ns_x, _, router_x) = three_hosts
    port = free_port_block(1, socket.SOCK_STREAM)
    with zenoh_router(port, router_a) as router:
        # the hosts cannot reach each other: only the router, each on its own link
        code = (
            "import socket; s = socket.socket(); s.settimeout(1); "
            f"print(s.connect_ex(({addr_b!r}, {port})))"
        )
        probe = subprocess.run(
            ["ip", "netns", "exec", ns_a, sys.executable, "-c", code],
            capture_output=True,
            text=True,
        )
        assert probe.stdout.strip() != "0", "the two namespaces reach each other directly"
        # off loopback: gcs run refuses to fly without a key (one line, before anything)
        cmd = [sys.executable, "-m", "gcs", "run", str(CONFIGS / "square_swap_held.toml")]
        refused = subprocess.run(
            ["ip", "netns", "exec", ns_a, *cmd, "--host", addr_a, "--out", str(tmp_path / "x")],
            capture_output=True,
            text=True,
        )
        assert refused.returncode == 2 and f"--host {addr_a} leaves this host" in refused.stderr
        mission = CONFIGS / "square_swap_held.toml"
        outsider = subprocess.Popen(
            [
                "ip",
                "netns",
                "exec",
                ns_x,
                sys.executable,
                "-c",
                OUTSIDER,
                f"tcp/{router_x}:{port}",
                "square_swap_held",
                "60",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            sa, sb = fly_shards(
                tmp_path,
                ["--count", "2", *free_port_args(4)],
                ["--host", addr_a, "--zenoh-router", f"tcp/{router_a}:{port}"],
                ["--host", addr_b, "--zenoh-router", f"tcp/{router_b}:{port}"],
                (["ip", "netns", "exec", ns_a], ["ip", "netns", "exec", ns_b]),
                signed(mission, tmp_path),
            )
        finally:
            outsider.terminate()
            attack_out, attack_err = outsider.communicate(timeout=20)
    assert router.proc.returncode == 0, router.err
    assert f"zenoh router listening on tcp/0.0.0.0:{port}" in router.out
    assert_they_waited_for_b(sa, sb)
    assert "Traceback" not in attack_err, attack_err[-1500:]
    for s in (sa, sb):  # each shard heard the outsider and let none of it through
        kinds = s["network"]["gamma_rejected_by_kind"]
        assert kinds.get("unauthenticated", 0) > 100 and kinds.get("bad MAC", 0) > 100, kinds
        assert kinds.get("malformed", 0) > 100, kinds
    arrivals = [v["arrival_time_s"] for v in {**sa["vehicles"], **sb["vehicles"]}.values()]
    assert max(arrivals) - min(arrivals) < 0.1, arrivals
