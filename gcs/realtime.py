"""What a real-time process of ours can do to stay on time on a busy machine: the ground
service's control loop, and vehicle-sim (which, as PX4 SITL's threads, asks for it too).

By default (not with ``gcs run --no-realtime``) the control loop's thread asks for SCHED_FIFO
at priority ``FIFO_PRIORITY`` (Linux, needs CAP_SYS_NICE or root); where that is refused, a
nice value of ``NICE`` instead; where that is refused too, it stays as it is. What was granted
is said at start and kept in the summary (``control.priority``). The loop sleeps between
ticks, so a real-time priority cannot starve the machine. The threads it makes after (zenoh's)
inherit the priority. Measured on the 64-vehicle ring, two vehicle-sim processes, this 2-core
VM (docs/results.md, "gcs run at scale"):

- normal priority: deadline misses 53-198 in about 2,100 ticks (median 143 of eight runs),
  arrival spread 0.05-0.23 s;
- raised, inherited: 33-94 (median 49 of five), spread 0.03-0.05 s;
- raised for the service alone (SCHED_RESET_ON_FORK: simulators and threads at normal
  priority): 3-5 misses, but the simulators fell behind: spread 0.13-0.48 s, command latency
  p99 29-86 ms. Not kept: the flight is what counts.

Only the real-time part runs at that priority: from when the simulators are started to when
the fleet is down (gcs run), from the set-up done to the exit (vehicle-sim), so that no
process starts, imports or writes its summary at SCHED_FIFO. A SCHED_FIFO thread is not
time-sliced against another of its priority: it keeps its core until it sleeps. With the
priority raised before the simulators were started, each started at SCHED_FIFO and spent its
first second of CPU (its imports) holding a core; in CI, where two fleets run at once, every
other real-time loop then waited 100-340 ms (seen by a SCHED_FIFO probe beside the suite,
2026-12-25: two or three such start-ups and a service's set-up runnable on the two cores),
and a flight was held for ODOMETRY 500 ms old. :meth:`Priority.restore` takes the thread back
to where it was.

Measured and not kept: freezing the collector's heap after the start-up (``gc.freeze``), and
switching the collector off for the flight; neither changed the deadline misses of the
64-vehicle ring beyond the run-to-run spread of this VM (docs/results.md, "gcs run at scale").
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, replace

__all__ = ["raise_priority", "Priority", "FIFO_PRIORITY", "NICE"]

FIFO_PRIORITY = 10
NICE = -10


@dataclass(frozen=True)
class Priority:
    """What :func:`raise_priority` granted, and the calling thread's scheduling before it."""

    said: str
    policy: int | None = None
    """The scheduling policy before (None: this system has no sched_setscheduler)."""
    fifo_before: int = 0
    nice_before: int = 0

    def __str__(self) -> str:
        return self.said

    def restore(self) -> None:
        """The calling thread's scheduling as it was before (where it can be set back)."""
        if self.policy is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, self.policy, os.sched_param(self.fifo_before))
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, 0, self.nice_before)


def raise_priority() -> Priority:
    """Raise this thread's scheduling priority as far as allowed: what it got, in words, and
    how to go back."""
    fifo = hasattr(os, "sched_setscheduler")
    before = Priority(
        "",
        os.sched_getscheduler(0) if fifo else None,
        os.sched_getparam(0).sched_priority if fifo else 0,
        os.getpriority(os.PRIO_PROCESS, 0),
    )
    why = "not supported here"
    if fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
            return replace(before, said=f"SCHED_FIFO priority {FIFO_PRIORITY}")
        except OSError as exc:
            why = exc.strerror or str(exc)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, NICE)
        return replace(before, said=f"nice {NICE} (SCHED_FIFO refused: {why})")
    except OSError as exc:
        said = f"normal priority (SCHED_FIFO refused: {why}; nice {NICE}: {exc.strerror or exc})"
        return replace(before, said=said)
