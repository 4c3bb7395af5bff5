"""Ending child processes that a command or a test started: SIGTERM to all, then each waited
for, and killed where it does not end in time (never left behind)."""

from __future__ import annotations

import subprocess
from collections.abc import Sequence
from typing import Any

__all__ = ["end_processes"]


def end_processes(procs: Sequence[subprocess.Popen[Any]], timeout_s: float = 10.0) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
