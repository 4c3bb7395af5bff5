"""``gcs generate ring --count N``, ``gcs generate transition --from F --to F`` and ``gcs
generate formation grid|circle``: generated N-vehicle mission files and position sets."""

from __future__ import annotations

import argparse
import sys

from gcs.commands.common import (
    EXIT_INVALID,
    write_text,
)
from gcs.mission import load_mission
from gcs.vehicle_spec import AUTOPILOTS


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    g = sub.add_parser("generate", help="write a generated N-vehicle mission file")
    gsub = g.add_subparsers(dest="kind", required=True)
    ring = gsub.add_parser("ring", help="N vehicles that follow one another around a circle")
    ring.add_argument("--count", type=int, required=True, help="vehicles (>= 3)")
    ring.add_argument("--out", help="mission file to write (default: standard output)")
    ring.add_argument("--spacing-m", type=float, default=2.2, help="neighbours' distance")
    ring.add_argument("--slots", type=int, default=4, help="spacings each vehicle flies")
    ring.add_argument("--duration-s", type=float, default=12.0)
    ring.add_argument("--loss", type=float, default=0.1, help="message loss probability")
    ring.add_argument("--no-dropouts", action="store_true", help="no periodic link dropouts")
    ring.add_argument(
        "--hold-s", type=float, default=2.0, help="the first vehicle held mid-mission (0: none)"
    )
    ring.add_argument("--autopilot", default="first_order", choices=AUTOPILOTS)
    ring.add_argument(
        "--reach", type=int, default=1, help="links to this many neighbours on either side"
    )
    ring.set_defaults(func=main)
    tr = gsub.add_parser(
        "transition",
        help="N vehicles from one set of positions to another (CAPT: assigned, straight lines)",
    )
    tr.add_argument(
        "--from",
        dest="starts",
        required=True,
        help="start positions: CSV x,y,z or TOML positions_m",
    )
    tr.add_argument("--to", dest="goals", required=True, help="goal positions, as --from")
    tr.add_argument("--out", help="mission file to write (default: standard output)")
    tr.add_argument("--name", default="transition")
    tr.add_argument("--min-separation-m", type=float, default=1.0)
    tr.add_argument(
        "--duration-s", type=float, help="default: the shortest whole second within --max-speed-mps"
    )
    tr.add_argument("--max-speed-mps", type=float, default=2.0, help="peak speed of any path")
    tr.add_argument(
        "--neighbours", type=int, default=4, help="links to this many nearest at the start"
    )
    tr.set_defaults(func=main_transition)
    fm = gsub.add_parser("formation", help="a position set (CSV): a grid or a circle")
    fm.add_argument("shape", choices=("grid", "circle"))
    fm.add_argument("--count", type=int, required=True)
    fm.add_argument("--spacing-m", type=float, default=3.0, help="neighbours' distance")
    fm.add_argument("--altitude-m", type=float, default=2.0)
    fm.add_argument("--out", help="CSV file to write (default: standard output)")
    fm.set_defaults(func=main_formation)


def main(args: argparse.Namespace) -> int:
    from gcs.mission.generate import RingSpec, ring_mission

    spec = RingSpec(
        count=args.count,
        spacing_m=args.spacing_m,
        slots=args.slots,
        duration_s=args.duration_s,
        loss_probability=args.loss,
        dropouts=not args.no_dropouts,
        hold_vehicle=None if args.hold_s <= 0 else 0,
        hold_s=args.hold_s,
        autopilot=args.autopilot,
        reach=args.reach,
    )
    try:
        text = ring_mission(spec)
    except ValueError as exc:
        print(f"gcs generate: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if not write_text("generate", args.out, text):
        return EXIT_INVALID
    if args.out is not None:
        load_mission(args.out)  # what was written parses as a mission
    return 0


def _transition_flags(args: argparse.Namespace) -> str | None:
    """What is wrong with the transition's numbers, in one line (None: nothing)."""
    for flag, v in (
        ("--min-separation-m", args.min_separation_m),
        ("--max-speed-mps", args.max_speed_mps),
        ("--duration-s", args.duration_s),
    ):
        if v is not None and not v > 0:
            return f"{flag}: must be > 0, got {v:g}"
    return None


def main_transition(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from gcs.mission.transition import (
        TransitionError,
        TransitionSpec,
        read_positions,
        transition_mission,
    )

    bad = _transition_flags(args)
    if bad:
        print(f"gcs generate transition: {bad}", file=sys.stderr)
        return EXIT_INVALID
    spec = TransitionSpec(
        name=args.name,
        min_separation_m=args.min_separation_m,
        duration_s=args.duration_s,
        max_speed_mps=args.max_speed_mps,
        neighbours=args.neighbours,
    )
    start = time.perf_counter()
    try:
        sets = []
        for f in (args.starts, args.goals):
            try:
                text = Path(f).read_text(encoding="utf-8")
            except OSError as exc:
                raise TransitionError(f"{f}: {exc.strerror}") from None
            sets.append(read_positions(text, f))
        text, fig = transition_mission(sets[0], sets[1], spec)
    except TransitionError as exc:
        print(f"gcs generate transition: {exc}", file=sys.stderr)
        return EXIT_INVALID
    took = time.perf_counter() - start
    if not write_text("generate", args.out, text):
        return EXIT_INVALID
    if args.out is not None:
        load_mission(args.out)  # what was written parses as a mission
        print(
            f"{len(sets[0])} vehicles: closest approach at equal gamma "
            f"{fig['closest_approach_m']:.2f} m, longest line {fig['longest_line_m']:.1f} m, "
            f"duration {fig['duration_s']:g} s (peak {fig['peak_speed_mps']:.2f} m/s), "
            f"generated in {took * 1e3:.0f} ms"
        )
    return 0


def main_formation(args: argparse.Namespace) -> int:
    from gcs.mission.transition import formation

    if args.count < 2 or not args.spacing_m > 0 or not args.altitude_m > 0:
        print(
            "gcs generate formation: --count must be >= 2, --spacing-m and --altitude-m > 0",
            file=sys.stderr,
        )
        return EXIT_INVALID
    p = formation(args.shape, args.count, args.spacing_m, args.altitude_m)
    text = "x,y,z\n" + "".join(f"{x:.4f},{y:.4f},{z:.4f}\n" for x, y, z in p)
    return 0 if write_text("generate", args.out, text) else EXIT_INVALID
