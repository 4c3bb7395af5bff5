"""``gcs router``: a zenoh router that shards on several hosts connect to."""

from __future__ import annotations

import argparse
import sys

from gcs.commands.common import (
    EXIT_INVALID,
)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    ro = sub.add_parser("router", help="run a zenoh router that shards on several hosts connect to")
    ro.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="where to listen (tcp/HOST:PORT, repeatable; default tcp/0.0.0.0:7447)",
    )
    ro.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import signal
    import threading

    import zenoh

    from gcs.run.gamma_zenoh import router_config, valid_endpoint

    listen = args.listen or ["tcp/0.0.0.0:7447"]
    for ep in listen:
        if not valid_endpoint(ep):
            print(f"gcs router: --listen {ep!r}: is not tcp/HOST:PORT", file=sys.stderr)
            return EXIT_INVALID
    from gcs.realtime import raise_priority

    # gamma passes through here between hosts: the router's threads (made by zenoh.open, which
    # inherit this one's scheduling) get the priority the agents' loops have
    priority = raise_priority()
    try:
        session = zenoh.open(router_config(listen))
    except zenoh.ZError as exc:
        print(f"gcs router: cannot listen on {', '.join(listen)}: {exc}", file=sys.stderr)
        return 3
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"gcs router: zenoh router listening on {', '.join(listen)} at {priority}", flush=True)
    stop.wait()
    session.close()
    return 0
