"""``gcs run MISSION``: fly a mission's vehicles over MAVLink, gamma over zenoh (gcs.run)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.commands.common import (
    EXIT_INVALID,
    add_foxglove_args,
    add_zenoh_args,
    live_view,
    print_warnings,
    print_wrote,
    spread_figures,
    zenoh_routers,
)
from gcs.mavlink.conventions import GCS_LINK_BASE
from gcs.mission import Mission, MissionError, load_mission
from gcs.mission.fleet_file import FleetFile
from gcs.run.options import RunOptions, exposed
from gcs.run.ports import Ports


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    r = sub.add_parser("run", help="fly a mission: vehicles over MAVLink, gamma over zenoh")
    r.add_argument("mission")
    r.add_argument("--out", help="output folder (default runs/<name>-run)")
    r.add_argument("--vehicles", help="comma-separated shard of the mission flown here")
    r.add_argument(
        "--no-spawn",
        action="store_true",
        help="fly vehicles that already run (vehicle-sim or PX4 SITL instances)",
    )
    r.add_argument(
        "--fleet",
        metavar="FILE",
        help="where the vehicles are: a fleet file of MAVLink endpoints (udp://, udpin://, "
        "tcp://, serial://) and system ids; its vehicles are not started here",
    )
    r.add_argument(
        "--insecure",
        action="store_true",
        help="fly without a signing key although MAVLink or zenoh leaves this host (a fleet "
        "file, --host, --zenoh-host, --zenoh-router): anyone on that network can then command "
        "the vehicles and feed the consensus",
    )
    _add_process_args(r)
    add_zenoh_args(r)
    r.add_argument("--vehicle-timeout-s", type=float, default=RunOptions.vehicle_timeout_s)
    r.add_argument("--heartbeat-timeout-s", type=float, default=RunOptions.heartbeat_timeout_s)
    r.add_argument(
        "--align-origins",
        action="store_true",
        help="each vehicle's local frame starts where the mission says it stands "
        "(PX4 SITL); without it a vehicle elsewhere is refused",
    )
    _add_px4_args(r)
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    add_foxglove_args(r)
    r.add_argument(
        "--publish-state",
        type=float,
        metavar="HZ",
        help="publish the vehicles' steps at HZ (at most the control rate) and the summary on "
        "zenoh, for gcs monitor",
    )
    r.add_argument(
        "--no-realtime",
        action="store_true",
        help="leave the control loop at normal priority (by default it asks for SCHED_FIFO, or "
        "nice -10, where the system allows; what it got is said at start)",
    )
    r.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="fly the mission N times in this one process (a soak run: each into OUT/01, "
        "OUT/02, ...; open files, child processes, threads and memory printed after each)",
    )
    r.set_defaults(func=main)


def _add_process_args(r: argparse.ArgumentParser) -> None:
    """How the vehicles started here are grouped into processes, and their MAVLink ports."""
    r.add_argument(
        "--count",
        type=int,
        help="vehicles per vehicle-sim process (default: up to 9, by the measured cost of a "
        "process and of a vehicle in it, and at most one process per core)",
    )
    r.add_argument("--host", default="127.0.0.1", help="address of the vehicles' MAVLink ports")
    r.add_argument(
        "--ground-port-base",
        type=int,
        help="the ground's UDP port for instance i is BASE+i (default: PX4's 14540, or 15000 "
        "for a fleet started here that PX4's layout does not hold)",
    )
    r.add_argument(
        "--vehicle-port-base",
        type=int,
        help="vehicle instance i binds BASE+i (default: PX4's 14580, or 16000 as above)",
    )
    r.add_argument(
        "--sim-gcs-port-base",
        type=int,
        default=GCS_LINK_BASE,
        help="GCS links of the vehicle-sim processes started here: instance i binds BASE+i "
        "and streams to 14550 for QGroundControl, as PX4 SITL does (0: none)",
    )


def _add_px4_args(r: argparse.ArgumentParser) -> None:
    """Flying PX4 SITL instead of vehicle-sim."""
    r.add_argument(
        "--px4",
        nargs="?",
        const="",
        metavar="DIR",
        help="fly PX4 SITL instead of vehicle-sim: start one PX4 SIH instance per vehicle from "
        "the build folder DIR (bin/px4, etc/; default: $TCPF_PX4_SITL)",
    )
    r.add_argument(
        "--px4-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="with --px4: a PX4 parameter for every instance (repeatable; applied last)",
    )
    r.add_argument("--px4-ulog", action="store_true", help="with --px4: keep PX4's ulog files")


class _RefusedError(Exception):
    """A --px4 option that cannot be used: one line, exit code 2."""


def _px4(
    args: argparse.Namespace, mission: Mission
) -> tuple[Path | None, tuple[tuple[str, float], ...]]:
    """The PX4 SITL build and its extra parameters (--px4, --px4-param), checked."""
    from gcs.run.ports import PX4_LAYOUT
    from gcs.run.px4_sitl import Px4Error, check_px4_mission, parse_param, px4_dir

    if args.px4 is None:
        if args.px4_param or args.px4_ulog:
            raise _RefusedError("--px4-param and --px4-ulog need --px4")
        return None, ()
    try:
        build = px4_dir(args.px4)
        extra = tuple(parse_param(p) for p in args.px4_param)
        default_ports = args.ground_port_base in (
            None,
            PX4_LAYOUT.ground_base,
        ) and args.vehicle_port_base in (None, PX4_LAYOUT.vehicle_base)
        check_px4_mission(mission, list(mission.vehicles), default_ports)
    except Px4Error as exc:
        raise _RefusedError(str(exc)) from None
    return build, extra


def _shard(args: argparse.Namespace, mission: Mission) -> tuple[str, ...] | None:
    names = [v.name for v in mission.vehicles]
    if not args.vehicles:
        return None
    shard = tuple(x.strip() for x in args.vehicles.split(",") if x.strip())
    if not shard or any(x not in names for x in shard):
        raise MissionError(
            args.mission,
            "--vehicles",
            f"names no vehicle of the mission ({', '.join(names)})",
            args.vehicles,
        )
    return shard


def _fleet(
    args: argparse.Namespace, mission: Mission, shard: tuple[str, ...] | None, build: Path | None
) -> FleetFile | None:
    """The fleet file's vehicles (None: the SITL layout), its links' budget checked."""
    from gcs.mission.fleet_file import load_fleet
    from gcs.run.link_budget import refuse_overloaded

    fleet = getattr(args, "fleet_file", None)  # main's, or gcs agent's made from its --link
    if fleet is None and args.fleet is not None:
        fleet = load_fleet(args.fleet, mission, shard)
    if fleet is not None:
        if build is not None:
            raise MissionError(fleet.file, "--fleet", "flies vehicles out there, not --px4")
        refuse_overloaded(mission, fleet, shard)
    return fleet


def _count(
    args: argparse.Namespace, mission: Mission, shard: tuple[str, ...] | None, said: bool
) -> int:
    """Vehicles per vehicle-sim process: --count, or what this machine's cores hold (said
    where it splits the fleet and ``said``)."""
    from gcs.machine import whole_cores
    from gcs.run.spawn import vehicles_per_process

    if args.count is not None:
        return int(args.count)
    flown = len(shard or mission.vehicles)
    count = vehicles_per_process(flown, whole_cores())
    if 1 < count < flown and said:
        print(
            f"gcs run: {flown} vehicles, {count} per vehicle-sim process (--count)", file=sys.stderr
        )
    return count


def _check_numbers(args: argparse.Namespace, mission: Mission) -> None:
    if args.repeat < 1:
        raise MissionError(args.mission, "--repeat", "must be at least 1", args.repeat)
    rate = mission.mission.control_rate_hz
    if args.publish_state is not None and not 0.1 <= args.publish_state <= rate:
        raise MissionError(
            args.mission, "--publish-state", f"must be 0.1..{rate:g} Hz", args.publish_state
        )


def _refuse_unsigned_off_host(args: argparse.Namespace, opt: RunOptions) -> None:
    leaves = exposed(opt)
    if leaves and opt.signing_key is None and not args.insecure:
        raise MissionError(
            args.mission,
            "security",
            f"has no signing key, and {leaves[0]} leaves this host: anyone on that network "
            "could command the vehicles and feed the consensus. Make one (gcs keygen KEY), "
            'name it ([security] signing_key_file = "KEY"), or fly --insecure',
        )


def options(
    args: argparse.Namespace, mission: Mission, signing_key: bytes | None = None
) -> RunOptions:
    """The run's options, every one of the command line checked (a mistake: one line);
    ``signing_key``: the mission's, loaded once (gcs.check.feasible)."""
    build, extra = _px4(args, mission)
    shard = _shard(args, mission)
    fleet = _fleet(args, mission, shard, build)
    spawn = not args.no_spawn and fleet is None
    ports = run_ports(args, mission, shard, build is None and spawn)
    _check_numbers(args, mission)
    opt = RunOptions(
        out_dir=Path(args.out) if args.out else Path("runs") / f"{mission.mission.name}-run",
        vehicles=shard,
        spawn=spawn,
        fleet=fleet,
        count=_count(args, mission, shard, spawn and build is None and not args.quiet),
        ports=ports,
        zenoh_host=args.zenoh_host,
        zenoh_base_port=args.zenoh_base_port,
        zenoh_router=zenoh_routers(args),
        vehicle_timeout_s=args.vehicle_timeout_s,
        heartbeat_timeout_s=args.heartbeat_timeout_s,
        align_origins=args.align_origins,
        progress=None if args.quiet else sys.stdout,
        realtime=not args.no_realtime,
        px4_dir=build,
        px4_params=extra,
        px4_ulog=args.px4_ulog,
        foxglove=live_view(args),
        mcap=not args.no_mcap,
        publish_state_hz=args.publish_state,
        signing_key=signing_key,
    )
    _refuse_unsigned_off_host(args, opt)
    return opt


