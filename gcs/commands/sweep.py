"""``gcs sweep MISSION --runs N``: N seeded runs in batches, and their statistics."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gcs.commands.common import (
    EXIT_INVALID,
)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    sw = sub.add_parser("sweep", help="fly N seeded runs of a mission and print their statistics")
    sw.add_argument("mission")
    sw.add_argument("--runs", type=int, required=True)
    sw.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH",
        help="a value drawn uniformly per run, by key path (repeatable)",
    )
    sw.add_argument("--seed", type=int, default=0, help="run i has network.seed = SEED + i")
    sw.add_argument("--out", required=True, help="folder for sweep.json and sweep.png")
    sw.add_argument(
        "--compare-clock", action="store_true", help="fly every seed with the clock baseline too"
    )
    sw.add_argument("--jobs", type=int, help="processes (default: the machine's cores)")
    sw.add_argument(
        "--dask",
        metavar="SCHEDULER",
        help="run the batches on the Dask cluster of this scheduler (tcp://HOST:8786) instead "
        "of this machine's processes (pip install 'tcpf-gcs[dask]')",
    )
    sw.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.tools.sweep import parse_vary, progress_bar, run_sweep
    from gcs.tools.sweep_report import format_table, plot_sweep

    for flag, value in (("--runs", args.runs), ("--jobs", args.jobs)):
        if value is not None and value < 1:
            print(f"gcs sweep: {flag} must be at least 1 (got {value})", file=sys.stderr)
            return EXIT_INVALID
    try:
        varies = [parse_vary(v) for v in args.vary]
    except ValueError as exc:
        print(f"gcs sweep: {exc}", file=sys.stderr)
        return EXIT_INVALID
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"gcs sweep: --out {args.out!r} is a file, not a folder", file=sys.stderr)
        return EXIT_INVALID
    from gcs.tools.sweep_dask import DaskError

    try:
        report = run_sweep(
            args.mission,
            args.runs,
            varies,
            seed=args.seed,
            compare_clock=args.compare_clock,
            jobs=args.jobs,
            progress=progress_bar if sys.stderr.isatty() else None,
            dask_scheduler=args.dask,
        )
    except DaskError as exc:
        print(f"gcs sweep: {exc}", file=sys.stderr)
        return EXIT_INVALID
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(report, indent=2))
    plot_sweep(report, out / "sweep.png")
    print(format_table(report))
    where = f"worker threads of {args.dask}" if args.dask else "processes"
    print(
        f"{len(report['runs'])} runs in {report['wall_time_s']:.1f} s on {report['jobs']} "
        f"{where}; wrote {out / 'sweep.json'} and {out / 'sweep.png'}"
    )
    return 0
