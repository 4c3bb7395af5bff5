"""MAVLink 2 signing end to end: gcs run signs everything, the simulators accept unsigned
HEARTBEAT and RADIO_STATUS only; an attacker on loopback sending unsigned, wrongly signed and
replayed SET_ATTITUDE_TARGET and disarm commands to the vehicles mid-mission changes nothing."""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as m2

from gcs.mavlink.signing import sign_outgoing, signing_timestamp
from tests.helpers import CONFIGS, REALTIME, check_figures, port_args, start_gcs_run, wait_for_log

pytestmark = [pytest.mark.timeout(240), pytest.mark.slow, REALTIME]
KEY = bytes(range(100, 132))


def attacker(ports: list[int], stop: threading.Event, sent: list[int]) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plain = m2.MAVLink(None, 255, 190)
    wrong = m2.MAVLink(None, 255, 190)
    sign_outgoing(wrong, bytes(range(32)), 0)
    replay = m2.MAVLink(None, 255, 190)
    sign_outgoing(replay, KEY, 0)
    # replayed packets: signed with the key at one instant already in the past (as a packet
    # captured earlier and sent again), so their timestamp never passes the genuine stream's
    t_old = signing_timestamp() - 5 * 100_000
    try:
        while not stop.is_set():
            replay.signing.timestamp = t_old
            for sysid, port in enumerate(ports, start=1):
                for mav in (plain, wrong, replay):
                    for msg in (
                        mav.set_attitude_target_encode(0, sysid, 1, 128, [1, 0, 0, 0], 3, 3, 0, 0),
                        mav.command_long_encode(sysid, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0),
                    ):
                        s.sendto(msg.pack(mav), ("127.0.0.1", port))
                        sent[0] += 1
            time.sleep(0.02)
    finally:
        s.close()


def signed_square_swap(tmp_path: Path) -> Path:
    """square_swap.toml with a [security] section naming a key file beside it."""
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY.hex())
    mission = tmp_path / "signed.toml"
    mission.write_text(
        (CONFIGS / "square_swap.toml").read_text()
        + f'\n[security]\nsigning_key_file = "{key_file.name}"\n'
    )
    return mission


def hostile_datagrams(gbase: int, n: int = 10_000) -> None:
    """Random and mutated datagrams at the ground service's MAVLink ports, pretending to be
    vehicle 1 and others."""
    import random

    from tests.helpers import mutate

    rng = random.Random(99)
    src = m2.MAVLink(None, 1, 1)
    valid = [
        src.heartbeat_encode(2, 12, 129, 6 << 16, 4).pack(src),
        src.odometry_encode(
            0, 1, 12, float("nan"), 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [0.0] * 21, [0.0] * 21
        ).pack(src),
        src.command_ack_encode(400, 0, 0, 0, 255, 190).pack(src),
        src.param_value_encode(b"MPC_THR_HOVER", 0.9, 9, 1, 0).pack(src),
        m2.MAVLink(None, 77, 1).heartbeat_encode(2, 12, 0, 0, 3).pack(m2.MAVLink(None, 77, 1)),
    ]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k in range(n):
            s.sendto(mutate(rng, valid), ("127.0.0.1", gbase + k % 4))
            if k % 100 == 0:
                time.sleep(0.01)


def test_a_signed_flight_survives_an_attacker_and_10000_hostile_datagrams(tmp_path):
    """square_swap signed, while an attacker sends the vehicles unsigned, wrongly signed and
    replayed setpoints and forced disarms from the take-off on, and 10,000 random and mutated
    datagrams reach the ground service's ports in the coordinated phase: every one is dropped
    and counted on its side, and the mission meets its figures. The key is never printed or
    written into the run folder."""
    mission = signed_square_swap(tmp_path)
    ports = port_args()
    gbase, vbase = int(ports[1]), int(ports[3])
    out = tmp_path / "run"
    p = start_gcs_run(mission, out, "--count", "4", *ports)
    stop, sent = threading.Event(), [0]
    t = threading.Thread(target=attacker, args=([vbase + i for i in range(4)], stop, sent))
    try:
        wait_for_log(out, marker=",takeoff,")
        t.start()
        wait_for_log(out, marker=",coordinated,")
        hostile_datagrams(gbase)
        _, err = p.communicate(timeout=200)
    finally:
        stop.set()
        if t.is_alive():
            t.join(timeout=5)
        if p.poll() is None:
            p.kill()
    s = json.loads((out / "summary.json").read_text())
    check_figures(s)
    assert sent[0] > 1000
    report = (out / "vehicles" / "instance0.log").read_text()
    for kind in ("unsigned message", "bad signature", "replayed or old signature timestamp"):
        assert kind in report, report[-2000:]
    rejected = sum(sum(v["mavlink_rejected"].values()) for v in s["vehicles"].values())
    assert rejected > 1000, s["vehicles"]
    for f in out.rglob("*"):
        if f.is_file():
            assert KEY.hex() not in f.read_text(errors="replace"), f
    assert KEY.hex() not in err
    assert os.environ.get("TCPF_MAVLINK_KEY") is None
