"""``gcs plot DIR``: PNG figures from a run folder's log.csv."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.commands.common import (
    EXIT_INVALID,
)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    pl = sub.add_parser("plot", help="write PNG figures from a run folder's log.csv")
    pl.add_argument("dir")
    pl.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.tools.plot import plot_run

    run_dir = Path(args.dir)
    if not (run_dir / "log.csv").is_file():
        print(f"gcs plot: {run_dir}: no log.csv in this folder", file=sys.stderr)
        return EXIT_INVALID
    for p in plot_run(run_dir):
        print(f"wrote {p}")
    return 0
