"""``gcs autopilots MISSION...``: gcs run on vehicle-sim's inner-loop models and on PX4 SITL."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.commands.common import (
    EXIT_INVALID,
)
from gcs.mission import load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    ap = sub.add_parser(
        "autopilots",
        help="fly missions with gcs run on vehicle-sim's inner-loop models and on PX4 SITL, "
        "and print the table",
    )
    ap.add_argument("missions", nargs="+")
    ap.add_argument(
        "--px4",
        nargs="?",
        const="",
        metavar="DIR",
        help="add PX4 SITL SIH rows (DIR: a PX4 SITL build; default $TCPF_PX4_SITL)",
    )
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--out", help="keep every run's folder under OUT/<mission>/<row>")
    ap.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.check import validate_feasibility
    from gcs.run.px4_sitl import Px4Error, check_px4_mission, px4_dir
    from gcs.tools.autopilots import run_autopilots

    build = None
    for path in args.missions:  # every file checked before anything flies
        m = load_mission(path)
        validate_feasibility(m)
        if args.px4 is not None:
            try:
                build = px4_dir(args.px4)
                check_px4_mission(m, list(m.vehicles), True)
            except Px4Error as exc:
                print(f"gcs autopilots: {exc}", file=sys.stderr)
                return EXIT_INVALID
    json_out = Path(args.json) if args.json else None
    out = Path(args.out) if args.out else None
    print(run_autopilots([Path(p) for p in args.missions], build, json_out, out))
    return 0
