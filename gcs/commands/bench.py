"""``gcs bench``: the benchmark figures, and its subcommands for the other benchmarks.

gcs bench [--quick]      the in-process figures: the control step, the exports, gcs sim
gcs bench batch          the physics' vehicle-steps per second, ours against rotorpy's
gcs bench cpu            CPU per vehicle of vehicle-sim and of the service, PX4 SIH beside
gcs bench run            gcs run's figures as the fleet grows and the machine gets busy
gcs bench px4 [DIR]      the TCPF law against PX4's own position controller on PX4 SIH
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from gcs.commands.common import EXIT_INVALID
from gcs.mission import MissionError, load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    b = sub.add_parser("bench", help="print the benchmark figures (and: batch, cpu, run, px4)")
    b.add_argument("--mission", default="configs/square_swap.toml")
    b.add_argument("--quick", action="store_true", help="fewer repetitions")
    b.set_defaults(func=_figures)
    kinds = b.add_subparsers(dest="kind", metavar="{batch,cpu,run,px4}")
    ba = kinds.add_parser(
        "batch",
        help="the physics' vehicle-steps per second for 4, 64 and 1024 vehicles, against "
        "rotorpy's batched simulator (pip install 'rotorpy[batched]>=2.1,<3')",
    )
    ba.add_argument("--quick", action="store_true", help="fewer repetitions")
    ba.set_defaults(func=_batch)
    cpu = kinds.add_parser(
        "cpu",
        help="CPU per vehicle of vehicle-sim and of the service, idle and in flight, for 1, 4, "
        "16 and 64 vehicles, with PX4 SITL SIH's beside them when --px4 DIR or $TCPF_PX4_SITL "
        "names a build",
    )
    cpu.add_argument("--quick", action="store_true", help="fewer sizes, shorter windows")
    cpu.add_argument("--px4", nargs="?", const="", metavar="DIR", help="a PX4 SITL build")
    cpu.set_defaults(func=_cpu)
    run = kinds.add_parser(
        "run",
        help="gcs run's figures for ring fleets of --sizes, and square_swap beside busy "
        "processes and with the service frozen once",
    )
    run.add_argument("--quick", action="store_true", help="shorter runs")
    run.add_argument("--sizes", default="4,16,32,64", help="fleet sizes")
    run.add_argument("--json", help="also write the rows to this file")
    run.add_argument("--keep", help="keep every run's folder under KEEP")
    run.set_defaults(func=_run)
    px4 = kinds.add_parser(
        "px4",
        help="the TCPF law against PX4's own position controller on PX4 SIH, side by side",
    )
    px4.add_argument(
        "px4",
        nargs="?",
        default="",
        metavar="DIR",
        help="a PX4 SITL build (default $TCPF_PX4_SITL)",
    )
    px4.add_argument("--mission", default="configs/square_swap.toml")
    px4.add_argument("--vehicle", default="A", help="whose path is flown")
    px4.add_argument("--position-only", action="store_true", help="PX4 gets positions only")
    px4.add_argument("--repeat", type=int, default=1, help="runs, each printed")
    px4.set_defaults(func=_px4)


def _figures(args: argparse.Namespace) -> int:
    from gcs.tools.bench import run_benchmarks

    return run_benchmarks(Path(args.mission), quick=args.quick)


def _batch(args: argparse.Namespace) -> int:
    from gcs.tools.bench_batch import batch_rows, format_batch

    print(format_batch(batch_rows(quick=args.quick)))
    return 0


def _run(args: argparse.Namespace) -> int:
    """gcs run's figures for ring fleets, and square_swap beside busy processes and stalled."""
    import tempfile

    from gcs.tools.bench_run import default_cases, run_cases

    try:
        sizes = tuple(int(x) for x in args.sizes.split(",") if x.strip())
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 3:
        raise MissionError(
            "--sizes", "", "expected ring sizes of 3 or more, such as 4,16", args.sizes
        )
    with tempfile.TemporaryDirectory() as work:
        rows = run_cases(
            default_cases(Path(work), sizes, args.quick), Path(args.keep) if args.keep else None
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0


def _cpu(args: argparse.Namespace) -> int:
    """CPU per vehicle of vehicle-sim and the service, PX4 SIH's beside (gcs.tools.bench_cpu)."""
    from gcs.run.px4_sitl import PX4_ENV, Px4Error, px4_dir
    from gcs.tools.bench_cpu import SIZES, cpu_rows, format_cpu, machine_speed, px4_figures

    build = None
    if args.px4 is not None or os.environ.get(PX4_ENV):
        try:
            build = px4_dir(args.px4)
        except Px4Error as exc:
            print(f"gcs bench: {exc}", file=sys.stderr)
            return EXIT_INVALID
    speed = machine_speed()
    sizes = (1, 4) if args.quick else SIZES
    rows = cpu_rows(sizes, idle_s=5.0 if args.quick else 15.0)
    px4 = px4_figures(build, idle_s=5.0 if args.quick else 15.0) if build is not None else None
    print(format_cpu(rows, speed, px4))
    return 0


def _px4(args: argparse.Namespace) -> int:
    """Our law against PX4's position controller on PX4 SIH (gcs.tools.px4_peer), printed."""
    from gcs.run.px4_sitl import Px4Error, px4_dir
    from gcs.tools.px4_peer import run_px4_peer

    try:
        build = px4_dir(args.px4)
    except Px4Error as exc:
        print(f"gcs bench: {exc}", file=sys.stderr)
        return EXIT_INVALID
    load_mission(args.mission)  # a broken file is one line and exit 2, before PX4 starts
    for k in range(args.repeat):
        r = run_px4_peer(build, Path(args.mission), args.vehicle, args.position_only)
        ff = "position only" if args.position_only else "position, velocity, acceleration"
        print(
            f"run {k + 1}: vehicle {args.vehicle}'s x_d(t) on PX4 SIH, errors against each "
            f"vehicle's own ODOMETRY over the path: TCPF law RMS {r.ours_rms_m:.3f} m "
            f"(max {r.ours_max_m:.3f}); PX4 position controller ({ff}; type_mask "
            f"{r.type_mask}) RMS {r.px4_rms_m:.3f} m (max {r.px4_max_m:.3f}); ratio "
            f"{r.ratio:.2f} (target <= 0.5)",
            flush=True,
        )
    return 0
