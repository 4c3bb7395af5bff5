"""The ``gcs`` command: ``check``, ``sim``, ``sweep``, ``run``, ``plot``, ``variants``,
``bench`` and ``generate``.

A user's mistake (a bad mission file, a missing folder) is one line on stderr and exit code 2;
nothing is started before the mission has been validated.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.mavlink.conventions import GCS_LINK_BASE
from gcs.mission import MissionError, load_mission
from gcs.vehicle_spec import AUTOPILOTS
from gcs.viewer import DEFAULT_PORT as DEFAULT_FOXGLOVE_PORT
from gcs.viewer import LAYOUT_NAME, MCAP_NAME

if TYPE_CHECKING:
    from gcs.mission.schema import Mission
    from gcs.run.ports import Ports

EXIT_INVALID = 2


def _cmd_check(args: argparse.Namespace) -> int:
    from gcs.check import check_report, format_report

    report = check_report(load_mission(args.mission))
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0


def _overrides(args: argparse.Namespace) -> dict[str, object]:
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


def _cmd_sim(args: argparse.Namespace) -> int:
    from gcs.check import validate_feasibility
    from gcs.sim.exports import ExportError
    from gcs.sim.runner import run_sim
    from gcs.summary import format_figure as fig

    mission = load_mission(args.mission, _overrides(args))
    validate_feasibility(mission)
    out = Path(args.out) if args.out else Path("runs") / f"{mission.mission.name}-sim"
    try:
        result = run_sim(mission, out, mcap=not args.no_mcap)
    except ExportError as exc:  # a full disk, say: what was written stays
        print(f"gcs sim: {out}: {exc}", file=sys.stderr)
        return 1
    s = result.summary
    print(
        f"{s['status']}: arrival spread {fig(s['arrival_spread_s'], '.2f')} s, progress spread "
        f"max {fig(s['progress_spread_max_s'], '.3f')} s, min separation "
        f"{fig(s['min_separation_m'], '.3f')} m, gamma spread "
        f"{fig(s['gamma_spread_final'], '.2e')} s, {fig(s['real_time_factor'], '.1f')}x real time"
    )
    _print_warnings(s)
    _print_wrote(out)
    if args.plot:
        from gcs.plot import plot_run

        for p in plot_run(out):
            print(f"wrote {p}")
    return 0 if s["status"] == "completed" else 1


def _cmd_run(args: argparse.Namespace) -> int:
    import asyncio
    import dataclasses
    import signal

    from gcs.check import validate_feasibility
    from gcs.run.gamma_zenoh import valid_endpoint
    from gcs.run.link import LinkError
    from gcs.run.ports import PX4_LAYOUT
    from gcs.run.px4_sitl import Px4Error, check_px4_mission, parse_param, px4_dir
    from gcs.run.service import RunOptions, StartupError, run_mission
    from gcs.run.spawn import vehicles_per_process
    from gcs.viewer.recorder import LiveView

    mission = load_mission(args.mission)
    validate_feasibility(mission)
    build = None
    extra: tuple[tuple[str, float], ...] = ()
    if args.px4 is not None:
        try:
            build = px4_dir(args.px4)
            extra = tuple(parse_param(p) for p in args.px4_param)
            default_ports = args.ground_port_base in (
                None,
                PX4_LAYOUT.ground_base,
            ) and args.vehicle_port_base in (None, PX4_LAYOUT.vehicle_base)
            check_px4_mission(mission, list(mission.vehicles), default_ports)
        except Px4Error as exc:
            print(f"gcs run: {exc}", file=sys.stderr)
            return EXIT_INVALID
    elif args.px4_param or args.px4_ulog:
        print("gcs run: --px4-param and --px4-ulog need --px4", file=sys.stderr)
        return EXIT_INVALID
    names = [v.name for v in mission.vehicles]
    shard = None
    if args.vehicles:
        shard = tuple(x.strip() for x in args.vehicles.split(",") if x.strip())
        unknown = [x for x in shard if x not in names]
        if unknown or not shard:
            raise MissionError(
                args.mission,
                "--vehicles",
                f"names no vehicle of the mission ({', '.join(names)})",
                args.vehicles,
            )
    ports = _run_ports(args, mission, shard, build is None and not args.no_spawn)
    out = Path(args.out) if args.out else Path("runs") / f"{mission.mission.name}-run"
    if args.repeat < 1:
        raise MissionError(args.mission, "--repeat", "must be at least 1", args.repeat)
    for ep in args.zenoh_router:
        if not valid_endpoint(ep):
            raise MissionError(args.mission, "--zenoh-router", "is not tcp/HOST:PORT", ep)
    live = None
    if args.foxglove is not None:
        if not 0 <= args.foxglove <= 65535:
            raise MissionError(args.mission, "--foxglove", "is not a port", args.foxglove)
        live = LiveView(args.foxglove_host, args.foxglove)
    count = args.count
    if count is None:
        flown = len(shard or names)
        count = vehicles_per_process(flown, os.cpu_count() or 1)
        if 1 < count < flown and not args.no_spawn and build is None and not args.quiet:
            print(
                f"gcs run: {flown} vehicles, {count} per vehicle-sim process (--count)",
                file=sys.stderr,
            )
    opt = RunOptions(
        out_dir=out,
        vehicles=shard,
        spawn=not args.no_spawn,
        count=count,
        ports=ports,
        zenoh_host=args.zenoh_host,
        zenoh_base_port=args.zenoh_base_port,
        zenoh_router=tuple(args.zenoh_router),
        vehicle_timeout_s=args.vehicle_timeout_s,
        heartbeat_timeout_s=args.heartbeat_timeout_s,
        align_origins=args.align_origins,
        progress=None if args.quiet else sys.stdout,
        realtime=not args.no_realtime,
        px4_dir=build,
        px4_params=extra,
        px4_ulog=args.px4_ulog,
        foxglove=live,
        mcap=not args.no_mcap,
    )
    runs = [out] if args.repeat == 1 else [out / f"{k + 1:02d}" for k in range(args.repeat)]

    async def main_task() -> list[str]:
        from gcs.run.resources import resource_counts

        loop = asyncio.get_running_loop()
        task = asyncio.current_task()
        assert task is not None
        loop.add_signal_handler(signal.SIGINT, task.cancel)
        loop.add_signal_handler(signal.SIGTERM, task.cancel)
        statuses = []  # not the summaries: a soak run's counts must not include them
        if args.repeat > 1:
            print(f"resources before run 1: {resource_counts().line()}", flush=True)
        for k, run_out in enumerate(runs):
            s = await run_mission(mission, dataclasses.replace(opt, out_dir=run_out))
            statuses.append(s["status"])
            if not args.quiet and sys.stdout.isatty():
                print()
            _print_run(s, run_out)
            del s
            if args.repeat > 1:
                print(f"resources after run {k + 1}: {resource_counts().line()}", flush=True)
        return statuses

    try:
        statuses = asyncio.run(main_task())
    except (StartupError, LinkError) as exc:
        print(f"gcs run: {exc}", file=sys.stderr)
        return 3
    except OSError as exc:
        print(f"gcs run: cannot open sockets: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0 if all(st == "completed" for st in statuses) else 1


def _run_ports(
    args: argparse.Namespace, mission: Mission, shard: tuple[str, ...] | None, sim: bool
) -> Ports:
    """PX4's port layout; for a fleet of vehicle-sim started here that it does not hold
    (more than 10 vehicles), a wide one, said on stderr. Given bases that clash are refused
    (exit 2), naming the option, its value and the clash."""
    import dataclasses

    from gcs.run.ports import PX4_LAYOUT, WIDE_LAYOUT, Ports, port_clashes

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


def _print_run(s: dict, out: Path) -> None:
    from gcs.summary import format_figure as fig

    lat = s["control"]["latency_ms"]
    print(
        f"{s['status']}: arrival spread {fig(s.get('arrival_spread_s'), '.2f')} s, min "
        f"separation {fig(s.get('min_separation_m'), '.2f')} m, latency p50 "
        f"{fig(lat['p50'], '.1f')} ms p99 {fig(lat['p99'], '.1f')} ms, "
        f"deadline misses {s['control']['deadline_misses']}, lost {list(s['vehicles_lost'])}, "
        f"held {list(s['vehicles_held'])}"
    )
    _print_warnings(s)
    _print_wrote(out)


def _print_wrote(out: Path) -> None:
    """The run's files that are there (flight.mcap unless --no-mcap)."""
    names = ("summary.json", "log.csv", MCAP_NAME, LAYOUT_NAME)
    files = [out / f for f in names if (out / f).is_file()]
    print("wrote " + ", ".join(str(f) for f in files), flush=True)


