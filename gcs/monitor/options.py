"""What ``gcs monitor`` is asked to do: one frozen dataclass, whose defaults are also the
command line's."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from gcs.run.options import RunOptions
from gcs.viewer import LiveView

__all__ = ["MonitorOptions"]


@dataclass(frozen=True)
class MonitorOptions:
    out_dir: Path
    zenoh_host: str = RunOptions.zenoh_host
    zenoh_base_port: int = RunOptions.zenoh_base_port
    zenoh_router: tuple[str, ...] = ()
    wait_s: float = 120.0
    """How long to wait for the first step of any vehicle."""
    silence_s: float = 10.0
    """How long after the last step heard to wait for the summaries still missing."""
    lag_s: float = 1.0
    """The view's delay behind the fleet: a step is given out this late at the latest."""
    progress: TextIO | None = None
    foxglove: LiveView | None = None
    mcap: bool = True
    signing_key: bytes | None = field(default=None, repr=False)
