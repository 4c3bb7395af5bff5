"""Telling a vehicle's restart from its telemetry time stamps.

ODOMETRY ``time_usec`` counts from the autopilot's boot (PX4 and vehicle-sim alike), so the
offset ``local arrival time - boot time`` of a running vehicle stays constant up to the link's
jitter. A restarted autopilot boots later: the offset jumps forward by the time it was up. A
restart is confirmed only when ``confirm`` samples in a row agree on one new offset, so that a
single stray or forged datagram (unsigned links) neither declares a restart nor hides one, and
only when the boot time itself went back: an autopilot whose clock stalled and goes on from
where it was (a frozen process) gets a new offset but is no restart.
The tolerance is wider than any stall of the ground's event loop (datagrams that queued up
meanwhile arrive late, all at once); a restart sooner after boot than that shows anyway as a
lost heartbeat followed by a return.
"""

from __future__ import annotations

import math

__all__ = ["BootWatch"]


class BootWatch:
    def __init__(self, confirm: int = 5, tolerance_s: float = 2.0, agree_s: float = 0.5) -> None:
        self.confirm = confirm
        self.tolerance_s = tolerance_s
        """A sample whose offset is this close to the established one is the same boot."""
        self.agree_s = agree_s
        """Samples of a new boot agree this closely with each other."""
        self.offset_s = math.nan
        """The established offset: local clock minus boot time, s."""
        self._candidate = math.nan
        self._count = 0
        self._last_boot_s = -math.inf
        """Boot time of the newest sample of the established boot."""
        self.restarts = 0
        self.last_jump_s = 0.0
        """How far the boot time went back against the local clock at the newest restart."""

    def feed(self, boot_s: float, local_s: float) -> bool:
        """One telemetry sample; True when it confirms a restart."""
        off = local_s - boot_s
        if math.isnan(self.offset_s):
            self.offset_s = off
            self._last_boot_s = boot_s
            return False
        if abs(off - self.offset_s) <= self.tolerance_s:
            self._count = 0
            self._last_boot_s = max(self._last_boot_s, boot_s)
            # follow slow drift of the two clocks
            self.offset_s += 0.01 * (off - self.offset_s)
            return False
        if self._count and abs(off - self._candidate) <= self.agree_s:
            self._count += 1
        else:
            self._candidate, self._count = off, 1
        if self._count < self.confirm:
            return False
        jump = self._candidate - self.offset_s
        restarted = jump > 0 and boot_s < self._last_boot_s  # booted again, later
        self.offset_s, self._count, self._last_boot_s = self._candidate, 0, boot_s
        if restarted:
            self.restarts += 1
            self.last_jump_s = jump
        return restarted
