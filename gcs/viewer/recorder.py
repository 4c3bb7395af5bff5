"""The flight as Foxglove sees it: ``flight.mcap`` and, in ``gcs run --foxglove``, the same
channels live over Foxglove's WebSocket protocol.

Both sinks hang on one ``foxglove.Context``: a step is encoded once (by the Foxglove SDK, a
maintained writer of MCAP and of the WebSocket protocol) and goes to the file and to every
connected client. The topics and their schemas are those of :mod:`gcs.viewer.messages`
and :mod:`gcs.viewer.series`.

Times. Each message's log time (MCAP's ``log_time``, the WebSocket's timestamp) and the
``timestamp`` of the scene messages are

- in ``gcs sim``: the simulation's own time, ns from the start of the take-off (mission time
  t + T_pre), so that the file is the same byte for byte for the same mission;
- in ``gcs run``: wall time, ns since 1970, taken from the same wall clock as mission time.

Mission time t (0 starts the coordinated phase) is the ``t`` field of every
``/vehicles/<name>`` message, and ``gcs run`` adds its ``wall_time``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import foxglove
import numpy as np
from foxglove import Channel, Context, Schema
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from gcs.control.paths import PathSet
from gcs.flightlog import StepFrame
from gcs.viewer import DEFAULT_PORT, LAYOUT_NAME, MCAP_NAME, LiveView, series
from gcs.viewer import messages as fm
from gcs.viewer.layout import layout_json

__all__ = [
    "FoxgloveRecorder",
    "LiveView",
    "MCAP_NAME",
    "LAYOUT_NAME",
    "DEFAULT_PORT",
    "MISSION_EVERY_S",
]

MISSION_EVERY_S = 1.0
"""``/mission`` is logged at the first step and again every this many seconds of mission
time: a client that connects mid-flight, or a seek in a file, finds it within that."""
PROFILE = "tcpf"
CHUNK_BYTES = 256 * 1024
"""Chunks of this many bytes before compression: a crash loses the chunk being written, and
the chunks before it read back (the file's summary is written at the end). At 4 vehicles that
is under a second of flight, as the CSV's flush is (killed 14 s in: 0.09 s lost; with the
SDK's default of 1 MiB, 1.9 s)."""


class FoxgloveRecorder:
    """Logs steps to ``mcap_path`` (if given) and to a live WebSocket server (if given).

    ``names`` are the vehicles of this process, ``fleet_names`` the whole fleet (the columns
    of the link masks), ``paths`` their desired paths (rows as ``names``; ``gcs run`` sets
    them once its plan is built, after the server has started).
    """

    def __init__(
        self,
        names: Sequence[str],
        paths: PathSet | None,
        *,
        mcap_path: Path | None,
        fleet_names: Sequence[str] | None = None,
        live: LiveView | None = None,
        server_name: str = "gcs",
    ) -> None:
        self.names = list(names)
        self.fleet_names = list(names) if fleet_names is None else list(fleet_names)
        self.cols = [self.fleet_names.index(n) for n in self.names]
        self.paths = paths
        self.ctx = Context()
        self.tf = FrameTransformsChannel("/tf", context=self.ctx)
        self.mission = SceneUpdateChannel("/mission", context=self.ctx)
        self.references = SceneUpdateChannel("/references", context=self.ctx)
        self.links = SceneUpdateChannel("/links", context=self.ctx)
        schema = Schema(
            name=series.SCHEMA_NAME, encoding="ros2msg", data=series.SCHEMA_TEXT.encode()
        )
        self.series = [
            Channel(
                series.vehicle_topic(n), schema=schema, message_encoding="cdr", context=self.ctx
            )
            for n in self.names
        ]
        self.encoder = series.SeriesEncoder(self.names, self.fleet_names)
        self.scene: fm.Scene | None = None
        self._next_mission = -np.inf
        self.server = None
        if live is not None:
            self.server = foxglove.start_server(
                name=server_name, host=live.host, port=live.port, context=self.ctx
            )
        self._writer = None
        if mcap_path is not None:
            (mcap_path.parent / LAYOUT_NAME).write_text(layout_json(self.names), encoding="utf-8")
            self._writer = foxglove.open_mcap(
                mcap_path,
                allow_overwrite=True,
                context=self.ctx,
                # one thread, so that the file is the same for the same steps
                writer_options=MCAPWriteOptions(
                    compression=MCAPCompression.Zstd,
                    compression_threads=0,
                    profile=PROFILE,
                    chunk_size=CHUNK_BYTES,
                ),
            )

    @property
    def port(self) -> int | None:
        """The live server's port (the one bound, for port 0), or None."""
        return None if self.server is None else self.server.port

    def write(self, frame: StepFrame, log_time_ns: int, wall_time: float | None = None) -> None:
        """One step of every vehicle of ``names``."""
        x = frame.vec("pos")
        ns = int(log_time_ns)
        if self.scene is None:
            assert self.paths is not None, "the paths are set before the first step"
            self.scene = fm.Scene(self.names, self.paths)
        if frame.t >= self._next_mission:
            self.mission.log(self.scene.mission(ns), log_time=ns)
            self._next_mission = frame.t + MISSION_EVERY_S
        self.tf.log(self.scene.transforms(x, frame.R, ns), log_time=ns)
        self.references.log(self.scene.references(frame.vec("xd"), ns), log_time=ns)
        self.links.log(self.scene.links(x, frame.links_up, self.cols, ns), log_time=ns)
        msgs = self.encoder.encode(frame, wall_time)
        for ch, msg in zip(self.series, msgs, strict=True):
            ch.base.log(msg, ns)

    def close(self) -> None:
        """Finish the file (its summary and index) and stop the server; safe to call twice."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self.server is not None:
            self.server.stop()
            self.server = None
