"""What a real-time process of ours can do to stay on time on a busy machine: the ground
service's control loop, and vehicle-sim (which, as PX4 SITL's threads, asks for it too).

By default (not with ``gcs run --no-realtime``) the control loop's thread asks for SCHED_FIFO
at priority ``FIFO_PRIORITY`` (Linux, needs CAP_SYS_NICE or root); where that is refused, a
nice value of ``NICE`` instead; where that is refused too, it stays as it is. What was granted
is said at start and kept in the summary (``control.priority``). The loop sleeps between
ticks, so a real-time priority cannot starve the machine. The threads it makes (zenoh's) and
the simulators it starts inherit the priority: they are the vehicles' autopilots, which run
real-time on a vehicle. Measured on the 64-vehicle ring, two vehicle-sim processes, this 2-core
VM (docs/results.md, "gcs run at scale"):

- normal priority: deadline misses 53-198 in about 2,100 ticks (median 143 of eight runs),
  arrival spread 0.05-0.23 s;
- raised, inherited: 33-94 (median 49 of five), spread 0.03-0.05 s;
- raised for the service alone (SCHED_RESET_ON_FORK: simulators and threads at normal
  priority): 3-5 misses, but the simulators fell behind: spread 0.13-0.48 s, command latency
  p99 29-86 ms. Not kept: the flight is what counts.

Measured and not kept: freezing the collector's heap after the start-up (``gc.freeze``), and
switching the collector off for the flight; neither changed the deadline misses of the
64-vehicle ring beyond the run-to-run spread of this VM (docs/results.md, "gcs run at scale").
"""

from __future__ import annotations

import os

__all__ = ["raise_priority", "FIFO_PRIORITY", "NICE"]

FIFO_PRIORITY = 10
NICE = -10


def raise_priority() -> str:
    """Raise this thread's scheduling priority as far as allowed; what it got, in words."""
    why = "not supported here"
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
            return f"SCHED_FIFO priority {FIFO_PRIORITY}"
        except OSError as exc:
            why = exc.strerror or str(exc)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, NICE)
        return f"nice {NICE} (SCHED_FIFO refused: {why})"
    except OSError as exc:
        return f"normal priority (SCHED_FIFO refused: {why}; nice {NICE}: {exc.strerror or exc})"
