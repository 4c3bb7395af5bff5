"""Two shards of ``square_swap_held.toml`` (A, B in one ``gcs run``, C, D in another) and what
shows that they coordinated: B is held 3 s in the first shard and C, D wait for it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from tests.helpers import CONFIGS


def fly_shards(
    out: Path,
    common: list[str],
    ab: list[str],
    cd: list[str],
    prefix: tuple[list[str], ...] = ([], []),
    mission: Path = CONFIGS / "square_swap_held.toml",
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Start both shards at once (each command behind its ``prefix``, e.g. ``ip netns exec``),
    wait for both, and return their summaries; a shard that failed is reported with its
    stderr."""
    cmd = [sys.executable, "-m", "gcs", "run", str(mission), "--quiet"]
    procs = {
        name: subprocess.Popen(
            [*pre, *cmd, *common, *own, "--vehicles", vehicles, "--out", str(out / name)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, vehicles, own, pre in (("ab", "A,B", ab, prefix[0]), ("cd", "C,D", cd, prefix[1]))
    }
    try:
        codes = {k: p.wait(timeout=200) for k, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    said = {k: (p.stderr.read() if p.stderr else "")[-2000:] for k, p in procs.items()}
    for k in procs:
        assert (out / k / "summary.json").exists(), said
    sa, sb = (json.loads((out / k / "summary.json").read_text()) for k in ("ab", "cd"))
    how = {k: (s["status"], s.get("warnings"), said[k]) for k, s in (("ab", sa), ("cd", sb))}
    assert codes == {"ab": 0, "cd": 0}, how
    return sa, sb


def assert_they_waited_for_b(sa: dict[str, Any], sb: dict[str, Any]) -> None:
    assert sa["shard"] == ["A", "B"] and sb["shard"] == ["C", "D"]
    assert sa["network"]["gamma_received"] > 0 and sb["network"]["gamma_received"] > 0
    # B is held back 3 s in shard AB; C and D (the other process) waited for it
    arrivals = [v["arrival_time_s"] for v in {**sa["vehicles"], **sb["vehicles"]}.values()]
    assert max(arrivals) - min(arrivals) < 0.3, arrivals
    assert min(arrivals) > 11.0  # everyone slowed down: the clock would arrive at about 10 s
