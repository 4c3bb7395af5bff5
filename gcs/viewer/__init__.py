"""What Foxglove shows of a flight: its messages (:mod:`gcs.viewer.messages`), the recorder
that writes ``flight.mcap`` and serves them live (:mod:`gcs.viewer.recorder`), and the layout
that opens them (:mod:`gcs.viewer.layout`)."""

DEFAULT_PORT = 8765
"""The live view's port: Foxglove's own default for a WebSocket connection."""
MCAP_NAME = "flight.mcap"
LAYOUT_NAME = "foxglove-layout.json"
"""Written beside flight.mcap: the layout of :mod:`gcs.viewer.layout` for these vehicles."""
