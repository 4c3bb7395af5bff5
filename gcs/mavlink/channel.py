"""MAVLink links on asyncio, one class per kind of endpoint (gcs.mavlink.endpoint), all with
one interface: frames in (``on_frame(data, source)``: a UDP datagram as it came, one frame of
a stream), frames out (``send(frame, to)``), ``learn(sysid, source)``, counters, ``close()``.

Several systems may share one link (a telemetry radio, a WiFi network on one ground port, a
vehicle-sim process on one serial port): each frame in carries its sender's system id, and
``send(frame, to=sysid)`` goes where that system was last heard from (udpin, tcpin), or down
the one pipe there is (udp, tcp, serial); ``to=None`` goes to every peer.

Nothing blocks the loop:

- UDP reads every datagram that is waiting each time the socket is readable (after a stall
  the next tick sees the newest ODOMETRY, not the oldest that queued up meanwhile).
- TCP and serial cut frames out of the byte stream (gcs.mavlink.framing).
- A serial port is written without blocking. What the port cannot take yet waits in a buffer
  of at most ``MAX_OUT_BYTES``; beyond that, frames are dropped and counted, as a radio drops
  what it cannot carry. A queue that grows without bound would only turn into command
  latency.
- A TCP client whose connection is lost tries again every ``RECONNECT_S``.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs.mavlink.endpoint import Endpoint
from gcs.mavlink.framing import FrameSplitter

__all__ = ["Channel", "ChannelError", "ChannelStats", "open_channel", "OnFrame"]

OnFrame = Callable[[bytes, Any], None]
RECV_BYTES = 65535
MAX_OUT_BYTES = 4096
"""A serial link's send buffer, bytes (at 57,600 baud, 0.7 s of traffic)."""
RECONNECT_S = 1.0


class ChannelError(OSError):
    """A link that cannot be opened; the message names the endpoint and the reason."""


@dataclass
class ChannelStats:
    frames_in: int = 0
    bytes_in: int = 0
    frames_out: int = 0
    bytes_out: int = 0
    dropped_out: int = 0
    """Frames not sent: a full buffer, no peer known yet for the system, a send error."""
    skipped_bytes: int = 0
    """Stream bytes in no valid frame (noise, torn or corrupted frames)."""
    reconnects: int = 0


class Channel:
    """What every kind shares: the frame callback, the peers by system id, the counters."""

    def __init__(self, endpoint: Endpoint, on_frame: OnFrame) -> None:
        self.endpoint = endpoint
        self.on_frame = on_frame
        self.stats = ChannelStats()
        self.peers: dict[int, Any] = {}
        """Where each system id was last heard from (an address, a connection)."""
        self._splitters: dict[Any, FrameSplitter] = {}

    def _frames(self, data: bytes, source: Any) -> None:
        """Bytes from one source to the callback: a datagram as it came (its frames, or the
        junk a hostile sender made of it, are for the parsers to judge and count), the frames
        of a piece of a stream."""
        self.stats.bytes_in += len(data)
        if not self.endpoint.stream:
            self.stats.frames_in += 1
            self.on_frame(data, source)
            return
        sp = self._splitters.get(source)
        if sp is None:
            sp = self._splitters[source] = FrameSplitter()
        before = sp.skipped_bytes
        frames = sp.feed(data)
        self.stats.skipped_bytes += sp.skipped_bytes - before
        for f in frames:
            self.stats.frames_in += 1
            self.on_frame(f, source)

    def learn(self, sysid: int, source: Any) -> None:
        """System ``sysid`` was heard from ``source``: its frames go there from now on. Said by
        the receiver once a message has passed its checks (CRC, signature), never from the
        raw bytes: a forged sender id must not redirect a vehicle's commands."""
        self.peers[sysid] = source

    def send(self, frame: bytes, to: int | None = None) -> bool:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def _sent(self, n: int) -> None:
        self.stats.frames_out += 1
        self.stats.bytes_out += n


