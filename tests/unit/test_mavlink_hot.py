"""The hot-message decoder against pymavlink: the same fields for every ODOMETRY pymavlink
accepts, and None (pymavlink's path) for everything it must not take on its own."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as m2

from gcs.mavlink.endpoint import parse_endpoint
from gcs.mavlink.hot import HotDecoder, HotEncoder, crc16
from gcs.mavlink.signing import Verifier, sign_outgoing
from gcs.run.link import VehicleLink
from gcs.run.odometry import odometry_row

LOOP = parse_endpoint("udp://127.0.0.1:9")

KEY = bytes(range(32))
ODO = m2.MAVLink_odometry_message
floats = st.floats(width=32, allow_nan=False, allow_infinity=False)


def _odometry(mav: m2.MAVLink, vals: list[float], frame: int = 1, tail: int = 0) -> bytes:
    msg = mav.odometry_encode(
        123_456_789,
        1,
        frame,
        *vals[0:3],
        [1.0, *vals[3:6]],
        *vals[6:12],
        vals[12:33] + [0.0] * (21 - len(vals[12:33])),
        [math.nan] * 21,
        tail,
        0,
        tail,
    )
    return bytes(msg.pack(mav))


def _pymavlink_fields(data: bytes) -> tuple:
    """The fields of pymavlink's message, in wire order."""
    rx = m2.MAVLink(None, 255, 190)
    (m,) = rx.parse_buffer(data)
    return (
        m.time_usec,
        m.x,
        m.y,
        m.z,
        *m.q,
        m.vx,
        m.vy,
        m.vz,
        m.rollspeed,
        m.pitchspeed,
        m.yawspeed,
        *m.pose_covariance,
        *m.velocity_covariance,
        m.frame_id,
        m.child_frame_id,
        m.reset_counter,
        m.estimator_type,
        m.quality,
    )


@settings(max_examples=200, deadline=None)
@given(st.lists(floats, min_size=12, max_size=33), st.integers(0, 1), st.integers(1, 250))
def test_same_fields_as_pymavlink(vals, tail, sysid):
    """Trailing zeros are cut by MAVLink 2 (tail = 0 cuts the last fields): padded back."""
    data = _odometry(m2.MAVLink(None, sysid, 1), vals, tail=tail)
    hot = HotDecoder([ODO]).decode(data)
    assert hot is not None
    assert (hot.msgid, hot.sysid, hot.compid) == (331, sysid, 1)
    want = _pymavlink_fields(data)
    assert len(hot.fields) == len(want)
    for a, b in zip(hot.fields, want, strict=True):
        assert a == b or (math.isnan(a) and math.isnan(b))


def test_what_goes_to_pymavlink_instead():
    mav = m2.MAVLink(None, 1, 1)
    data = _odometry(mav, [0.5] * 12)
    dec = HotDecoder([ODO])
    assert dec.decode(data) is not None
    bad = bytearray(data)
    bad[20] ^= 0x01
    assert dec.decode(bytes(bad)) is None  # bad CRC
    assert dec.decode(data + data) is None  # two frames in one datagram
    assert dec.decode(data[:-1]) is None  # torn
    hb = bytes(mav.heartbeat_encode(2, 12, 0, 0, 3).pack(mav))
    assert dec.decode(hb) is None  # not a hot message
    assert dec.decode(b"") is None and dec.decode(bytes(300)) is None
    v1 = bytearray(data)
    v1[0] = 0xFE
    assert dec.decode(bytes(v1)) is None


def test_crc16_is_mavlinks():
    from pymavlink.generator.mavcrc import x25crc_slow

    for _ in range(50):
        buf = random.randbytes(random.randint(1, 300))
        assert crc16(buf) == x25crc_slow(buf).crc


