"""``gcs generate ring --count N``: a generated N-vehicle mission file."""

from __future__ import annotations

import argparse
import sys

from gcs.commands.common import (
    EXIT_INVALID,
    write_text,
)
from gcs.mission import load_mission
from gcs.vehicle_spec import AUTOPILOTS


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    g = sub.add_parser("generate", help="write a generated N-vehicle mission file")
    gsub = g.add_subparsers(dest="kind", required=True)
    ring = gsub.add_parser("ring", help="N vehicles that follow one another around a circle")
    ring.add_argument("--count", type=int, required=True, help="vehicles (>= 3)")
    ring.add_argument("--out", help="mission file to write (default: standard output)")
    ring.add_argument("--spacing-m", type=float, default=2.2, help="neighbours' distance")
    ring.add_argument("--slots", type=int, default=4, help="spacings each vehicle flies")
    ring.add_argument("--duration-s", type=float, default=12.0)
    ring.add_argument("--loss", type=float, default=0.1, help="message loss probability")
    ring.add_argument("--no-dropouts", action="store_true", help="no periodic link dropouts")
    ring.add_argument(
        "--hold-s", type=float, default=2.0, help="the first vehicle held mid-mission (0: none)"
    )
    ring.add_argument("--autopilot", default="first_order", choices=AUTOPILOTS)
    ring.add_argument(
        "--reach", type=int, default=1, help="links to this many neighbours on either side"
    )
    ring.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.mission.generate import RingSpec, ring_mission

    spec = RingSpec(
        count=args.count,
        spacing_m=args.spacing_m,
        slots=args.slots,
        duration_s=args.duration_s,
        loss_probability=args.loss,
        dropouts=not args.no_dropouts,
        hold_vehicle=None if args.hold_s <= 0 else 0,
        hold_s=args.hold_s,
        autopilot=args.autopilot,
        reach=args.reach,
    )
    try:
        text = ring_mission(spec)
    except ValueError as exc:
        print(f"gcs generate: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if not write_text("generate", args.out, text):
        return EXIT_INVALID
    if args.out is not None:
        load_mission(args.out)  # what was written parses as a mission
    return 0
