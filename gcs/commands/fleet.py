"""``gcs fleet``: what fleets of real vehicles need.

gcs fleet budget MISSION...      the link budget of missions over serial radios and UDP
gcs fleet discover --listen URL  the vehicles heard on MAVLink endpoints; a fleet file
"""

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
    d = fsub.add_parser(
        "discover",
        help="list the vehicles heard on MAVLink endpoints (system id, autopilot, firmware, "
        "mode, position, battery) and write a fleet file for them",
    )
    d.add_argument(
        "--listen",
        action="append",
        required=True,
        metavar="URL",
        help="an endpoint to listen on: udpin://0.0.0.0:14550 (WiFi, SITL's GCS links), "
        "serial:///dev/ttyUSB0?baud=57600, tcp://HOST:PORT (repeatable)",
    )
    d.add_argument("--seconds", type=float, default=5.0, help="how long to listen (default 5)")
    d.add_argument("--out", metavar="FILE", help="write a fleet file for the vehicles heard")
    d.add_argument(
        "--mission",
        help="name the vehicles after this mission's, in the order of their system ids",
    )
    d.set_defaults(func=discover_main)


def main(args: argparse.Namespace) -> int:
    from gcs.run.link_budget import budget_table

    missions = [load_mission(f) for f in args.missions]
    print(f"*Signed frames{' (no)' if args.unsigned else ''}: a link off loopback needs a key.*")
    print()
    print("\n".join(budget_table(missions, not args.unsigned)))
    return 0


def discover_main(args: argparse.Namespace) -> int:
    import asyncio
    import sys
    from pathlib import Path

    from gcs.commands.common import EXIT_INVALID
    from gcs.mavlink.channel import ChannelError
    from gcs.mavlink.endpoint import EndpointError, parse_endpoint
    from gcs.run.discover import discover, fleet_toml, format_heard

    try:
        endpoints = [parse_endpoint(u) for u in args.listen]
    except EndpointError as exc:
        print(f"gcs fleet discover: --listen {exc}", file=sys.stderr)
        return EXIT_INVALID
    if not args.seconds > 0:
        print(f"gcs fleet discover: --seconds {args.seconds}: must be > 0", file=sys.stderr)
        return EXIT_INVALID
    names = None
    if args.mission is not None:
        names = [v.name for v in load_mission(args.mission).vehicles]
    try:
        heard = asyncio.run(discover(endpoints, args.seconds))
    except ChannelError as exc:
        print(f"gcs fleet discover: {exc}", file=sys.stderr)
        return 1
    if not heard:
        print(f"gcs fleet discover: no vehicle heard in {args.seconds:g} s", file=sys.stderr)
        return 1
    print("\n".join(format_heard(heard)))
    if args.out is not None:
        given = names if names is not None else [f"V{h.sysid}" for h in heard]
        Path(args.out).write_text(fleet_toml(heard, given), encoding="utf-8")
        print(f"wrote {args.out}: {', '.join(given[: len(heard)])}")
        if names is not None and len(heard) < len(names):
            missing = ", ".join(names[len(heard) :])
            print(f"gcs fleet discover: no vehicle heard for {missing}", file=sys.stderr)
            return 1
    return 0
