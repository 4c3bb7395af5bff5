"""``gcs monitor MISSION``: the ground's view of a fleet whose law flies onboard (gcs agent) or
in shards (gcs run --publish-state): progress, Foxglove live, flight.mcap, log.csv and a fleet
summary, from what the vehicles publish over zenoh (gcs.monitor)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.commands.common import add_foxglove_args, add_zenoh_args, live_view, zenoh_routers
from gcs.mission import MissionError, load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gcs.monitor.options import MonitorOptions

    mo = sub.add_parser(
        "monitor", help="watch a fleet flown by gcs agent (or shards): view, log and summary"
    )
    mo.add_argument("mission")
    mo.add_argument("--out", help="output folder (default runs/<mission>-monitor)")
    add_zenoh_args(mo, "the agents and the monitor")
    mo.add_argument(
        "--wait-s",
        type=float,
        default=MonitorOptions.wait_s,
        help="how long to wait for the first vehicle's steps (default %(default)g s)",
    )
    mo.add_argument(
        "--silence-s",
        type=float,
        default=MonitorOptions.silence_s,
        help="after the last step heard, how long to wait for missing summaries "
        "(default %(default)g s)",
    )
    add_foxglove_args(mo)
    mo.add_argument("--quiet", action="store_true", help="no progress lines")
    mo.add_argument(
        "--no-realtime",
        action="store_true",
        help="stay at normal priority (by default it asks for SCHED_FIFO, or nice -10, where "
        "allowed, as gcs run does: a view that falls a second behind fills steps)",
    )
    mo.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import asyncio

    from gcs.check import mission_signing_key
    from gcs.commands.run import print_run
    from gcs.monitor.options import MonitorOptions
    from gcs.monitor.service import monitor_mission
    from gcs.run.errors import StartupError

    mission = load_mission(args.mission)
    key = mission_signing_key(mission)
    routers = zenoh_routers(args)
    for name in ("wait_s", "silence_s"):
        if not getattr(args, name) > 0:
            flag = "--" + name.replace("_", "-")
            raise MissionError(args.mission, flag, "must be > 0", getattr(args, name))
    live = live_view(args)
    out = Path(args.out) if args.out else Path("runs") / f"{mission.mission.name}-monitor"
    opt = MonitorOptions(
        out_dir=out,
        zenoh_host=args.zenoh_host,
        zenoh_base_port=args.zenoh_base_port,
        zenoh_router=routers,
        wait_s=args.wait_s,
        silence_s=args.silence_s,
        progress=None if args.quiet else sys.stdout,
        foxglove=live,
        mcap=not args.no_mcap,
        signing_key=key,
    )
    if not args.no_realtime:
        from gcs.realtime import raise_priority

        raise_priority()  # before zenoh starts its threads, which inherit it
    try:
        s = asyncio.run(monitor_mission(mission, opt))
    except StartupError as exc:
        print(f"gcs monitor: {exc}", file=sys.stderr)
        return 3
    if not args.quiet and sys.stdout.isatty():
        print()
    print_run(s, out)
    return 0 if s["status"] == "completed" else 1
