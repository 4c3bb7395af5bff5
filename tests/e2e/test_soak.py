"""Soak: the dropout mission flown ten times in a row by one ``gcs run`` process (``--repeat``),
with the process's open files, child processes, threads and memory printed before and after
every run. Skipped unless TCPF_SOAK=1 (about ten minutes):

    TCPF_SOAK=1 python -m pytest -m soak -s tests/e2e/test_soak.py
"""

from __future__ import annotations

import json
import os
import re

import pytest

from tests.helpers import CONFIGS, gcs_cli, port_args

RUNS = 10

pytestmark = [
    pytest.mark.soak,
    pytest.mark.skipif(os.environ.get("TCPF_SOAK") != "1", reason="soak: set TCPF_SOAK=1"),
    pytest.mark.timeout(RUNS * 120),
]

_LINE = re.compile(
    r"resources (?:before|after) run (\d+): fds (\d+), child processes (\d+), "
    r"threads (\d+), rss ([\d.]+) MB, python blocks (\d+)"
)


def test_ten_dropout_missions_in_one_process_leak_nothing(tmp_path):
    out = tmp_path / "soak"
    r = gcs_cli(
        "run",
        CONFIGS / "square_swap_dropouts.toml",
        "--out",
        out,
        "--quiet",
        "--count",
        "4",
        "--repeat",
        RUNS,
        *port_args(),
        timeout=RUNS * 110,
    )
    print(r.stdout)
    counts = [tuple(float(g) for g in m.groups()[1:]) for m in _LINE.finditer(r.stdout)]
    assert len(counts) == RUNS + 1, r.stderr[-3000:]
    statuses = [json.loads((out / f"{k:02d}" / "summary.json").read_text()) for k in range(1, 11)]
    assert [s["status"] for s in statuses] == ["completed"] * RUNS, r.stderr[-3000:]
    assert r.returncode == 0
    after_first, last = counts[1], counts[-1]
    # every simulator started was waited for: no child process, not even a zombie
    assert all(c[1] == 0 for c in counts)
    # what the first run opened for good (zenoh's runtime) stays; nothing piles up after it
    assert last[0] <= after_first[0] + 2, counts
    assert last[2] <= after_first[2] + 4, counts  # zenoh's pool grows and shrinks a little
    # Python objects: what nine more missions leave behind (a leak of one log row per control
    # step would be 20,000 blocks a mission); resident memory also follows the C allocator
    assert last[4] - after_first[4] < 20_000, counts
    assert last[3] - after_first[3] < 60.0, counts  # MB
