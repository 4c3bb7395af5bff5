"""MAVLink links of every kind (gcs.mavlink.endpoint, framing, channel): URLs, frames cut out of
noisy byte streams, and real sockets and ptys on this machine."""

from __future__ import annotations

import asyncio
import os
import random

import pytest

from gcs.mavlink.channel import ChannelError, open_channel
from gcs.mavlink.codec import mavlink2, new_mav
from gcs.mavlink.endpoint import EndpointError, parse_endpoint
from gcs.mavlink.framing import FrameSplitter, frame_sysid
from gcs.netutil import free_port_block


def _frames(sysid: int, k: int) -> list[bytes]:
    mav = new_mav(sysid, 1)
    nan = [float("nan")] * 21
    out = []
    for i in range(k):
        if i % 2:
            out.append(mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav))
        else:
            m = mav.odometry_encode(
                i, 1, 12, 1.0, 2.0, -3.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan, nan, 0, 0, 0
            )
            out.append(m.pack(mav))
    return out


@pytest.mark.parametrize(
    "url,expected",
    [
        ("udp://127.0.0.1:14580?bind=14540", "udp://127.0.0.1:14580?bind=14540"),
        ("udpin://0.0.0.0:14550", "udpin://0.0.0.0:14550"),
        ("tcp://10.0.0.2:5760", "tcp://10.0.0.2:5760"),
        ("serial:///dev/ttyUSB0", "serial:///dev/ttyUSB0?baud=57600"),
        ("serial:///dev/ttyAMA0?baud=921600", "serial:///dev/ttyAMA0?baud=921600"),
    ],
)
def test_endpoint_urls_round_trip(url, expected):
    assert str(parse_endpoint(url)) == expected
    assert str(parse_endpoint(expected)) == expected


@pytest.mark.parametrize(
    "url,why",
    [
        ("udp//x", "not KIND://"),
        ("ftp://a:1", "unknown kind 'ftp'"),
        ("udp://:14550", "needs a host"),
        ("udp://a:99999", "port must be 1..65535"),
        ("udp://a:1?bund=2", "unknown option 'bund'"),
        ("serial://dev", "needs a device path"),
        ("serial:///dev/x?baud=1234", "baud must be one of"),
        ("tcp://a:1/p", "no path"),
    ],
)
def test_bad_endpoint_urls_say_why(url, why):
    with pytest.raises(EndpointError, match=why):
        parse_endpoint(url)


def test_loopback_is_not_remote_the_rest_is():
    assert not parse_endpoint("udp://127.0.0.1:1").remote
    assert parse_endpoint("udpin://0.0.0.0:14550").remote
    assert parse_endpoint("serial:///dev/ttyS0").remote
    assert parse_endpoint("serial:///dev/ttyS0?baud=57600").bytes_per_s() == 5760.0


