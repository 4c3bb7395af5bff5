"""A serial cable between two programs on this machine: two ptys joined back to back.

Each end is a device path (``/dev/pts/N``) that a program opens as its serial port
(``serial:///dev/pts/N?baud=...``). A thread copies what one end writes to the other,
optionally at a baud rate (10 bits a byte on the wire, as 8N1), so that a link can be as slow
as a telemetry radio (one thread for both directions: a slow direction holds the other up,
as on a half-duplex radio). The slaves are kept open here, so that an end that is closed and opened
again (a program restarted) finds its pty still there.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty

from gcs.realtime import raise_priority

__all__ = ["PtyCable"]


class PtyCable:
    def __init__(self, baud: int | None = None) -> None:
        self.baud = baud
        self._ends = [os.openpty(), os.openpty()]
        for _, slave in self._ends:
            tty.setraw(slave)  # no echo, no line editing before a program opens it
        self.paths = [os.ttyname(slave) for _, slave in self._ends]
        self.bytes = [0, 0]
        """Bytes carried from end 0 to 1 and from 1 to 0."""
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
        per_byte = 10.0 / self.baud if self.baud else 0.0
        free_at = [0.0, 0.0]  # when each direction's wire is free again
        while not self._stop.is_set():
            ready, _, _ = select.select(masters, [], [], 0.05)
            for m in ready:
                k = masters.index(m)
                try:
                    data = os.read(m, 4096)
                except OSError:  # nobody has the slave open: nothing to carry
                    continue
                if per_byte:
                    now = time.monotonic()
                    start = max(now, free_at[k])
                    free_at[k] = start + len(data) * per_byte
                    if free_at[k] > now:
                        time.sleep(free_at[k] - now)
                self._write(masters[1 - k], data)
                self.bytes[k] += len(data)

    @staticmethod
    def _write(fd: int, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(fd, view)
            except BlockingIOError:
                time.sleep(0.001)
                continue
            except OSError:  # the reader went away: what it would have read is lost
                return
            view = view[n:]