def _print_warnings(s: dict) -> None:
    for w in s.get("warnings", []):
        print(f"warning: {w}")


def _cmd_plot(args: argparse.Namespace) -> int:
    from gcs.plot import plot_run

    run_dir = Path(args.dir)
    if not (run_dir / "log.csv").is_file():
        print(f"gcs plot: {run_dir}: no log.csv in this folder", file=sys.stderr)
        return EXIT_INVALID
    for p in plot_run(run_dir):
        print(f"wrote {p}")
    return 0


def _cmd_variants(args: argparse.Namespace) -> int:
    from gcs.check import validate_feasibility
    from gcs.variants import format_table, run_variants

    mission = load_mission(args.mission)
    validate_feasibility(mission)
    print(format_table(run_variants(mission)))
    return 0


def _cmd_autopilots(args: argparse.Namespace) -> int:
    from gcs.autopilots import run_autopilots
    from gcs.check import validate_feasibility
    from gcs.run.px4_sitl import Px4Error, check_px4_mission, px4_dir

    build = None
    for path in args.missions:  # every file checked before anything flies
        m = load_mission(path)
        validate_feasibility(m)
        if args.px4 is not None:
            try:
                build = px4_dir(args.px4)
                check_px4_mission(m, list(m.vehicles), True)
            except Px4Error as exc:
                print(f"gcs autopilots: {exc}", file=sys.stderr)
                return EXIT_INVALID
    json_out = Path(args.json) if args.json else None
    out = Path(args.out) if args.out else None
    print(run_autopilots([Path(p) for p in args.missions], build, json_out, out))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.run:
        return _bench_run(args)
    if args.batch:
        from gcs.bench_batch import batch_rows, format_batch

        print(format_batch(batch_rows(quick=args.quick)))
        return 0
    if args.cpu:
        return _bench_cpu(args)
    if args.px4 is not None:
        return _bench_px4(args)
    from gcs.bench import run_benchmarks

    return run_benchmarks(Path(args.mission), quick=args.quick)


