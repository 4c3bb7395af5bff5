"""Hosts of their own for tests: network namespaces, each with a veth address, made by the test
and removed after it. Skipped, saying why, where namespaces cannot be made (not root, no
``ip``)."""

from __future__ import annotations

import contextlib
import os
import random
import shutil
import subprocess
from collections.abc import Iterator

import pytest

__all__ = ["two_hosts", "three_hosts", "make_hosts"]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@contextlib.contextmanager
def make_hosts(n: int) -> Iterator[list[tuple[str, str, str]]]:
    """n namespaces, each (name, its address, the address of the namespace that made them on
    its link); they reach that namespace only, not each other."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2's ip")
    tag = f"{os.getpid() % 10000}{random.randrange(100)}"
    net = random.randrange(16, 250)
    hosts, made = [], []
    try:
        for k in range(1, n + 1):
            ns, veth = f"tcpf{tag}h{k}", f"tv{tag}h{k}"
            _ip("netns", "add", ns)
            made.append(("netns", ns))
            _ip("link", "add", veth, "type", "veth", "peer", "name", f"{veth}n")
            made.append(("link", veth))
            _ip("link", "set", f"{veth}n", "netns", ns)
            _ip("addr", "add", f"10.{net}.{k}.1/24", "dev", veth)
            _ip("link", "set", veth, "up")
            _ip("-n", ns, "addr", "add", f"10.{net}.{k}.2/24", "dev", f"{veth}n")
            _ip("-n", ns, "link", "set", f"{veth}n", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            hosts.append((ns, f"10.{net}.{k}.2", f"10.{net}.{k}.1"))
    except subprocess.CalledProcessError as exc:
        _remove(made)
        pytest.skip(f"cannot make network namespaces here: {exc.stderr.strip()}")
    try:
        yield hosts
    finally:
        _remove(made)


@pytest.fixture
def two_hosts() -> Iterator[list[tuple[str, str, str]]]:
    """Two namespaces, each (name, its address, the router's address on its link)."""
    with make_hosts(2) as hosts:
        yield hosts


@pytest.fixture
def three_hosts() -> Iterator[list[tuple[str, str, str]]]:
    """Three: two for a fleet's shards, one for an outsider on the same router."""
    with make_hosts(3) as hosts:
        yield hosts


def _remove(made: list[tuple[str, str]]) -> None:
    for kind, name in reversed(made):
        if kind == "link":
            subprocess.run(["ip", "link", "del", name], capture_output=True)
        else:
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
