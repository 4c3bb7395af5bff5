"""``vehicle-sim``: simulated PX4-like vehicles as a separate process, speaking MAVLink 2 on UDP.

    vehicle-sim --instance 0            # one disarmed, landed vehicle at the origin, in Hold
    vehicle-sim --instance 0 --count 8  # instances 0..7 in one process, each with its sockets

Ports follow PX4's multi-vehicle SITL: instance i is sysid i+1, binds 14580+i and sends to
14540+i (until it hears from the ground program, whose address it then uses); its GCS link
binds 18570+i and streams to 14550, where QGroundControl and MAVProxy listen. A bad flag or
file is one line on stderr and exit code 2. SIGINT/SIGTERM shut it down cleanly.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import os
import signal
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from gcs.mavlink.channel import ChannelError
from gcs.mavlink.conventions import GCS_LINK_BASE, PX4_GROUND_BASE, PX4_VEHICLE_BASE, QGC_PORT
from gcs.mavlink.endpoint import EndpointError, parse_endpoint
from gcs.realtime import raise_priority
from gcs.vehicle_file import VehicleFile
from gcs.vehicle_spec import FACTS, model_params
from vehicle_sim.config import ConfigError
from vehicle_sim.host import PHYSICS_HZ, InstanceConfig, VehicleHost
from vehicle_sim.impairment import LinkImpairment
from vehicle_sim.instance import Ports
from vehicle_sim.model import DisturbanceWindow, QuadParams
from vehicle_sim.model.quadrotor import INTEGRATORS

EXIT_INVALID = 2
ORPHAN_MAX_S = 60.0
"""With --exit-when-orphaned: end this long after the starting process went, armed or not, s."""

log = logging.getLogger("vehicle_sim")


def _signing_key(args: argparse.Namespace) -> bytes | None:
    if not (args.signing_key_file or args.signing_key_env):
        return None
    from gcs.mavlink.signing import SigningKeyError, load_key

    try:
        return load_key(args.signing_key_file, args.signing_key_env)
    except SigningKeyError as exc:
        raise ConfigError(str(exc)) from None


def _gcs_ports(args: argparse.Namespace, k: int) -> Ports:
    """The GCS link of instance ``args.instance + k``, as PX4 SITL's (18570+i -> 14550)."""
    gbind = args.gcs_bind_port if args.gcs_bind_port is not None else GCS_LINK_BASE + args.instance
    gcs = Ports(
        args.bind_host, gbind + k, args.gcs_remote_host or args.remote_host, args.gcs_remote_port
    )
    if not (1 <= gcs.bind_port <= 65535 and 1 <= gcs.remote_port <= 65535):
        raise ConfigError(
            f"--instance {args.instance + k}: GCS ports {gcs.bind_port}/{gcs.remote_port} invalid"
        )
    return gcs


def _from_file(
    config: str | None, base: QuadParams
) -> tuple[
    QuadParams,
    dict[int, tuple[float, float, float]],
    dict[int, float],
    dict[int | None, list[DisturbanceWindow]],
]:
    """--config's [vehicle] over the flags' parameters, and per instance its position, heading
    and disturbance windows (instance None: every instance's)."""
    positions: dict[int, tuple[float, float, float]] = {}
    yaws: dict[int, float] = {}
    windows: dict[int | None, list[DisturbanceWindow]] = {}
    if not config:
        return base, positions, yaws, windows
    file = VehicleFile.read(Path(config))
    for e in file.instances:
        if e.initial_ned_m is not None:
            positions[e.instance] = e.initial_ned_m
        if e.yaw_deg is not None:
            yaws[e.instance] = math.radians(e.yaw_deg)
    for d in file.disturbances:
        w = DisturbanceWindow(0, d.kind, d.start_s, d.end_s, d.force_ned_n)
        windows.setdefault(d.instance, []).append(w)
    return replace(base, **model_params(file.vehicle)), positions, yaws, windows


