"""A slower machine on any day: run a process inside a CPU quota (a cgroup).

``CpuQuota(cores)`` makes a cgroup whose processes share ``cores`` of CPU time (cgroup v2's
``cpu.max``, or v1's ``cpu.cfs_quota_us`` where the machine mounts the v1 cpu controller);
``popen`` starts a command inside it, so that the command and every process it starts are
throttled together; ``throttled_s`` says how long the kernel held them back. The group's
weight is raised well above a process's (v2 ``cpu.weight``, v1 ``cpu.shares``): without it
the group counts as one process against every busy process of the machine (a CI run's other
test workers) and gets a fraction of its quota, a busy machine rather than a slower one
(measured: 90 deadline misses in 1,868 steps with 0 s throttled, the group starved, not
capped). With it the group has ``cores`` of its own, and no more. Where no such
group can be made (no cgroup file system, no permission), ``unavailable()`` gives the reason,
for a test to skip with. The group is removed on exit.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

__all__ = ["CpuQuota", "unavailable"]

PERIOD_US = 100_000
WEIGHT_V2, SHARES_V1 = 10_000, 262_144
"""The largest weights the kernel takes (a process's are 100 and 1,024)."""
_V2 = Path("/sys/fs/cgroup")
_V1 = Path("/sys/fs/cgroup/cpu")


def _root() -> tuple[Path, int] | None:
    """Where a CPU-limited group can be made, and its cgroup version."""
    if (_V2 / "cgroup.controllers").exists() and "cpu" in (_V2 / "cgroup.controllers").read_text():
        return _V2, 2
    if (_V1 / "cpu.cfs_quota_us").exists():
        return _V1, 1
    return None


def unavailable() -> str | None:
    """Why no CPU quota can be made here, or None."""
    root = _root()
    if root is None:
        return "no cgroup cpu controller (neither v2 cpu.max nor v1 cpu.cfs_quota_us)"
    probe = root[0] / f"tcpf-probe-{os.getpid()}"
    try:
        probe.mkdir()
    except OSError as exc:
        return f"cannot make a cgroup under {root[0]}: {exc.strerror or exc}"
    probe.rmdir()
    return None


class CpuQuota:
    def __init__(self, cores: float) -> None:
        root = _root()
        if root is None:
            raise RuntimeError(unavailable())
        self.dir, self.version = root[0] / f"tcpf-quota-{os.getpid()}-{id(self)}", root[1]
        self.cores = cores

    def __enter__(self) -> CpuQuota:
        self.dir.mkdir()
        quota = int(self.cores * PERIOD_US)
        if self.version == 2:
            (self.dir / "cpu.max").write_text(f"{quota} {PERIOD_US}")
            (self.dir / "cpu.weight").write_text(str(WEIGHT_V2))
        else:
            (self.dir / "cpu.cfs_period_us").write_text(str(PERIOD_US))
            (self.dir / "cpu.cfs_quota_us").write_text(str(quota))
            (self.dir / "cpu.shares").write_text(str(SHARES_V1))
        return self

    def popen(self, argv: list[str], **kw: Any) -> subprocess.Popen[str]:
        """Start ``argv`` inside the group (it joins before it executes)."""
        procs = str(self.dir / "cgroup.procs")

        def join() -> None:
            with open(procs, "w") as f:
                f.write(str(os.getpid()))

        return subprocess.Popen(argv, preexec_fn=join, text=True, **kw)

    def throttled_s(self) -> float:
        """Time the group's processes were held back by the quota, s."""
        stat = dict(
            line.split() for line in (self.dir / "cpu.stat").read_text().splitlines() if line
        )
        if "throttled_usec" in stat:
            return int(stat["throttled_usec"]) / 1e6
        return int(stat.get("throttled_time", 0)) / 1e9

    def __exit__(self, *exc: object) -> None:
        """Ends what is left in the group (a command that outlived its test), then removes it."""
        deadline = time.monotonic() + 5.0
        while (pids := (self.dir / "cgroup.procs").read_text().split()) and (
            time.monotonic() < deadline
        ):
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(int(pid), signal.SIGKILL)
            time.sleep(0.05)
        with contextlib.suppress(OSError):
            self.dir.rmdir()
