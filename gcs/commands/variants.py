"""``gcs variants MISSION``: a mission under every coordination variant."""

from __future__ import annotations

import argparse

from gcs.mission import load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    va = sub.add_parser("variants", help="fly a mission under every coordination variant")
    va.add_argument("mission")
    va.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.check import validate_feasibility
    from gcs.tools.variants import format_table, run_variants

    mission = load_mission(args.mission)
    validate_feasibility(mission)
    print(format_table(run_variants(mission)))
    return 0
