"""How much CPU this process may use: the cores it may run on, less any CPU quota of its
cgroup (a container's limit, a CI runner's, or tests/cpu_quota.py's "slower machine").

``os.cpu_count()`` counts the machine's cores whatever the quota: inside a one-core quota on a
2-core machine it still says 2, and a default sized from it (vehicle-sim processes, sweep jobs,
test workers) then asks for twice what the process may use. :func:`usable_cores` reads the
quota of every cgroup from this process's own up to the root (cgroup v2's ``cpu.max``, v1's
``cpu.cfs_quota_us`` over ``cpu.cfs_period_us``) and takes the smallest, bounded by the CPU
affinity. No I/O beyond reading /proc and /sys; where neither is there, the affinity alone.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ["usable_cores", "whole_cores", "cgroup_quota_cores"]

CGROUP_ROOT = Path("/sys/fs/cgroup")


def _affinity_cores() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _v2_quota(group: Path) -> float | None:
    """cpu.max of one v2 group: "max 100000" (none) or "QUOTA PERIOD"."""
    try:
        quota, period = (group / "cpu.max").read_text().split()
    except (OSError, ValueError):
        return None
    return None if quota == "max" else int(quota) / int(period)


def _v1_quota(group: Path) -> float | None:
    try:
        quota = int((group / "cpu.cfs_quota_us").read_text())
        period = int((group / "cpu.cfs_period_us").read_text())
    except (OSError, ValueError):
        return None
    return None if quota <= 0 or period <= 0 else quota / period


def _ancestors(root: Path, path: str) -> list[Path]:
    """The group at ``path`` under ``root`` and each of its parents up to ``root``."""
    parts = [p for p in path.strip("/").split("/") if p]
    return [root.joinpath(*parts[:k]) for k in range(len(parts), -1, -1)]


def cgroup_quota_cores(proc_cgroup: str, root: Path = CGROUP_ROOT) -> float | None:
    """The tightest CPU quota along this process's cgroups, in cores (None: none), from the
    text of /proc/self/cgroup (given, so that it can be tested on any machine)."""
    quotas: list[float] = []
    for line in proc_cgroup.splitlines():
        hier, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if hier == "0" and controllers == "":  # v2 (or the hybrid's unified tree)
            base = root if (root / "cgroup.controllers").exists() else root / "unified"
            groups, read = _ancestors(base, path), _v2_quota
        elif "cpu" in controllers.split(","):
            base = root / "cpu"
            if not base.exists():
                base = root / controllers
            groups, read = _ancestors(base, path), _v1_quota
        else:
            continue
        quotas += [q for g in groups if (q := read(g)) is not None]
    return min(quotas) if quotas else None


def usable_cores() -> float:
    """The CPU this process may use, in cores: its affinity, capped by its cgroups' quota."""
    cores = float(_affinity_cores())
    try:
        text = Path("/proc/self/cgroup").read_text()
    except OSError:
        return cores
    quota = cgroup_quota_cores(text)
    return cores if quota is None else max(min(cores, quota), 0.01)


def whole_cores() -> int:
    """:func:`usable_cores` rounded down, at least 1 (a count of processes or workers)."""
    return max(1, math.floor(usable_cores() + 1e-9))
