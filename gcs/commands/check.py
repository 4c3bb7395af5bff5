"""``gcs check MISSION``: validate a mission and print the Lemma 1 quantities."""

from __future__ import annotations

import argparse
import json
import sys

from gcs.commands.common import EXIT_INVALID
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
    c.add_argument(
        "--settle-within",
        type=float,
        metavar="S",
        help="the topology advice's target: eq 29's consensus settled within S seconds "
        "(default: the mission's shortest hold, else duration_s)",
    )
    c.add_argument(
        "--advise-out",
        metavar="FILE",
        help="write the mission with the advised links added to its [network] links",
    )
    c.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.check import check_report, format_report

    m = load_mission(args.mission)
    if args.settle_within is not None and not args.settle_within > 0:
        print(
            f"gcs check: --settle-within: must be > 0 s, got {args.settle_within:g}",
            file=sys.stderr,
        )
        return EXIT_INVALID
    report = check_report(m, args.settle_within)
    lines = []
    if args.fleet is not None:
        from gcs.mission.fleet_file import load_fleet
        from gcs.run.link_budget import budget_rows, format_budget

        rows = budget_rows(m, load_fleet(args.fleet, m))
        report["links"] = rows
        lines = format_budget(rows, m.mission.control_rate_hz)
    print(json.dumps(report, indent=2) if args.json else "\n".join([format_report(report), *lines]))
    if args.advise_out is not None:
        from gcs.link_advice import write_advised

        cs = report["consensus"]
        links = cs["advice"]["links"] if cs else []
        try:
            write_advised(args.mission, args.advise_out, links)
        except (ValueError, OSError) as exc:
            print(f"gcs check: {args.mission}: network.links: {exc}", file=sys.stderr)
            return EXIT_INVALID
        print(f"wrote {args.advise_out}: {len(links)} link{'' if len(links) == 1 else 's'} added")
    return 0
