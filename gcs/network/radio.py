"""A range-limited radio for gamma: ``[network] model = "range"``.

The reception model is the log-distance path loss with log-normal shadowing, the textbook
model of a radio link's reach (Rappaport, "Wireless Communications", the log-normal
shadowing and its coverage probability; the "transitional region" of Zuniga and
Krishnamachari, IEEE SECON 2004, is the same model seen from the receiver's side). The
received power falls by 10 eta log10(d) dB and varies around that by a normal number of dB of
deviation sigma, and a message gets through when it is above the receiver's threshold, so

    P(received | d) = Phi(10 eta log10(range_m / d) / sigma),

with range_m the distance at which half get through. The defaults are from measurements of
UAV links, as tabulated in "Autonomous Airborne Wireless Networks" (Wiley-IEEE, 2021, Table
2.2, "Measurement campaigns to characterize the path loss and large-scale AG propagation
fading"): eta = 2.0, as Yanmaz et al. measured for 802.11 between small UAVs over an open
field (2.01), and sigma = 4 dB, within the 2.8-5.3 dB that Khawaja et al. measured over
suburban and open fields; the edge is then gradual: 90 % get through at 0.55 range_m, 10 %
at 1.8 range_m. range_m itself is the radio's (power, antennas, rate): it has no default.

Where the vehicles are: at the sender's gamma, each on its own path (x_d_i(gamma_j) and
x_d_j(gamma_j)). That is where the paths put them when the fleet keeps together, it is what
``gcs check`` can analyse before a flight, and every process knows it from the message alone,
so ``gcs sim`` and ``gcs run`` drop the same messages. A vehicle far off its path (held) is
placed where its path is. No I/O.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.control.coordination import laplacian
from gcs.control.paths import PathSet
from gcs.control.so3 import Array
from gcs.mission.schema import RadioConfig
from gcs.network.schedule import LinkSchedule

__all__ = ["RangeRadio", "RangeSchedule", "delivery_probability", "range_report"]


def _probability(d: float, cfg: RadioConfig) -> float:
    z = 10.0 * cfg.path_loss_exponent * math.log10(cfg.range_m / max(d, 1e-3)) / cfg.shadowing_db
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def delivery_probability(d: Array | float, cfg: RadioConfig) -> Array:
    """P(received) at distances d, m."""
    return np.vectorize(lambda x: _probability(x, cfg))(np.asarray(d, dtype=float))


class RangeRadio:
    """Who hears whom, by distance, for one fleet's paths."""

    def __init__(self, paths: PathSet, cfg: RadioConfig) -> None:
        self.paths, self.cfg = paths, cfg
        self._at: tuple[float, Array] | None = None
        """The fleet's positions at the last gamma asked for (a message is offered to each of
        its receivers in turn)."""

    def positions(self, gamma: float) -> Array:
        if self._at is None or self._at[0] != gamma:
            x = self.paths.evaluate(np.full(len(self.paths), gamma)).x_d
            self._at = (gamma, x)
        return self._at[1]

    def probability(self, receiver: int, sender: int, gamma: float) -> float:
        """P(receiver hears sender's message sent at gamma)."""
        x = self.positions(gamma)
        return _probability(float(np.linalg.norm(x[receiver] - x[sender])), self.cfg)

    def in_range(self, rows: list[int], gammas: Array) -> NDArray[np.bool_]:
        """(len(rows), N) whom each receiver of ``rows`` has within range_m at its own gamma,
        as a message sent at that gamma would be judged: the links as a view shows them
        (half or more of the messages get through)."""
        # the fleet at each distinct gamma in one evaluation: (N, G, 3), then row k's at its own
        distinct, which = np.unique(np.asarray(gammas, dtype=float), return_inverse=True)
        x = self.paths.sample(distinct)[:, which].transpose(1, 0, 2)  # (rows, N, 3)
        r = np.asarray(rows, dtype=np.intp)
        out = np.linalg.norm(x - x[np.arange(len(r)), r][:, None], axis=2) <= self.cfg.range_m
        out[np.arange(len(r)), r] = False
        return np.asarray(out)


class RangeSchedule:
    """A link schedule seen through the radio at equal gamma = t (the fleet on its schedule):
    a link is up when the schedule has it up and its ends are within range_m. What ``gcs
    check`` analyses (eq 19's excitation, the consensus, the topology advice) on a range
    model; the rest of the schedule's interface is the schedule's own."""

    def __init__(self, schedule: LinkSchedule, radio: RangeRadio) -> None:
        self.schedule, self.radio = schedule, radio
        self.names, self.index, self.base = schedule.names, schedule.index, schedule.base

    def adjacency(self, t: float) -> NDArray[np.bool_]:
        n = len(self.names)
        g = min(max(t, 0.0), self.radio.paths.duration_s)
        return self.schedule.adjacency(t) & self.radio.in_range(list(range(n)), np.full(n, g))


def range_report(sched: RangeSchedule, horizon_s: float, dt: float = 0.05) -> dict[str, Any]:
    """Over the flight at equal gamma: each base link's share of the time in range, the links
    never in range, and the share of the time the links in range connect the fleet."""
    names, base = sched.names, sched.base
    n = len(names)
    times = np.arange(0.0, horizon_s + 1e-9, dt)
    up = np.stack([sched.adjacency(float(t)) for t in times])
    iu = [(i, j) for i in range(n) for j in range(i + 1, n) if base[i, j]]
    share = {f"{names[i]}-{names[j]}": float(up[:, i, j].mean()) for i, j in iu}
    connected = [n < 2 or bool(np.linalg.eigvalsh(laplacian(a))[1] > 1e-9) for a in up]
    return {
        "range_m": sched.radio.cfg.range_m,
        "link_in_range_share": share,
        "never_in_range": [k for k, v in share.items() if v == 0.0],
        "connected_share": float(np.mean(connected)),
    }