class UdpChannel(Channel):
    """udp (a default remote, a free or given local port) and udpin (a bound port, the
    remotes learnt from what arrives)."""

    def __init__(self, endpoint: Endpoint, on_frame: OnFrame) -> None:
        super().__init__(endpoint, on_frame)
        self.sock: socket.socket | None = None
        e = endpoint
        self.default: tuple[str, int] | None = (e.host, e.port) if e.kind == "udp" else None

    def open(self) -> None:
        e = self.endpoint
        if e.kind == "udpin":
            local = (e.host, e.port)
        else:
            local = ("127.0.0.1" if not e.remote else "0.0.0.0", e.bind_port or 0)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.bind(local)
        except OSError as exc:
            sock.close()
            raise ChannelError(
                f"cannot bind udp {local[0]}:{local[1]} for {e}: {exc.strerror or exc}"
            ) from exc
        self.sock = sock
        asyncio.get_running_loop().add_reader(sock.fileno(), self._drain)

    @property
    def local_port(self) -> int:
        return 0 if self.sock is None else int(self.sock.getsockname()[1])

    def _drain(self) -> None:
        sock = self.sock
        while sock is not None:
            try:
                data, addr = sock.recvfrom(RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable, reported on a later receive
                self.stats.dropped_out += 1
                continue
            self._frames(data, addr)

    def send(self, frame: bytes, to: int | None = None) -> bool:
        if self.sock is None:
            return False
        if to is not None:
            addrs = [self.peers.get(to, self.default)]
        else:
            addrs = list(set(self.peers.values())) or [self.default]
        ok = False
        for addr in addrs:
            if addr is None:
                self.stats.dropped_out += 1
                continue
            try:
                self.sock.sendto(frame, addr)
                self._sent(len(frame))
                ok = True
            except OSError:  # a full buffer or an unreachable port: a lost datagram
                self.stats.dropped_out += 1
        return ok

    def close(self) -> None:
        if self.sock is not None:
            with contextlib.suppress(RuntimeError):  # the loop is already closed
                asyncio.get_running_loop().remove_reader(self.sock.fileno())
            self.sock.close()
            self.sock = None


class _StreamProtocol(asyncio.Protocol):
    def __init__(self, channel: _TcpBase) -> None:
        self.channel = channel
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        self.channel._connected(self)

    def data_received(self, data: bytes) -> None:
        self.channel._frames(data, self)

    def connection_lost(self, exc: Exception | None) -> None:
        self.channel._lost(self)


class _TcpBase(Channel):
    def __init__(self, endpoint: Endpoint, on_frame: OnFrame) -> None:
        super().__init__(endpoint, on_frame)
        self.connections: list[_StreamProtocol] = []

    def _connected(self, conn: _StreamProtocol) -> None:
        self.connections.append(conn)

    def _lost(self, conn: _StreamProtocol) -> None:
        if conn in self.connections:
            self.connections.remove(conn)
        self._splitters.pop(conn, None)
        self.peers = {s: c for s, c in self.peers.items() if c is not conn}

    def send(self, frame: bytes, to: int | None = None) -> bool:
        conns = [self.peers[to]] if to is not None and to in self.peers else self.connections
        ok = False
        for conn in conns:
            tr = conn.transport
            if tr is None or tr.is_closing() or tr.get_write_buffer_size() > MAX_OUT_BYTES:
                self.stats.dropped_out += 1
                continue
            tr.write(frame)
            self._sent(len(frame))
            ok = True
        if not conns:
            self.stats.dropped_out += 1
        return ok

    def close(self) -> None:
        for conn in list(self.connections):
            if conn.transport is not None:
                conn.transport.close()
        self.connections.clear()


class TcpClientChannel(_TcpBase):
    """tcp: connect, and connect again while the connection is lost."""

    def __init__(self, endpoint: Endpoint, on_frame: OnFrame) -> None:
        super().__init__(endpoint, on_frame)
        self._retry: asyncio.Task[None] | None = None
        self._closed = False

    async def _connect(self) -> None:
        loop = asyncio.get_running_loop()
        e = self.endpoint
        await loop.create_connection(lambda: _StreamProtocol(self), e.host, e.port)

    async def open(self) -> None:
        try:
            await self._connect()
        except OSError as exc:
            raise ChannelError(f"cannot connect to {self.endpoint}: {exc.strerror or exc}") from exc

    def _lost(self, conn: _StreamProtocol) -> None:
        super()._lost(conn)
        if not self._closed and self._retry is None:
            self._retry = asyncio.get_running_loop().create_task(self._reconnect())

    async def _reconnect(self) -> None:
        try:
            while not self._closed and not self.connections:
                await asyncio.sleep(RECONNECT_S)
                with contextlib.suppress(OSError):
                    await self._connect()
                    self.stats.reconnects += 1
        finally:
            self._retry = None

    def close(self) -> None:
        self._closed = True
        if self._retry is not None:
            self._retry.cancel()
        super().close()


class TcpServerChannel(_TcpBase):
    """tcpin: a TCP server; every connection is a peer (vehicle-sim for a TCP ground)."""

    def __init__(self, endpoint: Endpoint, on_frame: OnFrame) -> None:
        super().__init__(endpoint, on_frame)
        self.server: asyncio.Server | None = None

    async def open(self) -> None:
        e = self.endpoint
        try:
            self.server = await asyncio.get_running_loop().create_server(
                lambda: _StreamProtocol(self), e.host, e.port, reuse_address=True
            )
        except OSError as exc:
            raise ChannelError(f"cannot listen on {e}: {exc.strerror or exc}") from exc

    def close(self) -> None:
        if self.server is not None:
            self.server.close()
            self.server = None
        super().close()


async def open_channel(endpoint: Endpoint, on_frame: OnFrame) -> Channel:
    """The link an endpoint names, open; a ChannelError (one line) where it cannot be."""
    if endpoint.kind in ("udp", "udpin"):
        udp = UdpChannel(endpoint, on_frame)
        udp.open()
        return udp
    if endpoint.kind == "serial":
        from gcs.mavlink.serial_channel import SerialChannel

        ser = SerialChannel(endpoint, on_frame)
        ser.open()
        return ser
    if endpoint.kind == "tcp":
        client = TcpClientChannel(endpoint, on_frame)
        await client.open()
        return client
    server = TcpServerChannel(endpoint, on_frame)
    await server.open()
    return server
