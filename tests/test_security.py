"""MAVLink 2 signing end to end: gcs run signs everything, the simulators accept unsigned
HEARTBEAT and RADIO_STATUS only; an attacker on loopback sending unsigned, wrongly signed and
replayed SET_ATTITUDE_TARGET and disarm commands to the vehicles mid-mission changes nothing."""

from __future__ import annotations

import json
import os
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as m2

from tests.helpers import CONFIGS
from tests.test_gcs_run import check_figures, port_args, start_gcs_run, wait_for_log
from vehicle_sim.mavlink.signing import Verifier, sign_outgoing, signing_timestamp

pytestmark = pytest.mark.timeout(240)
KEY = bytes(range(100, 132))


def test_verifier_rules():
    good = m2.MAVLink(None, 255, 190)
    sign_outgoing(good, KEY, 0)
    v = Verifier(KEY)
    parse = m2.MAVLink(None, 1, 1)

    def decode(buf: bytes):
        return parse.parse_buffer(buf)[0]

    cmd = decode(good.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(good))
    assert v.check(cmd) is None
    assert v.check(cmd) == "replayed or old signature timestamp"  # the same packet again
    plain = m2.MAVLink(None, 255, 190)
    assert (
        v.check(decode(plain.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(plain)))
        == "unsigned message"
    )
    assert v.check(decode(plain.heartbeat_encode(6, 8, 0, 0, 0).pack(plain))) is None
    wrong = m2.MAVLink(None, 255, 190)
    sign_outgoing(wrong, bytes(32), 0)
    forged = wrong.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(wrong)
    assert v.check(decode(forged)) == "bad signature"
    # a forged packet with a timestamp far ahead must not lock the genuine sender out
    wrong.signing.timestamp = signing_timestamp() + 10**9
    v.check(decode(wrong.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(wrong)))
    assert (
        v.check(decode(good.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(good)))
        is None
    )
    old = m2.MAVLink(None, 255, 191)
    sign_outgoing(old, KEY, 0)
    old.signing.timestamp = signing_timestamp() - 120 * 100_000  # two minutes ago
    stale = old.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(old)
    assert v.check(decode(stale)) == "stale signature timestamp"
    assert "KEY" not in repr(v) and KEY.hex() not in repr(v)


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


def test_signed_mission_survives_an_attacker(tmp_path):
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY.hex())
    mission = tmp_path / "signed.toml"
    mission.write_text(
        (CONFIGS / "square_swap.toml").read_text()
        + f'\n[security]\nsigning_key_file = "{key_file.name}"\n'
    )
    ports = port_args()
    vbase = int(ports[3])
    out = tmp_path / "run"
    p = start_gcs_run(mission, out, "--count", "4", *ports)
    stop, sent = threading.Event(), [0]
    t = threading.Thread(target=attacker, args=([vbase + i for i in range(4)], stop, sent))
    try:
        wait_for_log(out, marker=",takeoff,")
        t.start()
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
    # the key is never printed or written into the run folder
    for f in out.rglob("*"):
        if f.is_file():
            assert KEY.hex() not in f.read_text(errors="replace"), f
    assert KEY.hex() not in err
    assert os.environ.get("TCPF_MAVLINK_KEY") is None
