"""What the gcs commands share: the exit code of a user's mistake and how results are said."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.mission import MissionError
from gcs.viewer import LAYOUT_NAME, MCAP_NAME

__all__ = ["EXIT_INVALID", "overrides", "print_warnings", "print_wrote", "write_text"]

EXIT_INVALID = 2
"""A user's mistake: one line on stderr, nothing started."""


def overrides(args: argparse.Namespace) -> dict[str, object]:
    """--set KEY=VALUE ... and --seed S as key-path overrides of the mission file."""
    from gcs.mission.overrides import parse_value

    out: dict[str, object] = {}
    for item in args.set or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise MissionError(args.mission, "", f"--set {item!r}: expected KEY=VALUE")
        out[key] = parse_value(value)
    if args.seed is not None:
        out["network.seed"] = args.seed
    return out


def print_wrote(out: Path) -> None:
    """The run's files that are there (flight.mcap unless --no-mcap)."""
    names = ("summary.json", "log.csv", MCAP_NAME, LAYOUT_NAME)
    files = [out / f for f in names if (out / f).is_file()]
    print("wrote " + ", ".join(str(f) for f in files), flush=True)


def print_warnings(s: dict[str, Any]) -> None:
    for w in s.get("warnings", []):
        print(f"warning: {w}")


def write_text(command: str, dest: str | None, text: str) -> bool:
    """``text`` to the file ``dest`` (said), or to standard output without one. False, said
    in one line, when the file's folder does not exist."""
    if dest is None:
        print(text, end="" if text.endswith("\n") else "\n")
        return True
    out = Path(dest)
    if not out.parent.is_dir():
        print(f"gcs {command}: --out {dest!r}: no such folder {str(out.parent)!r}", file=sys.stderr)
        return False
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    return True
