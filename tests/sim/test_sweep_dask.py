"""``gcs sweep --dask``: the batches as tasks of a Dask cluster of two workers that the test
starts itself (``dask scheduler`` and ``dask worker``, as on several machines), against the
same sweep on this machine's processes."""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs.netutil import free_port_block
from tests.helpers import CONFIGS, TWO_IDEAL, gcs_cli

pytest.importorskip("distributed")
pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def _dask(*args: str, log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "distributed.cli." + args[0], *args[1:]],
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
    )


@contextlib.contextmanager
def cluster(tmp_path: Path, workers: int = 2) -> Iterator[str]:
    """A scheduler and ``workers`` single-threaded workers on loopback, every listening port
    below 32768 (a block found free), no dashboards, no nannies; stopped and waited for at
    the end."""
    base = free_port_block(1 + workers, socket.SOCK_STREAM)
    address = f"tcp://127.0.0.1:{base}"
    procs = [
        _dask(
            "dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(base),
            "--no-dashboard",
            log=tmp_path / "scheduler.log",
        )
    ]
    try:
        for w in range(workers):
            procs.append(
                _dask(
                    "dask_worker",
                    address,
                    "--host",
                    "127.0.0.1",
                    "--nthreads",
                    "1",
                    "--worker-port",
                    str(base + 1 + w),
                    "--no-nanny",  # one process a worker: nothing here restarts a worker
                    "--no-dashboard",
                    log=tmp_path / f"worker{w}.log",
                )
            )
        from distributed import Client

        with Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=60)  # the sweep cuts for those it sees
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_a_sweep_on_two_dask_workers_writes_the_local_sweeps_json(tmp_path):
    """The same sweep (a short two-vehicle mission: the engine is the point, not the flight)
    on two local processes and on two Dask workers: the same sweep.json but the time."""
    mission = tmp_path / "two.toml"
    mission.write_text(TWO_IDEAL)
    args = ["sweep", mission, "--runs", "3", "--vary", "gains.k_x=5:7", "--compare-clock"]
    local = gcs_cli(*args, "--jobs", "2", "--out", tmp_path / "local", timeout=240)
    assert local.returncode == 0, local.stderr
    with cluster(tmp_path) as address:
        t0 = time.perf_counter()
        remote = gcs_cli(*args, "--dask", address, "--out", tmp_path / "dask", timeout=240)
        took = time.perf_counter() - t0
    assert remote.returncode == 0, remote.stderr + (tmp_path / "scheduler.log").read_text()
    assert "2 worker threads of tcp://127.0.0.1" in remote.stdout
    a = json.loads((tmp_path / "local" / "sweep.json").read_text())
    b = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert a["wall_time_s"] > 0 and b["wall_time_s"] > 0
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert json.dumps(a, indent=2) == json.dumps(b, indent=2)  # the same bytes but the time
    assert len(b["runs"]) == 6 and {r["status"] for r in b["runs"]} <= {"completed", "degraded"}
    print(f"\n6 runs: local {a['jobs']} processes, Dask 2 workers in {took:.1f} s")


def test_a_scheduler_that_is_not_there_is_one_line_and_exit_2(tmp_path):
    port = free_port_block(1, socket.SOCK_STREAM)  # free: nothing listens there
    r = gcs_cli(
        "sweep",
        CONFIGS / "square_swap.toml",
        "--runs",
        "1",
        "--out",
        tmp_path / "s",
        "--dask",
        f"tcp://127.0.0.1:{port}",
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().count("\n") == 0 and "no scheduler" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "s" / "sweep.json").exists()
