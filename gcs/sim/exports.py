"""``gcs sim``'s exports, ``log.csv`` and ``flight.mcap``, written by a child process.

Formatting a step's rows and encoding its Foxglove messages is Python work of about 1 ms a
step for 64 vehicles (``gcs bench``), as much as the rest of the flight loop; in a process of
its own it runs beside the flight, on another core. The flight sends each step as it is logged
(pickled: about 0.1 ms) and waits only when the child falls a pipe's buffer behind. The files
are those the same writers make in the flight's own process, byte for byte: the child writes
the same steps in the same order.

Nothing is lost to a crash of the flight: the child writes every step it was sent and closes
the files when the pipe ends, however it ends. A failure of the child (a full disk) surfaces in
the flight as :class:`ExportError` at the next step.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import traceback
from multiprocessing.connection import Connection
from pathlib import Path

from gcs.flightlog import FlightLogWriter, StepFrame
from gcs.mission.schema import Mission

__all__ = ["ExportError", "Exports"]


class ExportError(RuntimeError):
    """The export process failed; its message says how."""


def _write(
    conn: Connection, errors: Connection, out_dir: Path, mission: Mission, mcap: bool
) -> None:
    """The child: every step from ``conn`` into the files, until None or the pipe's end."""
    from gcs.fleet.plan import build_plan
    from gcs.viewer.recorder import MCAP_NAME, FoxgloveRecorder

    names = [v.name for v in mission.vehicles]
    dt = 1.0 / mission.mission.control_rate_hz
    log = None
    rec = None
    try:
        log = FlightLogWriter(out_dir / "log.csv", names)
        if mcap:
            rec = FoxgloveRecorder(names, build_plan(mission).paths, mcap_path=out_dir / MCAP_NAME)
        while True:
            try:
                item = conn.recv()
            except EOFError:  # the flight ended without saying so: keep what came
                break
            if item is None:
                break
            k, frame = item
            log.write(frame)
            if rec is not None:  # log time: the simulation's, from the take-off
                rec.write(frame, round(k * dt * 1e9))
    except BaseException:
        errors.send(traceback.format_exc(limit=3).strip().splitlines()[-1])
        raise
    finally:
        if log is not None:
            log.close()
        if rec is not None:
            rec.close()


class Exports:
    """The export process of one ``gcs sim`` run (a context manager: closing waits for it)."""

    def __init__(self, out_dir: Path, mission: Mission, mcap: bool) -> None:
        ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no inherited threads
        recv, self._send = ctx.Pipe(duplex=False)
        self._errors, err_send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(
            target=_write, args=(recv, err_send, out_dir, mission, mcap), name="gcs-sim-exports"
        )
        self._proc.start()
        recv.close()
        err_send.close()

    def _failed(self) -> ExportError:
        why = "it exited"
        with contextlib.suppress(EOFError, OSError):
            if self._errors.poll(5.0):
                why = self._errors.recv()
        return ExportError(f"writing log.csv / flight.mcap failed: {why}")

    def write(self, k: int, frame: StepFrame) -> None:
        """Step k's frame to the files."""
        try:
            self._send.send((k, frame))
        except (BrokenPipeError, ConnectionResetError):
            raise self._failed() from None

    def close(self) -> None:
        """Send the end, wait for the files to be complete; ExportError if they are not."""
        if self._send.closed:
            return
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):
            self._send.send(None)
        self._send.close()
        self._proc.join()
        if self._proc.exitcode != 0:
            raise self._failed()

    def __enter__(self) -> Exports:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *rest: object) -> None:
        if exc_type is None:
            self.close()
        else:  # the flight's own error (or Ctrl-C, which the child saw too) is the one to tell
            with contextlib.suppress(ExportError):
                self.close()