async def _fly(mission: Mission, opt: RunOptions, repeat: int, quiet: bool) -> list[str]:
    """The mission flown ``repeat`` times (each into its own folder); their statuses."""
    import asyncio
    import dataclasses
    import signal

    from gcs.run.resources import resource_counts
    from gcs.run.service import run_mission

    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    loop.add_signal_handler(signal.SIGINT, task.cancel)
    loop.add_signal_handler(signal.SIGTERM, task.cancel)
    out = opt.out_dir
    runs = [out] if repeat == 1 else [out / f"{k + 1:02d}" for k in range(repeat)]
    statuses = []  # not the summaries: a soak run's counts must not include them
    if repeat > 1:
        print(f"resources before run 1: {resource_counts().line()}", flush=True)
    for k, run_out in enumerate(runs):
        s = await run_mission(mission, dataclasses.replace(opt, out_dir=run_out))
        statuses.append(s["status"])
        if not quiet and sys.stdout.isatty():
            print()
        print_run(s, run_out)
        del s
        if repeat > 1:
            print(f"resources after run {k + 1}: {resource_counts().line()}", flush=True)
    return statuses


def main(args: argparse.Namespace, who: str = "gcs run") -> int:
    import asyncio

    from gcs.check import feasible
    from gcs.run.link import LinkError
    from gcs.run.service import StartupError

    mission = load_mission(args.mission)
    if args.fleet is not None and getattr(args, "fleet_file", None) is None:
        from gcs.mission.fleet_file import keyed, load_fleet

        args.fleet_file = load_fleet(args.fleet, mission, _shard(args, mission))
        mission = keyed(mission, args.fleet_file)  # a key the fleet file names
    key = feasible(mission).signing_key
    try:
        opt = options(args, mission, key)
    except _RefusedError as exc:
        print(f"{who}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    try:
        statuses = asyncio.run(_fly(mission, opt, args.repeat, args.quiet))
    except (StartupError, LinkError) as exc:
        print(f"{who}: {exc}", file=sys.stderr)
        return 3
    except OSError as exc:
        print(f"{who}: cannot open sockets: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0 if all(st == "completed" for st in statuses) else 1


def run_ports(
    args: argparse.Namespace, mission: Mission, shard: tuple[str, ...] | None, sim: bool
) -> Ports:
    """PX4's port layout; for a fleet of vehicle-sim started here that it does not hold
    (more than 10 vehicles), a wide one, said on stderr. Given bases that clash are refused
    (exit 2), naming the option, its value and the clash."""
    import dataclasses

    from gcs.run.ports import PX4_LAYOUT, WIDE_LAYOUT, port_clashes

    flown = [v.instance for v in mission.vehicles if shard is None or v.name in shard]
    given = args.ground_port_base is not None or args.vehicle_port_base is not None
    gcs_base = args.sim_gcs_port_base if sim else 0

    def layout(base: Ports) -> Ports:
        return Ports(
            base.ground_base if args.ground_port_base is None else args.ground_port_base,
            base.vehicle_base if args.vehicle_port_base is None else args.vehicle_port_base,
            args.host,
            gcs_base,
        )

    ports = layout(PX4_LAYOUT)
    clashes = port_clashes(ports, flown)
    if clashes and sim and not given:
        ports = layout(WIDE_LAYOUT)
        print(
            f"gcs run: {len(flown)} vehicles do not fit PX4's ports ({clashes[0]}): ground "
            f"{ports.ground_base}+i, vehicles {ports.vehicle_base}+i",
            file=sys.stderr,
        )
        clashes = port_clashes(ports, flown)
    if clashes:
        key = "--vehicle-port-base" if args.vehicle_port_base is not None else "--ground-port-base"
        value = args.vehicle_port_base if key == "--vehicle-port-base" else args.ground_port_base
        raise MissionError(args.mission, key, f"the ports clash: {clashes[0]}", value)
    return dataclasses.replace(ports, sim_gcs_base=args.sim_gcs_port_base)


def print_run(s: dict, out: Path) -> None:
    from gcs.summary import format_figure as fig

    lat = s["control"]["latency_ms"]
    print(
        f"{s['status']}: {spread_figures(s)}, min "
        f"separation {fig(s.get('min_separation_m'), '.2f')} m, latency p50 "
        f"{fig(lat['p50'], '.1f')} ms p99 {fig(lat['p99'], '.1f')} ms, "
        f"deadline misses {s['control']['deadline_misses']}, lost {list(s['vehicles_lost'])}, "
        f"held {list(s['vehicles_held'])}"
    )
    print_warnings(s)
    print_wrote(out)
