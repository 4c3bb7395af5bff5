"""Finding free loopback ports (for tests, benchmarks and anyone running instances side by side)."""

from __future__ import annotations

import socket

__all__ = ["free_port_block"]


def free_port_block(n: int, kind: int = socket.SOCK_DGRAM, host: str = "127.0.0.1") -> int:
    """A base port such that base .. base+n-1 are free for this kind of socket right now."""
    for _ in range(100):
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind((host, 0))
            base = int(s.getsockname()[1])
        if base + n >= 65000:
            continue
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
    raise RuntimeError(f"no block of {n} free ports")
