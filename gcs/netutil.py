"""Finding free loopback ports (for tests, benchmarks and anyone running instances side by side)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import socket
import time
from collections.abc import Iterator

__all__ = ["free_port_block", "release_port_blocks", "CLAIMS_ENV"]


LOW, HIGH = 20000, 32000
"""Blocks are looked for here: below the kernel's ephemeral range (32768 and up), where no
outgoing connection (zenoh's among them) can take a listening port between its choice and its
use."""
CLAIMS_ENV = "TCPF_PORT_CLAIMS"
"""A file shared by processes that pick blocks at once (a test run's workers). Each block
handed out is written there with the process that took it, and no other process is handed a
block that overlaps it until that one releases it (:func:`release_port_blocks`) or ends.
Without it, a block chosen but not yet bound, or let go between two flights of one process
(``gcs run --repeat``), looks free to the others: a test run once saw a simulator's port taken
in that second."""


def free_port_block(n: int, kind: int = socket.SOCK_DGRAM, host: str = "127.0.0.1") -> int:
    """A base port such that base .. base+n-1 are free for this kind of socket right now,
    within [LOW, HIGH), and claimed by no live process of :data:`CLAIMS_ENV`'s file; random,
    so that processes looking at the same time rarely meet."""
    rng = random.Random(os.getpid() * 1_000_003 + time.monotonic_ns())
    with _claims() as claims:
        for _ in range(200):
            base = rng.randrange(LOW, HIGH - n)
            if any(b < base + n and base < b + m for _, b, m in claims) or not _free(
                base, n, kind, host
            ):
                continue
            claims.append((os.getpid(), base, n))
            return base
    raise RuntimeError(f"no block of {n} free ports in {LOW}..{HIGH}")


def release_port_blocks() -> None:
    """This process's claims in :data:`CLAIMS_ENV`'s file let go (its ports bound or done with)."""
    with _claims() as claims:
        claims[:] = [c for c in claims if c[0] != os.getpid()]


def _free(base: int, n: int, kind: int, host: str) -> bool:
    socks: list[socket.socket] = []
    try:
        for p in range(base, base + n):
            t = socket.socket(socket.AF_INET, kind)
            socks.append(t)
            t.bind((host, p))
        return True
    except OSError:
        return False
    finally:
        for t in socks:
            t.close()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


@contextlib.contextmanager
def _claims() -> Iterator[list[tuple[int, int, int]]]:
    """The live claims (pid, base, n) of :data:`CLAIMS_ENV`'s file, locked, written back as
    the caller leaves them; an empty list that goes nowhere without the variable."""
    path = os.environ.get(CLAIMS_ENV)
    if not path:
        yield []
        return
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        fh.seek(0)
        rows = [tuple(int(x) for x in line.split()) for line in fh if line.strip()]
        claims = [(r[0], r[1], r[2]) for r in rows if len(r) == 3 and _alive(r[0])]
        yield claims
        fh.seek(0)
        fh.truncate()
        fh.writelines(f"{pid} {base} {n}\n" for pid, base, n in claims)
