"""A serial port as a MAVLink link (a telemetry radio, a companion computer's UART, a pty in
tests): raw termios at the endpoint's baud, non-blocking reads and writes on the event loop,
and a full port drops what does not fit instead of queueing it (gcs.mavlink.channel)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import termios
import tty

from gcs.mavlink.channel import MAX_OUT_BYTES, RECV_BYTES, Channel, ChannelError, OnFrame
from gcs.mavlink.endpoint import Endpoint

__all__ = ["SerialChannel"]


def _termios_speed(baud: int) -> int:
    speed = getattr(termios, f"B{baud}", None)
    if speed is None:
        raise ChannelError(f"{baud} baud is not offered by this system's termios")
    return int(speed)


class SerialChannel(Channel):
    """serial: the port in raw mode at its baud rate, read and written without blocking."""

    def __init__(self, endpoint: Endpoint, on_frame: OnFrame) -> None:
        super().__init__(endpoint, on_frame)
        self.fd: int | None = None
        self._out = bytearray()

    def open(self) -> None:
        e = self.endpoint
        speed = _termios_speed(e.baud)
        try:
            fd = os.open(e.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise ChannelError(f"cannot open {e}: {exc.strerror or exc}") from exc
        try:
            tty.setraw(fd)
            attrs = termios.tcgetattr(fd)
            attrs[4] = attrs[5] = speed  # ispeed, ospeed
            attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(fd)
            raise ChannelError(f"cannot set up {e} as a serial port: {exc}") from exc
        self.fd = fd
        asyncio.get_running_loop().add_reader(fd, self._read)

    def _read(self) -> None:
        fd = self.fd
        while fd is not None:
            try:
                data = os.read(fd, RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # the other end of a pty closed (EIO): nothing to read for now
                return
            if not data:
                return
            self._frames(data, self.endpoint.device)

    def send(self, frame: bytes, to: int | None = None) -> bool:
        if self.fd is None or len(self._out) + len(frame) > MAX_OUT_BYTES:
            self.stats.dropped_out += 1
            return False
        waiting = bool(self._out)
        self._out += frame
        self._sent(len(frame))
        if not waiting:
            self._write()
        return True

    def _write(self) -> None:
        fd = self.fd
        if fd is None:
            return
        try:
            n = os.write(fd, self._out)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:  # nobody at the other end (a pty whose reader is gone)
            self.stats.dropped_out += 1
            n = len(self._out)
        del self._out[:n]
        loop = asyncio.get_running_loop()
        if self._out:
            loop.add_writer(fd, self._write)
        else:
            loop.remove_writer(fd)

    def close(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(RuntimeError):
                loop = asyncio.get_running_loop()
                loop.remove_reader(self.fd)
                loop.remove_writer(self.fd)
            os.close(self.fd)
            self.fd = None
