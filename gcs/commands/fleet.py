"""``gcs fleet budget MISSION...``: the link budget of missions over serial radios and UDP."""

from __future__ import annotations

import argparse

from gcs.mission import load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    f = sub.add_parser("fleet", help="what fleets of real vehicles need: the link budget")
    fsub = f.add_subparsers(dest="fleet_command", required=True)
    b = fsub.add_parser(
        "budget",
        help="the bytes a second the missions' MAVLink needs on radios of 57,600, 115,200 and "
        "921,600 baud and on UDP, and the highest control rate that fits each",
    )
    b.add_argument("missions", nargs="+", metavar="MISSION")
    b.add_argument(
        "--unsigned", action="store_true", help="without the 13 bytes of signature a frame"
    )
    b.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.run.link_budget import budget_table

    missions = [load_mission(f) for f in args.missions]
    print(f"*Signed frames{' (no)' if args.unsigned else ''}: a link off loopback needs a key.*")
    print()
    print("\n".join(budget_table(missions, not args.unsigned)))
    return 0
