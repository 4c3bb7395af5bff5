"""gcs.machine: the CPU a process may use, read from its cgroups (v1 and v2 trees made in a
temporary folder), and measured inside a real quota where one can be made."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gcs.machine import cgroup_quota_cores, usable_cores
from tests import cpu_quota


def _write(path: Path, **files: str) -> None:
    path.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (path / name.replace("_", ".", 1)).write_text(text)


def test_v2_the_tightest_quota_on_the_way_to_the_root(tmp_path):
    (tmp_path / "cgroup.controllers").write_text("cpu memory\n")
    _write(tmp_path / "ci", cpu_max="150000 100000\n")
    _write(tmp_path / "ci" / "job", cpu_max="max 100000\n")
    assert cgroup_quota_cores("0::/ci/job\n", tmp_path) == pytest.approx(1.5)
    _write(tmp_path / "ci" / "job", cpu_max="50000 100000\n")
    assert cgroup_quota_cores("0::/ci/job\n", tmp_path) == pytest.approx(0.5)


def test_v1_cfs_quota_and_no_quota(tmp_path):
    proc = "4:memory:/x\n1:cpu,cpuacct:/grp\n0::/\n"
    _write(tmp_path / "cpu", cpu_cfs_quota_us="-1\n", cpu_cfs_period_us="100000\n")
    _write(tmp_path / "cpu" / "grp", cpu_cfs_quota_us="-1\n", cpu_cfs_period_us="100000\n")
    assert cgroup_quota_cores(proc, tmp_path) is None
    _write(tmp_path / "cpu" / "grp", cpu_cfs_quota_us="100000\n", cpu_cfs_period_us="100000\n")
    assert cgroup_quota_cores(proc, tmp_path) == pytest.approx(1.0)


def test_nothing_readable_is_no_quota(tmp_path):
    assert cgroup_quota_cores("0::/\n1:cpu:/a/b\n", tmp_path) is None
    assert usable_cores() > 0


@pytest.mark.skipif(cpu_quota.unavailable() is not None, reason=str(cpu_quota.unavailable()))
def test_a_process_inside_a_quota_sees_it():
    code = "from gcs.machine import usable_cores; print(usable_cores())"
    with cpu_quota.CpuQuota(0.5) as q:
        p = q.popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
        out, _ = p.communicate(timeout=60)
    assert float(out) == pytest.approx(min(0.5, usable_cores()))