def build_configs(args: argparse.Namespace) -> list[InstanceConfig]:
    base = QuadParams(**model_params({f.key: getattr(args, f.key) for f in FACTS}))
    base, positions, yaws, windows = _from_file(args.config, base)
    key = _signing_key(args)
    impairment = LinkImpairment(
        args.link_loss,
        args.link_latency_ms * 1e-3,
        args.link_jitter_ms * 1e-3,
        None if args.link_baud is None else args.link_baud / 10.0,
        seed=args.seed if args.seed is not None else args.instance,
    )
    link = None
    if args.link is not None:
        try:
            link = parse_endpoint(args.link)
        except EndpointError as exc:
            raise ConfigError(f"--link: {exc}") from None
    # PX4 SITL's layout unless told otherwise (gcs.mavlink.conventions)
    bind0 = PX4_VEHICLE_BASE + args.instance if args.bind_port is None else args.bind_port
    remote0 = PX4_GROUND_BASE + args.instance if args.remote_port is None else args.remote_port
    out = []
    for k in range(args.count):
        i = args.instance + k
        sysid = (args.sysid if args.sysid is not None else i + 1) + (k if args.sysid else 0)
        if not 1 <= sysid <= 254:
            raise ConfigError(f"--sysid: {sysid} is outside 1..254")
        ports = Ports(args.bind_host, bind0 + k, args.remote_host, remote0 + k)
        if not (1 <= ports.bind_port <= 65535 and 1 <= ports.remote_port <= 65535):
            raise ConfigError(
                f"--instance {i}: ports {ports.bind_port}/{ports.remote_port} invalid"
            )
        gcs = None if args.no_gcs_link else _gcs_ports(args, k)
        init = positions.get(i, tuple(args.initial_ned))
        if init[2] > 0:
            raise ConfigError(f"instance {i}: initial position below the ground (down = {init[2]})")
        out.append(
            InstanceConfig(
                instance=i,
                sysid=sysid,
                ports=ports,
                params=base,
                initial_ned=init,
                yaw_ned_rad=yaws.get(i, math.radians(args.yaw_deg)),
                disturbances=tuple(windows.get(None, []) + windows.get(i, [])),
                signing_key=key,
                seed=None if args.seed is None else args.seed + k,
                gcs=gcs,
                link=link,
                impairment=impairment,
            )
        )
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vehicle-sim", description=__doc__.split("\n")[0])
    p.add_argument("--instance", type=int, default=0, help="first instance number (default 0)")
    p.add_argument("--count", type=int, default=1, help="instances hosted by this process")
    p.add_argument("--sysid", type=int, help="MAVLink system id of the first instance (instance+1)")
    p.add_argument("--bind-host", default="127.0.0.1")
    p.add_argument("--bind-port", type=int, help="UDP port of the first instance (14580+instance)")
    p.add_argument("--remote-host", default="127.0.0.1")
    p.add_argument("--remote-port", type=int, help="ground port of the first instance (14540+i)")
    _add_link_args(p)
    p.add_argument(
        "--exit-when-orphaned",
        type=int,
        metavar="PID",
        help="end once the process PID that started this one is gone and every vehicle is "
        "disarmed (PX4's offboard-loss failsafe lands them; at the latest "
        f"{ORPHAN_MAX_S:g} s after): gcs run passes its own",
    )
    _add_vehicle_args(p)
    p.add_argument("--signing-key-file", help="MAVLink 2 signing key: a file of 64 hex digits")
    p.add_argument(
        "--signing-key-env", help="... or the name of an environment variable holding it"
    )
    p.add_argument(
        "--no-realtime",
        action="store_true",
        help="stay at normal priority (by default it asks for SCHED_FIFO, or nice -10, where "
        "the system allows, as PX4 SITL's threads do and as gcs run's loop does)",
    )
    p.add_argument("--log-level", default="WARNING")
    return p


def _add_link_args(p: argparse.ArgumentParser) -> None:
    """The GCS link beside the API link, and the API link's impairment and endpoint."""
    p.add_argument(
        "--gcs-bind-port",
        type=int,
        help="GCS link of the first instance, as PX4 SITL's (default 18570+instance)",
    )
    p.add_argument("--gcs-remote-host", help="where the GCS link streams (default --remote-host)")
    p.add_argument(
        "--gcs-remote-port",
        type=int,
        default=QGC_PORT,
        help=f"where the GCS link streams: QGroundControl listens on {QGC_PORT} (the default)",
    )
    p.add_argument("--no-gcs-link", action="store_true", help="only the API link")
    p.add_argument("--link-loss", type=float, default=0.0, help="API link: frames lost, 0..1")
    p.add_argument("--link-latency-ms", type=float, default=0.0, help="API link: latency, ms")
    p.add_argument(
        "--link-jitter-ms", type=float, default=0.0, help="API link: latency jitter (uniform), ms"
    )
    p.add_argument(
        "--link-baud",
        type=int,
        help="API link: the bandwidth of a radio of this baud rate (baud / 10 bytes a second, "
        "a small buffer, the rest dropped), both ways",
    )
    p.add_argument(
        "--link",
        metavar="URL",
        help="the API link of every instance of this process on one MAVLink endpoint instead "
        "of PX4's UDP ports: serial:///dev/ttyUSB0?baud=921600, tcpin://ADDR:PORT (a server "
        "for the ground), udpin://ADDR:PORT (the ground sends first), udp://HOST:PORT; the "
        "instances are told apart by system id, as on a telemetry radio",
    )