def _bench_run(args: argparse.Namespace) -> int:
    import tempfile

    from gcs.bench_run import default_cases, run_cases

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


def _bench_cpu(args: argparse.Namespace) -> int:
    """vehicle-sim's and the service's CPU per vehicle, and PX4 SIH's beside (gcs.bench_cpu)."""
    from gcs.bench_cpu import SIZES, cpu_rows, format_cpu, machine_speed, px4_figures
    from gcs.run.px4_sitl import PX4_ENV, Px4Error, px4_dir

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


def _bench_px4(args: argparse.Namespace) -> int:
    """Our law against PX4's position controller on PX4 SIH (gcs.px4_peer), printed."""
    from gcs.px4_peer import run_px4_peer
    from gcs.run.px4_sitl import Px4Error, px4_dir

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


def _cmd_sweep(args: argparse.Namespace) -> int:
    from gcs.sweep import format_table, parse_vary, plot_sweep, progress_bar, run_sweep

    for flag, value in (("--runs", args.runs), ("--jobs", args.jobs)):
        if value is not None and value < 1:
            print(f"gcs sweep: {flag} must be at least 1 (got {value})", file=sys.stderr)
            return EXIT_INVALID
    try:
        varies = [parse_vary(v) for v in args.vary]
    except ValueError as exc:
        print(f"gcs sweep: {exc}", file=sys.stderr)
        return EXIT_INVALID
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"gcs sweep: --out {args.out!r} is a file, not a folder", file=sys.stderr)
        return EXIT_INVALID
    report = run_sweep(
        args.mission,
        args.runs,
        varies,
        seed=args.seed,
        compare_clock=args.compare_clock,
        jobs=args.jobs,
        progress=progress_bar if sys.stderr.isatty() else None,
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(report, indent=2))
    plot_sweep(report, out / "sweep.png")
    print(format_table(report))
    print(
        f"{len(report['runs'])} runs in {report['wall_time_s']:.1f} s on {report['jobs']} "
        f"processes; wrote {out / 'sweep.json'} and {out / 'sweep.png'}"
    )
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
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
    if not _write_text("generate", args.out, text):
        return EXIT_INVALID
    if args.out is not None:
        load_mission(args.out)  # what was written parses as a mission
    return 0


