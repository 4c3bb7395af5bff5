"""What this process holds: open file descriptors, live child processes, OS threads, resident
memory and Python's allocated blocks. Read from /proc (Linux); a figure the platform does not
show is None. Printed by ``gcs run --repeat`` so that a soak run shows whether anything leaks
from one mission to the next. Resident memory also moves with the C allocator's arenas (zenoh's
threads each have their own); the count of Python blocks, taken after a full collection, does
not, and is the figure that tells a leak of Python objects.
"""

from __future__ import annotations

import gc
import os
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ResourceCounts", "resource_counts"]

_PROC = Path("/proc")


@dataclass(frozen=True)
class ResourceCounts:
    fds: int | None
    children: int | None
    threads: int | None
    rss_mb: float | None
    py_blocks: int

    def line(self) -> str:
        def f(x: float | None, fmt: str = "d") -> str:
            return "?" if x is None else format(x, fmt)

        return (
            f"fds {f(self.fds)}, child processes {f(self.children)}, "
            f"threads {f(self.threads)}, rss {f(self.rss_mb, '.1f')} MB, "
            f"python blocks {self.py_blocks}"
        )


def _status_field(name: str) -> str | None:
    try:
        for ln in (_PROC / "self" / "status").read_text().splitlines():
            if ln.startswith(name + ":"):
                return ln.split(":", 1)[1].strip()
    except OSError:
        return None
    return None


def _children(pid: int) -> int | None:
    if not _PROC.is_dir():
        return None
    n = 0
    for d in _PROC.iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue  # gone meanwhile
        # the fields after the command name, which is in parentheses and may hold spaces
        fields = stat[stat.rfind(")") + 2 :].split()
        if len(fields) > 1 and int(fields[1]) == pid:
            n += 1  # zombies too: a child never waited for is a leak as well
    return n


def resource_counts() -> ResourceCounts:
    """The counts now (after a full garbage collection)."""
    gc.collect()
    try:
        fds: int | None = len(os.listdir(_PROC / "self" / "fd"))
    except OSError:
        fds = None
    threads = _status_field("Threads")
    rss = _status_field("VmRSS")  # "123456 kB"
    return ResourceCounts(
        fds=fds,
        children=_children(os.getpid()),
        threads=int(threads) if threads else None,
        rss_mb=int(rss.split()[0]) / 1024.0 if rss else None,
        py_blocks=sys.getallocatedblocks(),
    )
