"""What Foxglove shows of a flight: its messages (:mod:`gcs.viewer.messages`), the recorder
that writes ``flight.mcap`` and serves them live (:mod:`gcs.viewer.recorder`), and the layout
that opens them (:mod:`gcs.viewer.layout`)."""

from dataclasses import dataclass

DEFAULT_PORT = 8765
"""The live view's port: Foxglove's own default for a WebSocket connection."""
MCAP_NAME = "flight.mcap"
LAYOUT_NAME = "foxglove-layout.json"
"""Written beside flight.mcap: the layout of :mod:`gcs.viewer.layout` for these vehicles."""


@dataclass(frozen=True)
class LiveView:
    """Where ``gcs run --foxglove`` serves: host and port (0: a free one)."""

    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
