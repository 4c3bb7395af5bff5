"""The pre-flight real-time gate and the in-flight hard limits of ``gcs run``, without I/O.

Before t = 0 every vehicle takes off and hovers under the ground's own control loop: that is a
rehearsal of what the coordinated phase asks of the machine. Over its last ``window_s`` the
gate samples each control period: how late it started, and how old each vehicle's newest
ODOMETRY was and how many had come. At t = 0 it compares the figures with the mission's
``[realtime]`` limits (gcs.mission.schema.RealtimeConfig). A figure past its limit refuses the
coordinated phase: the service holds the fleet, lands it and ends with status ``refused`` and
one line naming the figure, its limit and the cure. In flight, a control period that starts
``hold_tick_lateness_ms`` late, or a median ODOMETRY age past ``hold_odometry_age_ms``, holds the
fleet as the separation hold does. The clock and the links stay the caller's: tests drive it
with numbers.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field

import numpy as np

from gcs.mission.schema import RealtimeConfig

__all__ = ["RealtimeGate", "Preflight"]

CURE = (
    "the cure: fewer vehicle-sim processes (a larger --count), fewer vehicles, or a faster machine"
)


@dataclass(frozen=True)
class Preflight:
    """What the window measured, and the refusal (None: the flight may go on)."""

    periods: int
    deadline_miss_fraction: float
    tick_lateness_p95_ms: float
    odometry_rate_fraction: dict[str, float]
    odometry_age_p95_ms: dict[str, float]
    refusal: str | None

    def figures(self) -> dict[str, object]:
        return {
            "periods": self.periods,
            "deadline_miss_fraction": self.deadline_miss_fraction,
            "tick_lateness_p95_ms": self.tick_lateness_p95_ms,
            "odometry_rate_fraction": self.odometry_rate_fraction,
            "odometry_age_p95_ms": self.odometry_age_p95_ms,
            "refused": self.refusal,
        }


@dataclass
class RealtimeGate:
    cfg: RealtimeConfig
    names: list[str]
    control_hz: float
    """The control rate, Hz: the loop needs a fresh ODOMETRY each period, so this is also the
    ODOMETRY rate the window's rates are measured against (the service asks for more, and PX4
    sends it at EKF2's 100 Hz at most)."""
    _lateness_s: list[float] = field(default_factory=list)
    _ages_s: list[list[float]] = field(default_factory=list)
    _t: list[float] = field(default_factory=list)
    _counts: list[list[int]] = field(default_factory=list)

    def sample(self, t: float, lateness_s: float, ages_s: list[float], counts: list[int]) -> None:
        """One control period before t = 0: mission time, how late it started, each vehicle's
        ODOMETRY age and how many ODOMETRY it has received so far."""
        if t < -self.cfg.window_s or t >= 0.0:
            return
        self._t.append(t)
        self._lateness_s.append(lateness_s)
        self._ages_s.append(list(ages_s))
        self._counts.append(list(counts))

    def preflight(self) -> Preflight:
        """The window's figures against the limits; the first figure past its limit refuses."""
        c = self.cfg
        n = len(self._t)
        period = 1.0 / self.control_hz
        late = np.array(self._lateness_s)
        misses = float(np.mean(late > period)) if n else 0.0
        p95 = float(np.percentile(late, 95) * 1e3) if n else 0.0
        rates: dict[str, float] = {}
        ages: dict[str, float] = {}
        if n >= 2:
            span = self._t[-1] - self._t[0]
            counts = np.array(self._counts)
            age = np.array(self._ages_s)
            for j, name in enumerate(self.names):
                got = (counts[-1, j] - counts[0, j]) / span if span > 0 else 0.0
                rates[name] = float(got / self.control_hz)
                ages[name] = float(np.percentile(age[:, j], 95) * 1e3)
        refusal = None
        if n < 2:
            refusal = (
                f"{n} control periods in the {c.window_s:g} s before t = 0 (at least 2 needed): "
                f"the control loop did not run; {CURE}"
            )
        elif misses > c.max_deadline_miss_fraction:
            refusal = (
                f"{misses:.0%} of the control periods before t = 0 started over a period late "
                f"(limit {c.max_deadline_miss_fraction:.0%}): this machine cannot hold the "
                f"{self.control_hz:g} Hz loop; {CURE}"
            )
        elif p95 > c.max_tick_lateness_p95_ms:
            refusal = (
                f"control periods started {p95:.0f} ms late (p95) before t = 0 (limit "
                f"{c.max_tick_lateness_p95_ms:g} ms); {CURE}"
            )
        else:
            slow = [(r, nm) for nm, r in rates.items() if r < c.min_odometry_rate_fraction]
            old = [(a, nm) for nm, a in ages.items() if a > c.max_odometry_age_p95_ms]
            if slow:
                r, nm = min(slow)
                refusal = (
                    f"vehicle {nm}: ODOMETRY came at {r * self.control_hz:.0f} Hz before t = 0 "
                    f"({r:.0%} of the control rate, {self.control_hz:g} Hz; limit "
                    f"{c.min_odometry_rate_fraction:.0%}); {CURE}"
                )
            elif old:
                a, nm = max(old)
                refusal = (
                    f"vehicle {nm}: its ODOMETRY was {a:.0f} ms old (p95) when the control "
                    f"loop read it before t = 0 (limit {c.max_odometry_age_p95_ms:g} ms); {CURE}"
                )
        return Preflight(n, misses, p95, rates, ages, refusal)

    def in_flight(self, lateness_s: float, live_ages_s: list[float]) -> str | None:
        """The reason to hold the fleet now, or None."""
        c = self.cfg
        if c.hold_tick_lateness_ms > 0 and lateness_s * 1e3 > c.hold_tick_lateness_ms:
            return (
                f"a control period started {lateness_s * 1e3:.0f} ms late (hard limit "
                f"{c.hold_tick_lateness_ms:g} ms); {CURE}"
            )
        if c.hold_odometry_age_ms > 0 and live_ages_s:
            median = statistics.median(live_ages_s) * 1e3  # every period: no numpy for a few
            if median > c.hold_odometry_age_ms:
                return (
                    f"the vehicles' ODOMETRY was {median:.0f} ms old (median; hard limit "
                    f"{c.hold_odometry_age_ms:g} ms); {CURE}"
                )
        return None
