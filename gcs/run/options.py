"""What ``gcs run`` is asked to do, resolved once from its command line (gcs.commands.run):
one frozen dataclass, whose defaults are also the command line's."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from gcs.run.ports import Ports
from gcs.viewer import LiveView

__all__ = ["RunOptions"]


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
    signing_key: bytes | None = field(default=None, repr=False)
    """The mission's MAVLink signing key as loaded when the options were resolved; None: the
    service loads it (gcs.check.mission_signing_key), an unsigned mission has none."""
