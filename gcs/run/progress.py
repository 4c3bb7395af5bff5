"""The progress line of a flight (``gcs run``, ``gcs agent``, ``gcs monitor``): each vehicle's
phase, gamma, gamma_dot, |e_x| and the links eq 29 uses now, twice a second; rewritten in place
on a terminal, one line each otherwise."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TextIO

import numpy as np

from gcs.flightlog import PHASE_NAMES, StepFrame

__all__ = ["progress_line", "show_progress", "say_on_stderr"]


def progress_line(frame: StepFrame, names: list[str]) -> str:
    ex = np.linalg.norm(frame.vec("ex"), axis=1)
    gamma, gamma_dot = frame.col("gamma"), frame.col("gamma_dot")
    links = frame.linked.sum(axis=1)
    parts = [
        f"{nm}: {PHASE_NAMES[int(frame.phase[i])]} gamma {gamma[i]:6.2f} "
        f"gd {gamma_dot[i]:4.2f} |e_x| {ex[i]:5.2f} links {int(links[i])}"
        for i, nm in enumerate(names)
    ]
    return f"t {frame.t:6.2f}  " + "  ".join(parts)


def say_on_stderr(who: str) -> Callable[[str], None]:
    """How a flight says an event worth a line even with --quiet (a lost vehicle)."""

    def say(line: str) -> None:
        print(f"{who}: {line}", file=sys.stderr, flush=True)

    return say


def show_progress(out: TextIO, line: str) -> None:
    tty = hasattr(out, "isatty") and out.isatty()
    print(("\r\x1b[2K" + line) if tty else line, end="" if tty else "\n", file=out, flush=True)
