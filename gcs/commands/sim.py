"""``gcs sim MISSION``: fly a mission in the deterministic in-process simulation."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.commands.common import (
    overrides,
    print_warnings,
    print_wrote,
    spread_figures,
)
from gcs.mission import load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser("sim", help="fly a mission in a deterministic in-process simulation")
    s.add_argument("mission")
    s.add_argument("--out", help="output folder (default runs/<name>-sim)")
    s.add_argument("--plot", action="store_true", help="also write the figures")
    s.add_argument("--seed", type=int, help="the mission's network.seed (loss, estimator errors)")
    s.add_argument("--no-mcap", action="store_true", help="do not write flight.mcap")
    s.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a value of the file by key path, e.g. vehicles[1].initial_position_m[0]=2.7",
    )
    s.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from gcs.check import validate_feasibility
    from gcs.sim.exports import ExportError
    from gcs.sim.runner import run_sim
    from gcs.summary import format_figure as fig

    mission = load_mission(args.mission, overrides(args))
    validate_feasibility(mission)
    out = Path(args.out) if args.out else Path("runs") / f"{mission.mission.name}-sim"
    try:
        result = run_sim(mission, out, mcap=not args.no_mcap)
    except ExportError as exc:  # a full disk, say: what was written stays
        print(f"gcs sim: {out}: {exc}", file=sys.stderr)
        return 1
    s = result.summary
    print(
        f"{s['status']}: {spread_figures(s)}, progress spread "
        f"max {fig(s['progress_spread_max_s'], '.3f')} s, min separation "
        f"{fig(s['min_separation_m'], '.3f')} m, gamma spread "
        f"{fig(s['gamma_spread_final'], '.2e')} s, {fig(s['real_time_factor'], '.1f')}x real time"
    )
    print_warnings(s)
    print_wrote(out)
    if args.plot:
        from gcs.tools.plot import plot_run

        for p in plot_run(out):
            print(f"wrote {p}")
    return 0 if s["status"] == "completed" else 1