def test_signed_frames_are_verified_as_pymavlink_messages_are():
    tx = m2.MAVLink(None, 1, 1)
    sign_outgoing(tx, KEY, 0)
    good = _odometry(tx, [0.25] * 12)
    v = Verifier(KEY)
    dec = HotDecoder([ODO], v)
    assert dec.decode(good) is not None
    assert dec.decode(good) is None  # replay: left to pymavlink's path, which counts it
    rx = m2.MAVLink(None, 255, 190)
    assert v.check(rx.parse_buffer(good)[0]) == "replayed or old signature timestamp"
    plain = _odometry(m2.MAVLink(None, 1, 1), [0.25] * 12)
    assert dec.decode(plain) is None  # unsigned ODOMETRY with a key set
    wrong = m2.MAVLink(None, 1, 1)
    sign_outgoing(wrong, bytes(32), 0)
    assert dec.decode(_odometry(wrong, [0.25] * 12)) is None
    fresh = _odometry(tx, [0.25] * 12)
    assert dec.decode(fresh) is not None  # the rejected ones left the stream's clock alone


@pytest.mark.parametrize("frame", [1, 12])
def test_link_takes_the_same_odometry_either_way(frame):
    """The link's fast path and its pymavlink path (the frame made unreadable for the first
    by a second message in the datagram) keep the same sample; BODY_FRD velocity rotated."""
    mav = m2.MAVLink(None, 3, 1)
    vals = [1.0, -2.0, -3.0, 0.1, 0.2, 0.3, 0.5, -0.25, 0.125, 0.01, 0.02, 0.03]
    data = _odometry(mav, vals, frame=frame)
    hb = bytes(mav.heartbeat_encode(2, 12, 0, 0, 3).pack(mav))
    fast = VehicleLink("A", 3, LOOP)
    slow = VehicleLink("A", 3, LOOP)
    fast.on_datagram(data, ("127.0.0.1", 1))
    slow.on_datagram(data + hb, ("127.0.0.1", 1))
    assert fast.odometry_row is not None and slow.odometry_row is not None
    assert fast.odometry_row == pytest.approx(slow.odometry_row, abs=1e-12)
    assert slow.heartbeat is not None
    fo = fast.odometry
    assert fo is not None and fo.time_usec == 123_456_789
    assert abs(float((fo.q_ned_frd**2).sum()) - 1.0) < 1e-12
    other = VehicleLink("B", 4, LOOP)
    other.on_datagram(data, ("127.0.0.1", 1))
    assert other.odometry_row is None and other.errors.counts["message from another system"] == 1


def test_the_encoder_frames_each_telemetry_message_as_pymavlink_does():
    """vehicle-sim's streams through HotEncoder, byte for byte pymavlink's frame of the same
    message and sequence number: every stream message, a payload with trailing zeros (dropped)
    and one of zeros only (one byte kept), sequence numbers past 255."""
    import numpy as np

    from gcs.mavlink.px4_modes import OFFBOARD  # any mode
    from vehicle_sim.mavlink import telemetry
    from vehicle_sim.mavlink.outbox import Outbox

    enc = HotEncoder(m2.mavlink_map[i] for i in telemetry.BUILDERS)
    snaps = [
        telemetry.Snapshot(
            boot_us=1_234_567_890,
            pos_ned=np.array([1.5, -2.25, -3.0]),
            vel_ned=np.array([0.1, 0.2, -0.3]),
            q=np.array([0.9, 0.1, -0.3, 0.3]) / np.linalg.norm([0.9, 0.1, -0.3, 0.3]),
            rates_frd=np.array([0.01, -0.02, 0.5]),
            armed=True,
            landed=False,
            mode=OFFBOARD,
            home_ned=np.zeros(3),
        ),
        telemetry.Snapshot(
            0,
            *(np.zeros(3),) * 2,
            np.array([1.0, 0, 0, 0]),
            np.zeros(3),
            False,
            True,
            OFFBOARD,
            np.zeros(3),
        ),
    ]
    mav = m2.MAVLink(None, srcSystem=7, srcComponent=1)
    for snap in snaps:
        for seq in (0, 77, 255):
            mav.seq = seq
            for msg_id, build in telemetry.BUILDERS.items():
                b = build(snap)
                want = bytes(telemetry.message(b).pack(mav))
                got = enc.frame(msg_id, enc.payload(msg_id, b[1]), seq, 7, 1)
                assert got == want, (msg_id, seq)
    zeros = enc.payload(m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, (0, 0))
    assert enc.frame(m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, zeros, 0, 7, 1)[1] == 1
    # the outbox numbers each link's frames apart, round past 255, as PX4's channels do
    box = Outbox(m2.MAVLink(None, srcSystem=7, srcComponent=1))
    hb = m2.MAVLINK_MSG_ID_HEARTBEAT
    seqs = {"api": [], "gcs": []}
    for _ in range(300):
        due = {"api": [hb], "gcs": [hb, hb]}
        for link, frames in box.streams(due, lambda: snaps[0], {}).items():
            seqs[link] += [f[4] for f in frames]
    assert seqs["api"][:3] == [0, 1, 2] and seqs["api"][256] == 0
    assert seqs["gcs"][:4] == [0, 1, 2, 3] and seqs["gcs"][256:258] == [0, 1]


