"""Topology advice: which links to add so that eq 29's consensus settles in time.

The slowest disagreement mode of eq 29 on a sparse graph is the lambda_2 mode (the Fiedler
value of the graph's Laplacian; gcs.control.analysis.consensus_settling), so the links that
help most are those that raise lambda_2 most. Choosing the k links that maximize lambda_2 is
a hard combinatorial problem; the greedy heuristic of Ghosh and Boyd ("Growing well-connected
graphs", IEEE CDC 2006) adds, one at a time, the missing link (i, j) with the largest
(v_i - v_j)^2, v the unit Fiedler vector of the present graph: the first-order growth of
lambda_2 when that link is added. After each addition the settling time is computed exactly
(all of the graph's modes, the delay scaling), and the advice stops at the first graph that
settles within the target. Pure math, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.control.analysis import consensus_settling
from gcs.control.coordination import TCParams
from gcs.control.so3 import Array

__all__ = ["LinkAdvice", "advise_links"]


@dataclass(frozen=True)
class LinkAdvice:
    links: list[tuple[int, int]]
    """The links to add, in the order chosen (i < j)."""
    lambda_2: tuple[float, float]
    """lambda_2 of the mean Laplacian before and after."""
    settling_s: tuple[float, float]
    """The consensus's settling time before and after, s."""
    met: bool
    """The settling time after is within the target (else: the most that max_links gave)."""


def _fiedler(L: Array) -> tuple[float, Array]:
    w, v = np.linalg.eigh(L)
    return float(w[1]), v[:, 1]


def advise_links(
    L_mean: Array,
    present: NDArray[np.bool_],
    weight: float,
    tc: TCParams,
    scale: float,
    target_s: float,
    max_links: int,
) -> LinkAdvice:
    """Links to add to the graph whose time-averaged Laplacian is ``L_mean`` (links
    ``present``, an (n, n) symmetric mask) so that the consensus settles within ``target_s``:
    each added link counts with ``weight``, the fraction of the time a link is up (the
    schedule's dropouts); at most ``max_links``."""
    L = np.array(L_mean, dtype=float)
    have = np.array(present, dtype=bool) | np.eye(len(L), dtype=bool)
    before = consensus_settling(L, tc, scale)
    after, added = before, list[tuple[int, int]]()
    iu = np.triu_indices(len(L), 1)
    while after.settling_s > target_s and len(added) < max_links:
        missing = ~have[iu]
        if not missing.any():
            break
        _, v = _fiedler(L)
        gain = np.where(missing, (v[iu[0]] - v[iu[1]]) ** 2, -math.inf)
        k = int(np.argmax(gain))
        i, j = int(iu[0][k]), int(iu[1][k])
        e = np.zeros(len(L))
        e[i], e[j] = 1.0, -1.0
        L += weight * np.outer(e, e)
        have[i, j] = have[j, i] = True
        added.append((i, j))
        after = consensus_settling(L, tc, scale)
    return LinkAdvice(
        added,
        (before.lambda_2, after.lambda_2),
        (before.settling_s, after.settling_s),
        after.settling_s <= target_s,
    )
