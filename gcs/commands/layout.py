"""``gcs layout MISSION``: the Foxglove layout for a mission's flight.mcap and live view."""

from __future__ import annotations

import argparse

from gcs.commands.common import (
    EXIT_INVALID,
    write_text,
)
from gcs.mission import load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    lay = sub.add_parser(
        "layout", help="write the Foxglove layout for a mission's flight.mcap and live view"
    )
    lay.add_argument("mission")
    lay.add_argument("--out", help="layout file to write (default: standard output)")
    lay.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.viewer.layout import layout_json

    mission = load_mission(args.mission)
    names = [v.name for v in mission.vehicles]
    return 0 if write_text("layout", args.out, layout_json(names)) else EXIT_INVALID
