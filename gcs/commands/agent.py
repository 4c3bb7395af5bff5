"""``gcs agent MISSION --vehicle A --link URL``: the law onboard, for one vehicle.

The paper's law is decentralized: each vehicle needs its own state and its neighbours' gamma.
An agent runs on a companion computer beside its autopilot (a UART, ``serial:///dev/ttyS0``,
or the autopilot's UDP port) and flies its vehicle with ``gcs run``'s service as a shard of
one: the same law, the same start-up and landing, the same real-time gate, gamma over zenoh
with the other agents (peer to peer, or through ``--zenoh-router``), the same start barrier as
shards. So the 100 Hz commands and ODOMETRY stay on the vehicle's own wire, and only gamma
crosses the radio network; every vehicle brings its own CPU. A key is needed as soon as its
link or its zenoh leaves the host (a serial port always does), unless ``--insecure``.

Each agent writes its own folder and summary, as a shard does, and publishes its steps (at
``--publish-state``, the control rate by default) and its summary for ``gcs monitor``, the
ground's view: the progress line, Foxglove, flight.mcap and the fleet's summary. An agent that
hears no gamma from the others for ``realtime.hold_gamma_silence_s`` in the coordinated phase
has lost the zenoh network: it holds, lands, and says so; one that loses its autopilot's
telemetry says so and leaves it to the autopilot's offboard failsafe, as ``gcs run`` does.
"""

from __future__ import annotations

import argparse

from gcs.commands.common import add_zenoh_args
from gcs.mission import MissionError, load_mission


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    a = sub.add_parser("agent", help="fly one vehicle with the law onboard, beside its autopilot")
    a.add_argument("mission")
    a.add_argument("--vehicle", required=True, help="the mission's vehicle this agent flies")
    a.add_argument(
        "--link",
        required=True,
        metavar="URL",
        help="its autopilot: serial:///dev/ttyS0?baud=921600, udp://127.0.0.1:14580, ...",
    )
    a.add_argument("--sysid", type=int, default=1, help="the autopilot's system id (default 1)")
    a.add_argument("--odometry-hz", type=float, help="ODOMETRY's rate on the link")
    a.add_argument("--out", help="output folder (default runs/<mission>-agent-<vehicle>)")
    add_zenoh_args(a, "the agents")
    a.add_argument(
        "--publish-state",
        type=float,
        metavar="HZ",
        help="the rate of the steps published for gcs monitor (default: the control rate; "
        "lower it on a slow radio network)",
    )
    a.add_argument("--insecure", action="store_true", help="fly off loopback without a key")
    a.add_argument("--quiet", action="store_true")
    a.add_argument("--no-realtime", action="store_true")
    a.set_defaults(func=main)


def _run_args(args: argparse.Namespace, out: str, control_hz: float) -> argparse.Namespace:
    """gcs run's options for this agent: the run command's defaults, then the agent's."""
    from gcs.commands import run

    p = argparse.ArgumentParser()
    run.add_parser(p.add_subparsers(dest="command"))
    argv = ["run", args.mission, "--vehicles", args.vehicle, "--out", out, "--zenoh-host"]
    argv += [args.zenoh_host, *(x for r in args.zenoh_router for x in ("--zenoh-router", r))]
    argv += ["--zenoh-base-port", str(args.zenoh_base_port)]
    argv += ["--publish-state", str(args.publish_state or control_hz)]
    for flag in ("insecure", "quiet", "no_realtime"):
        if getattr(args, flag):
            argv.append("--" + flag.replace("_", "-"))
    return p.parse_args(argv)


def main(args: argparse.Namespace) -> int:
    from gcs.commands import run
    from gcs.mavlink.endpoint import EndpointError, parse_endpoint
    from gcs.mission.fleet_file import FleetFile, FleetVehicle

    mission = load_mission(args.mission)
    names = [v.name for v in mission.vehicles]
    if args.vehicle not in names:
        raise MissionError(
            args.mission, "--vehicle", f"is none of {', '.join(names)}", args.vehicle
        )
    try:
        endpoint = parse_endpoint(args.link)
    except EndpointError as exc:
        raise MissionError(args.mission, "--link", str(exc)) from None
    if not 1 <= args.sysid <= 255:
        raise MissionError(args.mission, "--sysid", "must be 1..255", args.sysid)
    if args.odometry_hz is not None and not args.odometry_hz >= 1.0:
        raise MissionError(args.mission, "--odometry-hz", "must be >= 1", args.odometry_hz)
    out = args.out or f"runs/{mission.mission.name}-agent-{args.vehicle}"
    run_args = _run_args(args, out, mission.mission.control_rate_hz)
    vehicle = FleetVehicle(
        args.vehicle,
        endpoint,
        args.sysid,
        odometry_hz=args.odometry_hz,
        capacity_bytes_per_s=endpoint.bytes_per_s(),
    )
    run_args.fleet_file = FleetFile("--link", (vehicle,))
    return run.main(run_args, who="gcs agent")