def _write_text(command: str, dest: str | None, text: str) -> bool:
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


def _cmd_router(args: argparse.Namespace) -> int:
    import signal
    import threading

    import zenoh

    from gcs.run.gamma_zenoh import router_config, valid_endpoint

    listen = args.listen or ["tcp/0.0.0.0:7447"]
    for ep in listen:
        if not valid_endpoint(ep):
            print(f"gcs router: --listen {ep!r}: is not tcp/HOST:PORT", file=sys.stderr)
            return EXIT_INVALID
    try:
        session = zenoh.open(router_config(listen))
    except zenoh.ZError as exc:
        print(f"gcs router: cannot listen on {', '.join(listen)}: {exc}", file=sys.stderr)
        return 3
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"gcs router: zenoh router listening on {', '.join(listen)}", flush=True)
    stop.wait()
    session.close()
    return 0


def _cmd_results(args: argparse.Namespace) -> int:
    from gcs.results import ResultsError, find_blocks, regenerate

    path = Path(args.file)
    if not path.is_file():
        print(f"gcs results: {args.file}: no such file", file=sys.stderr)
        return EXIT_INVALID
    try:
        blocks = find_blocks(path, path.read_text(encoding="utf-8").splitlines())
        if args.list:
            for b in blocks:
                print(b.command)
            return 0
        return 1 if regenerate(path, args.only) else 0
    except ResultsError as exc:
        print(f"gcs results: {exc}", file=sys.stderr)
        return EXIT_INVALID


