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

import dataclasses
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
    """Of the periods run, those that started more than a period late."""
    skipped_fraction: float
    """Of the periods due, those not run (a late period overtakes the ones before it)."""
    tick_lateness_p95_ms: float
    odometry_rate_fraction: dict[str, float]
    odometry_age_p95_ms: dict[str, float]
    refusal: str | None
    round_trip_p95_ms: dict[str, float] = field(default_factory=dict)
    """Each vehicle's MAVLink round trip (TIMESYNC) in the window, p95 (none: no reply)."""

    def figures(self) -> dict[str, object]:
        return {
            "periods": self.periods,
            "deadline_miss_fraction": self.deadline_miss_fraction,
            "skipped_fraction": self.skipped_fraction,
            "tick_lateness_p95_ms": self.tick_lateness_p95_ms,
            "odometry_rate_fraction": self.odometry_rate_fraction,
            "odometry_age_p95_ms": self.odometry_age_p95_ms,
            "round_trip_p95_ms": self.round_trip_p95_ms,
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

    def preflight(self, round_trips_s: dict[str, list[float]] | None = None) -> Preflight:
        """The window's figures against the limits; the first figure past its limit refuses.
        ``round_trips_s``: each vehicle's TIMESYNC round trips measured in the window."""
        n = len(self._t)
        period = 1.0 / self.control_hz
        late = np.array(self._lateness_s)
        misses = float(np.mean(late > period)) if n else 0.0
        # a period that a stall overtook was skipped, not run: a process frozen 120 ms of every
        # 320 ms started 4 % of the periods it ran late, and skipped 34 % of them
        due = max(n, round((self._t[-1] - self._t[0]) * self.control_hz) + 1) if n >= 2 else n
        skipped = (due - n) / due if due else 0.0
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
        trips = {
            nm: float(np.percentile(rt, 95) * 1e3) for nm, rt in (round_trips_s or {}).items() if rt
        }
        p = Preflight(n, misses, skipped, p95, rates, ages, None, trips)
        return dataclasses.replace(p, refusal=self._refusal(p))

    def _refusal(self, p: Preflight) -> str | None:
        """The first of the window's figures past its limit, said with the cure; None if none."""
        c, hz = self.cfg, self.control_hz
        if p.periods < 2:
            return (
                f"{p.periods} control periods in the {c.window_s:g} s before t = 0 (at least 2 "
                f"needed): the control loop did not run; {CURE}"
            )
        cannot = f"this machine cannot hold the {hz:g} Hz loop; {CURE}"
        if p.deadline_miss_fraction > c.max_deadline_miss_fraction:
            return (
                f"{p.deadline_miss_fraction:.0%} of the control periods before t = 0 started "
                f"over a period late (limit {c.max_deadline_miss_fraction:.0%}): {cannot}"
            )
        if p.skipped_fraction > c.max_skipped_fraction:
            return (
                f"{p.skipped_fraction:.0%} of the control periods before t = 0 were skipped, "
                f"overtaken by stalls of the process (limit {c.max_skipped_fraction:.0%}): "
                f"{cannot}"
            )
        if p.tick_lateness_p95_ms > c.max_tick_lateness_p95_ms:
            return (
                f"control periods started {p.tick_lateness_p95_ms:.0f} ms late (p95) before "
                f"t = 0 (limit {c.max_tick_lateness_p95_ms:g} ms); {CURE}"
            )
        rates, ages = p.odometry_rate_fraction, p.odometry_age_p95_ms
        slow = [(r, nm) for nm, r in rates.items() if r < c.min_odometry_rate_fraction]
        if slow:
            r, nm = min(slow)
            return (
                f"vehicle {nm}: ODOMETRY came at {r * hz:.0f} Hz before t = 0 ({r:.0%} of the "
                f"control rate, {hz:g} Hz; limit {c.min_odometry_rate_fraction:.0%}); {CURE}"
            )
        old = [(a, nm) for nm, a in ages.items() if a > c.max_odometry_age_p95_ms]
        if old:
            a, nm = max(old)
            return (
                f"vehicle {nm}: its ODOMETRY was {a:.0f} ms old (p95) when the control loop "
                f"read it before t = 0 (limit {c.max_odometry_age_p95_ms:g} ms); {CURE}"
            )
        far = [(a, nm) for nm, a in p.round_trip_p95_ms.items() if a > c.max_round_trip_p95_ms]
        if far:
            a, nm = max(far)
            return (
                f"vehicle {nm}: its MAVLink round trip was {a:.0f} ms (p95, TIMESYNC) before "
                f"t = 0 (limit {c.max_round_trip_p95_ms:g} ms): its state reaches the law and "
                "the law's command reaches it too late; the cure: a faster link (a radio's "
                "latency), or the law onboard"
            )
        return None

    def network_lost(self, silence_s: float | None, remote: list[str]) -> str | None:
        """The reason to hold the vehicles flown here because gamma from those flown
        elsewhere (``remote``) stopped ``silence_s`` ago, or None."""
        limit = self.cfg.hold_gamma_silence_s
        if silence_s is None or limit <= 0 or silence_s <= limit:
            return None
        return (
            f"the zenoh network is lost: no gamma from {', '.join(remote)} for "
            f"{silence_s:.1f} s (hard limit {limit:g} s, realtime.hold_gamma_silence_s); "
            "holding, then landing"
        )

    def in_flight(self, lateness_s: float, live_ages_s: list[float]) -> str | None:
        """The reason to hold the fleet now, or None."""
        c = self.cfg
        if c.hold_tick_lateness_ms > 0 and lateness_s * 1e3 > c.hold_tick_lateness_ms:
            return (
                f"a control period started {lateness_s * 1e3:.0f} ms late (hard limit "
                f"{c.hold_tick_lateness_ms:g} ms); {CURE}"
            )
        # over two vehicles or more: one vehicle's telemetry that stops is that vehicle lost
        # (gcs.run.vehicle_watch), not this machine starved, also for an agent of one
        if c.hold_odometry_age_ms > 0 and len(live_ages_s) >= 2:
            median = statistics.median(live_ages_s) * 1e3  # every period: no numpy for a few
            if median > c.hold_odometry_age_ms:
                return (
                    f"the vehicles' ODOMETRY was {median:.0f} ms old (median; hard limit "
                    f"{c.hold_odometry_age_ms:g} ms); {CURE}"
                )
        return None
