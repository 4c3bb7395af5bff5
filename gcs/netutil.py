"""Finding free loopback ports (for tests, benchmarks and anyone running instances side by side)."""

from __future__ import annotations

import os
import random
import socket
import time

__all__ = ["free_port_block"]


LOW, HIGH = 20000, 32000
"""Blocks are looked for here: below the kernel's ephemeral range (32768 and up), where no
outgoing connection (zenoh's among them) can take a listening port between its choice and its
use."""


def free_port_block(n: int, kind: int = socket.SOCK_DGRAM, host: str = "127.0.0.1") -> int:
    """A base port such that base .. base+n-1 are free for this kind of socket right now,
    within [LOW, HIGH); random, so that processes looking at the same time rarely meet."""
    rng = random.Random(os.getpid() * 1_000_003 + time.monotonic_ns())
    for _ in range(200):
        base = rng.randrange(LOW, HIGH - n)
        socks: list[socket.socket] = []
        try:
            for p in range(base, base + n):
                t = socket.socket(socket.AF_INET, kind)
                socks.append(t)
                t.bind((host, p))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError(f"no block of {n} free ports in {LOW}..{HIGH}")
