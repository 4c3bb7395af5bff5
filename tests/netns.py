"""Hosts of their own for tests: network namespaces, each with a veth address, made by the test
and removed after it. Skipped, saying why, where namespaces cannot be made (not root, no
``ip``)."""

from __future__ import annotations

import contextlib
import functools
import os
import random
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

__all__ = [
    "two_hosts",
    "three_hosts",
    "make_hosts",
    "zenoh_router",
    "Router",
    "namespaces_unavailable",
]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@functools.cache
def namespaces_unavailable() -> str | None:
    """Why network namespaces cannot be made here (None: they can; one is made and removed to
    know)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return "network namespaces need root and iproute2's ip"
    ns = f"tcpfprobe{os.getpid() % 100000}"
    try:
        _ip("netns", "add", ns)
    except subprocess.CalledProcessError as exc:
        return f"cannot make network namespaces here: {exc.stderr.strip()}"
    _ip("netns", "del", ns)
    return None


@contextlib.contextmanager
def make_hosts(n: int) -> Iterator[list[tuple[str, str, str]]]:
    """n namespaces, each (name, its address, the address of the namespace that made them on
    its link); they reach that namespace only, not each other."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip(str(namespaces_unavailable()))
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


def _listening(host: str, port: int, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex((host, port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"no router on {host}:{port} after {timeout} s")


@dataclass
class Router:
    proc: subprocess.Popen[str]
    out: str = ""
    err: str = ""
    """What it printed, once ended."""


@contextlib.contextmanager
def zenoh_router(port: int, reach: str) -> Iterator[Router]:
    """``gcs router`` listening on TCP ``port`` of every address of this namespace, waited
    for at ``reach`` (an address the hosts reach it by); ended, and its output kept, on exit."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "router", "--listen", f"tcp/0.0.0.0:{port}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    r = Router(proc)
    try:
        _listening(reach, port)
        yield r
    finally:
        proc.terminate()
        r.out, r.err = proc.communicate(timeout=20)