def test_the_ground_numbers_its_frames_to_each_vehicle():
    """gcs run's commands carry 0, 1, 2, ... and round past 255 (an autopilot counts its
    received loss by the gaps), as pymavlink's mavutil reads them."""
    import numpy as np

    class Wire:
        frames: list[bytes] = []

        def send(self, data: bytes, sysid: int) -> bool:
            self.frames.append(data)
            return True

    link = VehicleLink("A", 3, LOOP)
    link.channel = Wire()  # type: ignore[assignment]
    for _ in range(300):
        link.send_rates(np.zeros(3), 0.5)
    seqs = [f[4] for f in Wire.frames]
    assert seqs[:3] == [0, 1, 2] and seqs[255:258] == [255, 0, 1]
    parser = m2.MAVLink(None)
    msgs = [parser.parse_char(f) for f in Wire.frames]
    assert all(m is not None and m.get_type() == "SET_ATTITUDE_TARGET" for m in msgs)


def test_the_ground_frames_its_commands_as_pymavlink_does_signed_or_not():
    """SET_ATTITUDE_TARGET, hundreds a second a fleet, is framed by the hot encoder on an
    unsigned link: the same bytes as pymavlink's ``pack``; a signing link goes through
    pymavlink, whose frames the vehicle's verifier accepts."""
    import numpy as np

    from gcs.mavlink.signing import Verifier

    class Wire:
        def __init__(self) -> None:
            self.frames: list[bytes] = []

        def send(self, data: bytes, sysid: int) -> bool:
            self.frames.append(data)
            return True

    rng = np.random.default_rng(5)
    key = bytes(range(32))
    for signing_key in (None, key):
        link = VehicleLink("A", 3, LOOP, clock=lambda: 12.3456, signing_key=signing_key)
        wire = link.channel = Wire()  # type: ignore[assignment]
        ref = m2.MAVLink(None, srcSystem=link.mav.srcSystem, srcComponent=link.mav.srcComponent)
        for k in range(50):
            rates, thrust = rng.normal(size=3) * 3, float(rng.uniform())
            link.send_rates(rates, thrust)
            if signing_key is None:
                ref.seq = k
                want = ref.set_attitude_target_encode(
                    12345, 3, 1, 128, [1.0, 0.0, 0.0, 0.0], *map(float, rates), thrust
                )
                assert wire.frames[-1] == bytes(want.pack(ref))
        if signing_key is not None:
            v, parser = Verifier(key), m2.MAVLink(None)
            for f in wire.frames:
                m = parser.parse_char(f)
                assert m is not None and m.get_type() == "SET_ATTITUDE_TARGET"
                assert f[2] & 0x01  # signed
                assert v.check_frame(f, "SET_ATTITUDE_TARGET", f[5], f[6]) is None


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_sample_with_a_non_finite_field_is_refused_and_the_widest_finite_one_taken(bad):
    """Every field of the 13 checked, one at a time; float32's largest values are finite."""
    big = float(np.finfo(np.float32).max)
    pose, vel, rates = (big, -big, big, 1.0, 0.0, 0.0, 0.0), (big, big, -big), (big, big, big)
    assert odometry_row(pose, vel, rates, 1) is not None
    fields = [*pose, *vel, *rates]
    for k in range(len(fields)):
        f = list(fields)
        f[k] = bad
        assert odometry_row(tuple(f[:7]), tuple(f[7:10]), tuple(f[10:]), 1) is None, k