def test_frames_come_out_of_noise_in_pieces_of_any_size():
    """Random noise between frames, a torn frame, one corrupted byte, pieces of 1..40 bytes:
    every intact frame comes out, in order, and no noise does."""
    rng = random.Random(3)
    good = _frames(3, 40) + _frames(7, 40)
    stream = bytearray()
    expected = []
    for k, f in enumerate(good):
        stream += bytes(rng.randrange(256) for _ in range(rng.randrange(0, 12)))
        if k % 13 == 5:
            stream += f[: len(f) // 2]  # torn: its sender was cut off mid-frame
        if k % 17 == 9:
            bad = bytearray(f)
            bad[len(bad) // 2] ^= 0x5A
            stream += bad  # corrupted on the way: lost, and only it
            continue
        stream += f
        expected.append(f)
    sp = FrameSplitter()
    got: list[bytes] = []
    i = 0
    while i < len(stream):
        n = rng.randrange(1, 41)
        got += sp.feed(bytes(stream[i : i + n]))
        i += n
    assert got == expected
    assert sp.skipped_bytes > 0
    assert {frame_sysid(f) for f in got} == {3, 7}


def test_a_datagram_that_starts_with_no_frame_has_no_sender():
    (f,) = _frames(5, 1)
    assert frame_sysid(f) == 5 and frame_sysid(b"\x00" + f) is None and frame_sysid(b"") is None


def test_pymavlink_parses_what_the_splitter_gives():
    parser = new_mav(255, 190)
    (f,) = _frames(9, 1)
    (frame,) = FrameSplitter().feed(b"\x00\xfd" + f)
    msg = parser.parse_char(frame)
    assert msg.get_type() == "ODOMETRY" and msg.get_srcSystem() == 9


async def _pair(a_url: str, b_url: str) -> tuple[list, list, object, object]:
    got_a: list = []
    got_b: list = []
    a = await open_channel(parse_endpoint(a_url), lambda f, s: got_a.append(f))
    b = await open_channel(parse_endpoint(b_url), lambda f, s: got_b.append(f))
    return got_a, got_b, a, b


async def _until(cond, timeout: float = 5.0) -> None:
    t = asyncio.get_running_loop().time()
    while not cond():
        assert asyncio.get_running_loop().time() - t < timeout, "timed out"
        await asyncio.sleep(0.01)


def test_udpin_answers_each_system_where_it_was_heard():
    """Two 'vehicles' send first to one ground port (as on WiFi, to 14550); the ground's
    replies to each system id go to that vehicle's own address."""

    async def main() -> None:
        port = free_port_block(1)
        got_g: list = []

        def heard(f: bytes, source: object) -> None:  # as a receiver that checked the frame
            got_g.append(f)
            ground.learn(frame_sysid(f), source)

        ground = await open_channel(parse_endpoint(f"udpin://127.0.0.1:{port}"), heard)
        got1: list = []
        got2: list = []
        v1 = await open_channel(
            parse_endpoint(f"udp://127.0.0.1:{port}"), lambda f, s: got1.append(f)
        )
        v2 = await open_channel(
            parse_endpoint(f"udp://127.0.0.1:{port}"), lambda f, s: got2.append(f)
        )
        try:
            assert not ground.send(_frames(255, 1)[0], to=1)  # nobody heard yet: nowhere to send
            v1.send(_frames(1, 1)[0])
            v2.send(_frames(2, 1)[0])
            await _until(lambda: len(got_g) == 2)
            for sysid in (1, 2):
                assert ground.send(_frames(sysid + 100, 1)[0], to=sysid)
            await _until(lambda: got1 and got2)
            assert frame_sysid(got1[0]) == 101 and frame_sysid(got2[0]) == 102
            assert ground.stats.dropped_out == 1
        finally:
            for c in (ground, v1, v2):
                c.close()

    asyncio.run(main())


def test_tcp_client_and_server_carry_frames_both_ways():
    async def main() -> None:
        port = free_port_block(1, __import__("socket").SOCK_STREAM)
        got_s: list = []
        server = await open_channel(
            parse_endpoint(f"tcpin://127.0.0.1:{port}"), lambda f, s: got_s.append(f)
        )
        got_c: list = []
        client = await open_channel(
            parse_endpoint(f"tcp://127.0.0.1:{port}"), lambda f, s: got_c.append(f)
        )
        try:
            out = _frames(4, 50)
            for f in out:
                client.send(f)
            await _until(lambda: len(got_s) == 50)
            assert got_s == out
            server.learn(4, next(iter(server.connections)))  # type: ignore[attr-defined]
            server.send(_frames(1, 1)[0], to=4)  # to the connection system 4 was heard on
            await _until(lambda: len(got_c) == 1)
        finally:
            client.close()
            server.close()

    asyncio.run(main())


def test_tcp_that_cannot_connect_is_one_line():
    async def main() -> None:
        port = free_port_block(1, __import__("socket").SOCK_STREAM)
        with pytest.raises(ChannelError, match=f"cannot connect to tcp://127.0.0.1:{port}"):
            await open_channel(parse_endpoint(f"tcp://127.0.0.1:{port}"), lambda f, s: None)

    asyncio.run(main())


def test_a_serial_pty_carries_frames_and_a_missing_port_is_one_line():
    """A pty stands in for a serial port: what is written at its master arrives as frames at
    the channel on its slave, and the channel's frames come out of the master."""

    async def main() -> None:
        master, slave = os.openpty()
        path = os.ttyname(slave)
        got: list = []
        ch = await open_channel(
            parse_endpoint(f"serial://{path}?baud=921600"), lambda f, s: got.append(f)
        )
        try:
            fs = _frames(6, 10)
            os.write(master, b"\x01\x02" + b"".join(fs))
            await _until(lambda: len(got) == 10)
            assert got == fs and ch.stats.skipped_bytes == 2
            (hb,) = _frames(255, 1)
            assert ch.send(hb)
            await asyncio.sleep(0.05)
            assert FrameSplitter().feed(os.read(master, 4096)) == [hb]
        finally:
            ch.close()
            os.close(master)
            os.close(slave)
        with pytest.raises(ChannelError, match="cannot open serial:///dev/nonexistent"):
            await open_channel(parse_endpoint("serial:///dev/nonexistent"), lambda f, s: None)

    asyncio.run(main())


def test_a_full_serial_link_drops_frames_instead_of_queueing_latency():
    """Nobody reads the pty: the channel keeps at most MAX_OUT_BYTES waiting and counts the
    rest as dropped, as a radio would lose them, and never blocks."""
    from gcs.mavlink.channel import MAX_OUT_BYTES

    async def main() -> None:
        master, slave = os.openpty()
        ch = await open_channel(parse_endpoint(f"serial://{os.ttyname(slave)}"), lambda f, s: None)
        try:
            (f,) = _frames(1, 1)
            for _ in range(2000):  # 480 kB, far more than a pty's buffer
                ch.send(f)
            assert ch.stats.dropped_out > 0
            assert len(ch._out) <= MAX_OUT_BYTES  # type: ignore[attr-defined]
        finally:
            ch.close()
            os.close(master)
            os.close(slave)

    asyncio.run(main())


def test_mavlink_v1_frames_are_cut_out_too():
    mav = mavlink2.MAVLink(None, srcSystem=8, srcComponent=1)
    mav.WIRE_PROTOCOL_VERSION = "1.0"
    hb = mav.heartbeat_encode(2, 12, 0, 0, 4)
    raw = hb.pack(mav, force_mavlink1=True)
    assert raw[0] == 0xFE
    assert FrameSplitter().feed(b"zz" + raw + raw) == [raw, raw]
    assert frame_sysid(raw) == 8


def test_a_command_not_answered_says_what_came_from_the_vehicle_meanwhile():
    """The one line of an unanswered command tells a silent vehicle from one whose replies are
    lost or rejected: the frames that came from it while the command waited."""
    from gcs.run.link import LinkError, VehicleLink

    link = VehicleLink("B", 2, parse_endpoint("udp://127.0.0.1:9"))
    mav = new_mav(2, 1)
    heartbeat = mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav)
    bad_crc = heartbeat[:-1] + bytes([heartbeat[-1] ^ 0xFF])

    async def ask() -> str:
        loop = asyncio.get_running_loop()
        for k, frame in enumerate([heartbeat, bad_crc, heartbeat]):
            loop.call_later(0.01 * (k + 1), link.on_datagram, frame, ("127.0.0.1", 9))
        with pytest.raises(LinkError) as err:
            await link.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout=0.05, retries=2)
        return str(err.value)

    said = asyncio.run(ask())
    assert said.startswith("B: command 400 not answered (2 tries, 0.05 s each; meanwhile 3 frames")
    assert "2 accepted" in said and "1 bad CRC" in said, said