def _add_vehicle_args(p: argparse.ArgumentParser) -> None:
    """The vehicle: its config file, its facts (gcs.vehicle_spec), where it starts, its physics."""
    p.add_argument("--config", help="TOML file: [vehicle], [[instances]], [[disturbances]]")
    for f in FACTS:  # the mission's [vehicle] keys, as gcs.vehicle_spec defines them
        if f.choices:
            p.add_argument(f.flag, choices=f.choices, default=f.default, help=f.doc)
        else:
            unit = f", {f.unit}" if f.unit else ""
            p.add_argument(
                f.flag, type=float, default=f.default, help=f"{f.doc}{unit} (default {f.default:g})"
            )
    p.add_argument(
        "--initial-ned",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("N", "E", "D"),
        help="initial position, local NED metres",
    )
    p.add_argument("--yaw-deg", type=float, default=0.0, help="initial heading from north")
    p.add_argument(
        "--physics-hz",
        type=float,
        default=PHYSICS_HZ,
        help=f"physics steps a second (default {PHYSICS_HZ:g}, PX4 SITL's SIH loop; 200..5000)",
    )
    p.add_argument(
        "--integrator",
        choices=INTEGRATORS,
        default="euler",
        help="forward Euler at the physics rate, as PX4's SIH and gcs sim (default), or RK4",
    )
    p.add_argument(
        "--seed",
        type=int,
        help="seed of the estimator model's errors for the first instance (default: the "
        "instance number; instance k of the process gets seed + k)",
    )


def _validate(args: argparse.Namespace) -> None:
    if args.count < 1 or args.count > 254:
        raise ConfigError(f"--count: must be 1..254 (got {args.count})")
    if args.instance < 0:
        raise ConfigError(f"--instance: must be >= 0 (got {args.instance})")
    if args.physics_hz < 200.0 or args.physics_hz > 5000.0:
        raise ConfigError(f"--physics-hz: must be 200..5000 (got {args.physics_hz:g})")
    for f in FACTS:
        why = f.problem(getattr(args, f.key))
        if why is not None:
            raise ConfigError(f"{f.flag}: {why}")
    if not 0.0 <= args.link_loss < 1.0:
        raise ConfigError(f"--link-loss: must be 0 <= p < 1 (got {args.link_loss:g})")
    for flag in ("link_latency_ms", "link_jitter_ms"):
        v = getattr(args, flag)
        if not (v >= 0.0 and math.isfinite(v)):
            raise ConfigError(f"--{flag.replace('_', '-')}: must be >= 0 (got {v:g})")
    if args.link_baud is not None and args.link_baud < 300:
        raise ConfigError(f"--link-baud: must be >= 300 (got {args.link_baud})")


async def _watch_parent(host: VehicleHost, parent: int, stop: asyncio.Event) -> None:
    """Set ``stop`` once ``parent`` is gone (this process was handed to another parent, which
    happens at once even while the dead one is not yet reaped) and every vehicle is disarmed,
    or ORPHAN_MAX_S after it went."""
    gone_at: float | None = None
    loop = asyncio.get_running_loop()
    while not stop.is_set():
        await asyncio.sleep(0.5)
        if gone_at is None and os.getppid() != parent:
            gone_at = loop.time()
            log.warning("vehicle-sim: the process that started it (pid %d) is gone", parent)
        if gone_at is None:
            continue
        disarmed = not bool(host.fleet.armed.any())
        if disarmed or loop.time() - gone_at > ORPHAN_MAX_S:
            log.warning(
                "vehicle-sim: exiting without the process that started it: %s",
                "every vehicle disarmed"
                if disarmed
                else f"vehicles still armed after {ORPHAN_MAX_S:g} s",
            )
            stop.set()


async def _serve(host: VehicleHost, parent: int | None) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    if parent is None:
        await host.run(stop)
        return
    async with asyncio.TaskGroup() as tg:
        watch = tg.create_task(_watch_parent(host, parent, stop))
        await host.run(stop)
        watch.cancel()


def _alone(exc: BaseException) -> BaseException:
    """The one exception inside task groups' exception groups (else the group itself)."""
    while isinstance(exc, BaseExceptionGroup) and len(exc.exceptions) == 1:
        exc = exc.exceptions[0]
    return exc


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(message)s", stream=sys.stderr)
    try:
        _validate(args)
        configs = build_configs(args)
        host = VehicleHost(configs, physics_hz=args.physics_hz, integrator=args.integrator)
    except ConfigError as exc:
        print(f"vehicle-sim: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if not args.no_realtime:  # as PX4 SITL's threads: SCHED_FIFO where allowed
        log.info("vehicle-sim: %s", raise_priority())
    try:
        asyncio.run(_serve(host, args.exit_when_orphaned))
    except (OSError, ExceptionGroup) as raised:
        cause = _alone(raised)  # (out of the task group beside the parent's watch)
        if isinstance(cause, ChannelError):  # --link: it names the endpoint
            print(f"vehicle-sim: {cause}", file=sys.stderr)
        elif isinstance(cause, OSError):
            why = cause.strerror or cause
            print(f"vehicle-sim: cannot open UDP sockets: {why}", file=sys.stderr)
        else:
            raise
        return 1
    print(host.report(), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