def _cmd_layout(args: argparse.Namespace) -> int:
    from gcs.viewer.layout import layout_json

    mission = load_mission(args.mission)
    names = [v.name for v in mission.vehicles]
    return 0 if _write_text("layout", args.out, layout_json(names)) else EXIT_INVALID


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcs", description="TCPF ground control for quadrotor fleets")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="validate a mission and print the Lemma 1 quantities")
    c.add_argument("mission")
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.set_defaults(func=_cmd_check)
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
    s.set_defaults(func=_cmd_sim)
    sw = sub.add_parser("sweep", help="fly N seeded runs of a mission and print their statistics")
    sw.add_argument("mission")
    sw.add_argument("--runs", type=int, required=True)
    sw.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH",
        help="a value drawn uniformly per run, by key path (repeatable)",
    )
    sw.add_argument("--seed", type=int, default=0, help="run i has network.seed = SEED + i")
    sw.add_argument("--out", required=True, help="folder for sweep.json and sweep.png")
    sw.add_argument(
        "--compare-clock", action="store_true", help="fly every seed with the clock baseline too"
    )
    sw.add_argument("--jobs", type=int, help="processes (default: the machine's cores)")
    sw.set_defaults(func=_cmd_sweep)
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
    r.add_argument("--zenoh-host", default="127.0.0.1")
    r.add_argument("--zenoh-base-port", type=int, default=7447)
    r.add_argument(
        "--zenoh-router",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="connect to this zenoh router (tcp/HOST:PORT, repeatable) as a client instead of "
        "peering on --zenoh-host: how shards on other hosts meet (see gcs router)",
    )
    r.add_argument("--vehicle-timeout-s", type=float, default=1.5)
    r.add_argument("--heartbeat-timeout-s", type=float, default=15.0)
    r.add_argument(
        "--align-origins",
        action="store_true",
        help="each vehicle's local frame starts where the mission says it stands "
        "(PX4 SITL); without it a vehicle elsewhere is refused",
    )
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
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument(
        "--foxglove",
        nargs="?",
        type=int,
        const=DEFAULT_FOXGLOVE_PORT,
        metavar="PORT",
        help="serve the flight live to Foxglove (WebSocket, ws://HOST:PORT; PORT defaults to "
        f"{DEFAULT_FOXGLOVE_PORT}, Foxglove's own default)",
    )
    r.add_argument(
        "--foxglove-host",
        default="127.0.0.1",
        help="address the live view listens on (default loopback only; 0.0.0.0 for all)",
    )
    r.add_argument("--no-mcap", action="store_true", help="do not write flight.mcap")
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
    r.set_defaults(func=_cmd_run)
    pl = sub.add_parser("plot", help="write PNG figures from a run folder's log.csv")
    pl.add_argument("dir")
    pl.set_defaults(func=_cmd_plot)
    va = sub.add_parser("variants", help="fly a mission under every coordination variant")
    va.add_argument("mission")
    va.set_defaults(func=_cmd_variants)
    ap = sub.add_parser(
        "autopilots",
        help="fly missions with gcs run on vehicle-sim's inner-loop models and on PX4 SITL, "
        "and print the table",
    )
    ap.add_argument("missions", nargs="+")
    ap.add_argument(
        "--px4",
        nargs="?",
        const="",
        metavar="DIR",
        help="add PX4 SITL SIH rows (DIR: a PX4 SITL build; default $TCPF_PX4_SITL)",
    )
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--out", help="keep every run's folder under OUT/<mission>/<row>")
    ap.set_defaults(func=_cmd_autopilots)
    b = sub.add_parser("bench", help="print the benchmark figures")
    b.add_argument("--mission", default="configs/square_swap.toml")
    b.add_argument("--quick", action="store_true", help="fewer repetitions")
    b.add_argument(
        "--px4",
        nargs="?",
        const="",
        metavar="DIR",
        help="instead: the TCPF law against PX4's own position controller on PX4 SIH, side by "
        "side (DIR: a PX4 SITL build; default $TCPF_PX4_SITL)",
    )
    b.add_argument("--vehicle", default="A", help="with --px4: whose path is flown")
    b.add_argument(
        "--position-only", action="store_true", help="with --px4: PX4 gets positions only"
    )
    b.add_argument("--repeat", type=int, default=1, help="with --px4: runs, each printed")
    b.add_argument(
        "--run",
        action="store_true",
        help="instead: gcs run's figures for ring fleets of --sizes, and square_swap beside "
        "busy processes and with the service frozen once",
    )
    b.add_argument(
        "--batch",
        action="store_true",
        help="instead: the physics' vehicle-steps per second for 4, 64 and 1024 vehicles, "
        "against rotorpy's batched simulator (pip install 'rotorpy[batched]>=2.1,<3')",
    )
    b.add_argument(
        "--cpu",
        action="store_true",
        help="instead: CPU per vehicle of vehicle-sim and of the service, idle and in flight, "
        "for 1, 4, 16 and 64 vehicles, with PX4 SITL SIH's beside them when --px4 DIR or "
        "$TCPF_PX4_SITL names a build",
    )
    b.add_argument("--sizes", default="4,16,32,64", help="with --run: fleet sizes")
    b.add_argument("--json", help="with --run: also write the rows to this file")
    b.add_argument("--keep", help="with --run: keep every run's folder under KEEP")
    b.set_defaults(func=_cmd_bench)
    ro = sub.add_parser("router", help="run a zenoh router that shards on several hosts connect to")
    ro.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="where to listen (tcp/HOST:PORT, repeatable; default tcp/0.0.0.0:7447)",
    )
    ro.set_defaults(func=_cmd_router)
    res = sub.add_parser(
        "results", help="make a Markdown file's measured tables again with their commands"
    )
    res.add_argument("file", help="e.g. docs/results.md")
    res.add_argument("--only", help="the blocks whose command contains this text")
    res.add_argument("--list", action="store_true", help="print the blocks' commands")
    res.set_defaults(func=_cmd_results)
    lay = sub.add_parser(
        "layout", help="write the Foxglove layout for a mission's flight.mcap and live view"
    )
    lay.add_argument("mission")
    lay.add_argument("--out", help="layout file to write (default: standard output)")
    lay.set_defaults(func=_cmd_layout)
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
    ring.set_defaults(func=_cmd_generate)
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
