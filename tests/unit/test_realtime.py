"""gcs.realtime: the priority a real-time loop asks for, and the way back to where it was."""

from __future__ import annotations

import os
import threading

from gcs.realtime import FIFO_PRIORITY, NICE, raise_priority


def _scheduling() -> tuple[int, int, int]:
    return (
        os.sched_getscheduler(0),
        os.sched_getparam(0).sched_priority,
        os.getpriority(os.PRIO_PROCESS, 0),
    )


def test_the_priority_raised_is_said_and_restore_gives_back_the_one_before():
    """In a thread of its own (a priority is a thread's on Linux): what raise_priority says
    it got is what the thread has, and restore() puts back the policy and nice value it had,
    whether SCHED_FIFO was granted (root) or refused (nice, or nothing)."""
    seen: dict[str, object] = {}

    def body() -> None:
        seen["before"] = _scheduling()
        granted = raise_priority()
        seen["said"], seen["during"] = granted.said, _scheduling()
        granted.restore()
        seen["after"] = _scheduling()

    t = threading.Thread(target=body)
    t.start()
    t.join()
    policy, fifo, nice = seen["during"]  # type: ignore[misc]
    said = str(seen["said"])
    if said.startswith("SCHED_FIFO"):
        assert (policy, fifo) == (os.SCHED_FIFO, FIFO_PRIORITY)
    elif said.startswith("nice"):
        assert nice == NICE
    else:
        assert said.startswith("normal priority (SCHED_FIFO refused")
    assert seen["after"] == seen["before"]
