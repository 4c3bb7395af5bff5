"""``gcs results FILE``: make a Markdown file's measured tables again with their commands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.commands.common import (
    EXIT_INVALID,
)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    res = sub.add_parser(
        "results", help="make a Markdown file's measured tables again with their commands"
    )
    res.add_argument("file", help="e.g. docs/results.md")
    res.add_argument("--only", help="the blocks whose command contains this text")
    res.add_argument("--list", action="store_true", help="print the blocks' commands")
    res.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.tools.results import ResultsError, find_blocks, regenerate

    path = Path(args.file)
    if not path.is_file():
        print(f"gcs results: {args.file}: no such file", file=sys.stderr)
        return EXIT_INVALID
    try:
        blocks = find_blocks(path, path.read_text(encoding="utf-8").splitlines())
        if args.list:
            for b in blocks:
                print(b.command)
            return 0
        return 1 if regenerate(path, args.only) else 0
    except ResultsError as exc:
        print(f"gcs results: {exc}", file=sys.stderr)
        return EXIT_INVALID
