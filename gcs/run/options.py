"""What ``gcs run`` is asked to do, resolved once from its command line (gcs.commands.run):
one frozen dataclass, whose defaults are also the command line's."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from gcs.mavlink.endpoint import is_loopback
from gcs.mission.fleet_file import FleetFile
from gcs.run.ports import Ports
from gcs.viewer import LiveView

__all__ = ["RunOptions", "exposed"]


@dataclass(frozen=True)
class RunOptions:
    out_dir: Path
    vehicles: tuple[str, ...] | None = None
    """The shard this process flies (None: the whole mission)."""
    spawn: bool = True
    count: int = 1
    ports: Ports = Ports()
    zenoh_host: str = "127.0.0.1"
    zenoh_base_port: int = 7447
    zenoh_router: tuple[str, ...] = ()
    """Zenoh routers to connect to as a client (``--zenoh-router``): shards on other hosts meet
    there. Empty: peers on ``tcp/<zenoh_host>:<zenoh_base_port + instance>``."""
    heartbeat_timeout_s: float = 15.0
    vehicle_timeout_s: float = 1.5
    """A vehicle whose heartbeat or telemetry stops for longer is marked lost."""
    start_timeout_s: float = 30.0
    align_origins: bool = False
    """Take each vehicle's start position as the mission's initial position (PX4 SITL)."""
    progress: TextIO | None = None
    px4_dir: Path | None = None
    """A PX4 SITL build: start one PX4 SIH instance per vehicle instead of vehicle-sim."""
    px4_params: tuple[tuple[str, float], ...] = ()
    """Extra PX4 parameters for every instance (--px4-param), applied last."""
    px4_ulog: bool = False
    """Let PX4 write its ulog files (off by default)."""
    ready_timeout_s: float = 60.0
    """How long the vehicles may take to pass their pre-arm checks (PX4: EKF2 aligning)."""
    realtime: bool = True
    """Raise the control loop's scheduling priority where allowed (gcs.realtime)."""
    foxglove: LiveView | None = None
    """Serve the flight live over Foxglove's WebSocket protocol (``--foxglove``)."""
    mcap: bool = True
    """Write ``flight.mcap``."""
    fleet: FleetFile | None = None
    """Where the vehicles are (``--fleet``): their endpoints and system ids; None: PX4 SITL's
    layout on ``ports``, with vehicle-sim or PX4 started here."""
    publish_state_hz: float | None = None
    """Publish the vehicles' steps at this rate, and the summary, for ``gcs monitor``
    (gcs.run.state_out); None: not."""
    signing_key: bytes | None = field(default=None, repr=False)
    """The mission's MAVLink signing key as loaded when the options were resolved; None: the
    service loads it (gcs.check.mission_signing_key), an unsigned mission has none."""


def exposed(opt: RunOptions) -> list[str]:
    """What of the run's MAVLink and zenoh leaves this host: a fleet file's endpoints (a
    serial radio always does), ``--host``, ``--zenoh-host``, ``--zenoh-router``. Anyone on
    that network could command the vehicles or feed the consensus (an outsider's forged gamma
    took a keyless fleet to gamma_dot = 2 and an arrival 3.8 s early), so such a run needs a
    key (``gcs run`` refuses it without one unless ``--insecure``)."""
    out = []
    if opt.fleet is not None:
        flown = opt.vehicles
        out += [
            f"{v.name} at {v.endpoint}"
            for v in opt.fleet.vehicles
            if v.endpoint.remote and (flown is None or v.name in flown)
        ]
    elif not is_loopback(opt.ports.host):
        out.append(f"--host {opt.ports.host}")
    if not opt.zenoh_router and not is_loopback(opt.zenoh_host):
        out.append(f"--zenoh-host {opt.zenoh_host}")
    for r in opt.zenoh_router:
        host = r.removeprefix("tcp/").rsplit(":", 1)[0]
        if not is_loopback(host):
            out.append(f"--zenoh-router {r}")
    return out
