"""What the gcs commands share: the exit code of a user's mistake and how results are said."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.mission import MissionError
from gcs.viewer import LAYOUT_NAME, MCAP_NAME, LiveView

__all__ = [
    "EXIT_INVALID",
    "add_foxglove_args",
    "add_zenoh_args",
    "live_view",
    "overrides",
    "print_warnings",
    "print_wrote",
    "write_text",
    "zenoh_routers",
]

EXIT_INVALID = 2
"""A user's mistake: one line on stderr, nothing started."""


def overrides(args: argparse.Namespace) -> dict[str, object]:
    """--set KEY=VALUE ... and --seed S as key-path overrides of the mission file."""
    from gcs.mission.overrides import parse_value

    out: dict[str, object] = {}
    for item in args.set or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise MissionError(args.mission, "", f"--set {item!r}: expected KEY=VALUE")
        out[key] = parse_value(value)
    if args.seed is not None:
        out["network.seed"] = args.seed
    return out


def add_zenoh_args(p: argparse.ArgumentParser, who: str = "shards on other hosts") -> None:
    """Where the fleet's zenoh network is: peers on --zenoh-host, or --zenoh-router."""
    from gcs.run.options import RunOptions

    p.add_argument("--zenoh-host", default=RunOptions.zenoh_host)
    p.add_argument("--zenoh-base-port", type=int, default=RunOptions.zenoh_base_port)
    p.add_argument(
        "--zenoh-router",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="connect to this zenoh router (tcp/HOST:PORT, repeatable) as a client instead of "
        f"peering on --zenoh-host: how {who} meet (see gcs router)",
    )


def zenoh_routers(args: argparse.Namespace) -> tuple[str, ...]:
    """--zenoh-router's endpoints, each checked (a mistake: one line)."""
    from gcs.run.gamma_zenoh import valid_endpoint

    for ep in args.zenoh_router:
        if not valid_endpoint(ep):
            raise MissionError(args.mission, "--zenoh-router", "is not tcp/HOST:PORT", ep)
    return tuple(args.zenoh_router)


def add_foxglove_args(p: argparse.ArgumentParser) -> None:
    from gcs.viewer import DEFAULT_PORT

    p.add_argument(
        "--foxglove",
        nargs="?",
        type=int,
        const=DEFAULT_PORT,
        metavar="PORT",
        help="serve the flight live to Foxglove (WebSocket, ws://HOST:PORT; PORT defaults to "
        f"{DEFAULT_PORT}, Foxglove's own default)",
    )
    p.add_argument(
        "--foxglove-host",
        default="127.0.0.1",
        help="address the live view listens on (default loopback only; 0.0.0.0 for all)",
    )
    p.add_argument("--no-mcap", action="store_true", help="do not write flight.mcap")


def live_view(args: argparse.Namespace) -> LiveView | None:
    """--foxglove's live view, its port checked."""
    if args.foxglove is None:
        return None
    if not 0 <= args.foxglove <= 65535:
        raise MissionError(args.mission, "--foxglove", "is not a port", args.foxglove)
    return LiveView(args.foxglove_host, args.foxglove)


def print_wrote(out: Path) -> None:
    """The run's files that are there (flight.mcap unless --no-mcap)."""
    names = ("summary.json", "log.csv", MCAP_NAME, LAYOUT_NAME)
    files = [out / f for f in names if (out / f).is_file()]
    print("wrote " + ", ".join(str(f) for f in files), flush=True)


def spread_figures(s: dict[str, Any]) -> str:
    """The final line's coordination figures: the arrival and passage spreads, and the same
    against the truth where the summary has it (gcs.summary)."""
    from gcs.summary import format_figure as fig

    text = (
        f"arrival spread {fig(s.get('arrival_spread_s'), '.2f')} s, passage spread "
        f"{fig(s.get('passage_spread_s'), '.3f')} s"
    )
    t = s.get("truth")
    if t is not None:
        text += (
            f" (truth: {fig(t['arrival_spread_s'], '.2f')} s, "
            f"{fig(t['passage_spread_s'], '.3f')} s)"
        )
    return text


def print_warnings(s: dict[str, Any]) -> None:
    for w in s.get("warnings", []):
        print(f"warning: {w}")


def write_text(command: str, dest: str | None, text: str) -> bool:
    """``text`` to the file ``dest`` (said), or to standard output without one. False, said
    in one line, when the file's folder does not exist."""
    if dest is None:
        print(text, end="" if text.endswith("\n") else "\n")
        return True
    out = Path(dest)
    if not out.parent.is_dir():
        print(f"gcs {command}: --out {dest!r}: no such folder {str(out.parent)!r}", file=sys.stderr)
        return False
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    return True
