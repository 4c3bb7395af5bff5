"""The one error of a run's start-up that the command line reports as a line of its own."""

from __future__ import annotations

__all__ = ["StartupError"]


class StartupError(RuntimeError):
    """The fleet could not be brought to the start (missing heartbeats, refused commands)."""
