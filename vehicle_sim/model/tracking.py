"""The inner loops' measured tracking bounds delta_p, delta_q, delta_r, delta_f (eqs 15-18 of
the paper), accumulated over N vehicles while they fly: max and RMS of |command - actual|."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["TrackingBounds", "TrackingRecord"]


@dataclass(frozen=True)
class TrackingBounds:
    """Measured inner-loop tracking (eqs 15-18): max and RMS of |command - actual|."""

    delta_p: float
    delta_q: float
    delta_r: float
    delta_f: float
    rms_p: float
    rms_q: float
    rms_r: float
    rms_f: float
    samples: int


class TrackingRecord:
    """The running max and sum of squares of the errors (p, q, r, f) of N vehicles."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._dmax = np.zeros((4, n))
        self._dsq = np.zeros((4, n))
        self._dcount = np.zeros(n, dtype=int)

    def add(self, flying: NDArray[np.bool_], n_flying: int, err: Array) -> None:
        """One sample of ``err`` (4, N: |rate errors| in rad/s, |thrust error| in N) for the
        ``n_flying`` vehicles ``flying``."""
        if n_flying == self.n:  # the usual case, in fewer operations
            np.maximum(self._dmax, err, out=self._dmax)
            err *= err
            self._dsq += err
            self._dcount += 1
            return
        self._dmax = np.where(flying, np.maximum(self._dmax, err), self._dmax)
        self._dsq += err**2 * flying
        self._dcount += flying

    def bounds(self, rows: range) -> list[TrackingBounds]:
        """delta_p, delta_q, delta_r (rad/s) and delta_f (N) of eqs 15-18 of the vehicles
        ``rows``."""
        out = []
        for i in rows:
            c = max(int(self._dcount[i]), 1)
            rms = np.sqrt(self._dsq[:, i] / c)
            dm = self._dmax[:, i]
            out.append(
                TrackingBounds(
                    delta_p=float(dm[0]),
                    delta_q=float(dm[1]),
                    delta_r=float(dm[2]),
                    delta_f=float(dm[3]),
                    rms_p=float(rms[0]),
                    rms_q=float(rms[1]),
                    rms_r=float(rms[2]),
                    rms_f=float(rms[3]),
                    samples=int(self._dcount[i]),
                )
            )
        return out
