"""``gcs check MISSION``: validate a mission and print the Lemma 1 quantities."""

from __future__ import annotations

import argparse
import json

from gcs.mission import load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser("check", help="validate a mission and print the Lemma 1 quantities")
    c.add_argument("mission")
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.check import check_report, format_report

    report = check_report(load_mission(args.mission))
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0
