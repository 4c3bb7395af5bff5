"""The ``gcs`` command: one module per subcommand in gcs/commands, each with its
``add_parser`` and its ``main``.

    check, sim, sweep, run, agent, monitor, plot, variants, autopilots, bench (batch, cpu,
    run, px4), router, results, layout, generate, keygen, fleet (budget)

A user's mistake (a bad mission file, a missing folder) is one line on stderr and exit code 2;
nothing is started before the mission has been validated. Ctrl-C is exit code 130 (``gcs run``
lands the fleet first and exits with 1).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gcs.commands import (
    agent,
    autopilots,
    bench,
    check,
    fleet,
    generate,
    keygen,
    layout,
    monitor,
    plot,
    results,
    router,
    run,
    sim,
    sweep,
    variants,
)
from gcs.commands.common import EXIT_INVALID
from gcs.mission import MissionError

__all__ = ["main", "build_parser", "COMMANDS"]

COMMANDS = (
    check,
    sim,
    sweep,
    run,
    agent,
    monitor,
    plot,
    variants,
    autopilots,
    bench,
    router,
    results,
    layout,
    generate,
    keygen,
    fleet,
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcs", description="TCPF ground control for quadrotor fleets")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except MissionError as exc:
        print(f"gcs {args.command}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print(f"gcs {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head & co: not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
