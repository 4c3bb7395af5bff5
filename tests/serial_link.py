"""A serial cable, or a telemetry radio, between two programs on this machine: two ptys
joined back to back.

Each end is a device path (``/dev/pts/N``) that a program opens as its serial port
(``serial:///dev/pts/N?baud=...``). A thread carries what one end writes to the other. With a
baud rate it carries at most baud / 10 bytes a second each way (8N1, full duplex), and behaves
as a radio does when more is offered than it carries: it takes every byte at once (the
program's port never blocks), holds at most ``buffer_bytes`` waiting in each direction, and
drops what does not fit, counted. Without that bound the kernel's pty buffers would queue
seconds of traffic, which no radio does. The slaves are kept open here, so that an end closed
and opened again finds its pty still there.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty

from gcs.realtime import raise_priority

__all__ = ["PtyCable"]

TICK_S = 0.002


class PtyCable:
    def __init__(self, baud: int | None = None, buffer_bytes: int = 2048) -> None:
        self.baud = baud
        self.buffer_bytes = buffer_bytes
        self._ends = [os.openpty(), os.openpty()]
        for master, slave in self._ends:
            tty.setraw(slave)  # no echo, no line editing before a program opens it
            os.set_blocking(master, False)
        self.paths = [os.ttyname(slave) for _, slave in self._ends]
        self.bytes = [0, 0]
        """Bytes carried from end 0 to 1 and from 1 to 0."""
        self.dropped = [0, 0]
        """Bytes offered beyond what the link carried and buffered, each way."""
        self._queue = [bytearray(), bytearray()]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def url(self, end: int) -> str:
        return f"serial://{self.paths[end]}?baud={self.baud or 921600}"

    def __enter__(self) -> PtyCable:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for master, slave in self._ends:
            os.close(master)
            os.close(slave)

    def _run(self) -> None:
        # a cable carries bytes whatever the machine does: this thread stands in for hardware,
        # so it asks for the priority the programs at its ends run at (gcs.realtime)
        raise_priority()
        masters = [m for m, _ in self._ends]
        rate = self.baud / 10.0 if self.baud else None
        credit = [0.0, 0.0]  # bytes each direction may still send in this instant
        last = time.monotonic()
        while not self._stop.is_set():
            waiting = any(self._queue)
            ready, _, _ = select.select(masters, [], [], TICK_S if waiting else 0.05)
            for m in ready:
                self._take(masters.index(m), m)
            now = time.monotonic()
            for k in (0, 1):
                if rate is None:
                    n = len(self._queue[k])
                else:
                    credit[k] = min(credit[k] + (now - last) * rate, float(self.buffer_bytes))
                    n = min(len(self._queue[k]), int(credit[k]))
                    credit[k] -= n
                if n:
                    self._give(masters[1 - k], k, n)
            last = now

    def _take(self, k: int, fd: int) -> None:
        """Everything end k has written; what the buffer cannot hold is dropped."""
        try:
            data = os.read(fd, 65536)
        except OSError:  # nobody has the slave open: nothing to carry
            return
        q = self._queue[k]
        q += data
        if self.baud and len(q) > self.buffer_bytes:
            over = len(q) - self.buffer_bytes
            self.dropped[k] += over
            del q[len(q) - over :]  # the newest bytes find the buffer full

    def _give(self, fd: int, k: int, n: int) -> None:
        q = self._queue[k]
        try:
            written = os.write(fd, bytes(q[:n]))
        except BlockingIOError:
            return  # the reader is behind: the bytes wait here (and count against the buffer)
        except OSError:  # the reader went away: what it would have read is lost
            written = n
        del q[:written]
        self.bytes[k] += written
