"""``gcs check MISSION``: validate a mission and print the Lemma 1 quantities."""

from __future__ import annotations

import argparse
import json

from gcs.mission import load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser("check", help="validate a mission and print the Lemma 1 quantities")
    c.add_argument("mission")
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.add_argument(
        "--fleet",
        metavar="FILE",
        help="a fleet file too: the bytes a second each MAVLink link must carry at the "
        "mission's rates, against what it can",
    )
    c.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.check import check_report, format_report

    m = load_mission(args.mission)
    report = check_report(m)
    lines = []
    if args.fleet is not None:
        from gcs.mission.fleet_file import load_fleet
        from gcs.run.link_budget import budget_rows, format_budget

        rows = budget_rows(m, load_fleet(args.fleet, m))
        report["links"] = rows
        lines = format_budget(rows, m.mission.control_rate_hz)
    print(json.dumps(report, indent=2) if args.json else "\n".join([format_report(report), *lines]))
    return 0
