"""Where vehicles were along their paths, as figures: each position's progress (the gamma of
the closest point of its path), when the paths' ends and fixed points of them were reached, and
how close vehicles came. Used by gcs.summary for the estimate and for the truth alike."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.control.paths import PathSet
from gcs.control.so3 import Array
from gcs.flightlog import FlightLog

__all__ = [
    "PASSAGE_FRACTIONS",
    "SETTLED_FROM_S",
    "Rows",
    "Track",
    "track_figures",
    "closest_pair",
    "first_within",
    "nominal_arrivals",
    "once_away",
    "passage_times",
    "progress_along",
    "spread",
]

SETTLED_FROM_S = 3.0
"""Mission time after which the initial errors (vehicle A's 2 m) are taken as absorbed, s."""
PASSAGE_FRACTIONS = (0.5, 0.625, 0.75)
"""Where along the paths (fractions of duration_s) the passage spread is taken: where the
septic timing law moves at 2.19, 1.80 and 0.92 times its mean speed, and past the first
quarter, where a vehicle that started off its path may still be joining it."""


def _project(X: Array, P0: Array, seg: Array) -> tuple[Array, Array]:
    """Squared distances from each row of X (M, 3) to segments P0 + s seg (M, K, 3), and s."""
    rel = X[:, None, :] - P0
    s = np.clip((rel * seg).sum(axis=2) / np.maximum((seg**2).sum(axis=2), 1e-12), 0.0, 1.0)
    return ((rel - s[..., None] * seg) ** 2).sum(axis=2), s


def progress_along(paths: PathSet, pos: Array, samples: int = 1501, coarse: int = 10) -> Array:
    """gamma of the closest path point for each (step, vehicle) position (T, N, 3) -> (T, N).

    The path is a polyline of ``samples`` points; the nearest of every ``coarse``-th point is
    found first (one matrix product), then the nearest of the fine segments over two coarse
    intervals on either side of it (for a smooth path that does not come back near itself,
    the segment a search of all of them finds, at a fraction of the cost)."""
    grid = np.linspace(0.0, paths.duration_s, samples)
    pts = paths.sample(grid)  # (N, G, 3)
    T, N, _ = pos.shape
    out = np.full((T, N), np.nan)
    cidx = np.arange(0, samples, coarse)
    if cidx[-1] != samples - 1:
        cidx = np.append(cidx, samples - 1)
    width = 4 * coarse
    for i in range(N):
        P = pts[i]
        C = P[cidx]
        cc = np.einsum("kj,kj->k", C, C)
        for start in range(0, T, 512):
            X = pos[start : start + 512, i]
            ok = np.all(np.isfinite(X), axis=1)
            if not ok.any():
                continue
            Xo = X[ok]
            # |X - C|^2 less |X|^2, the same for every coarse point of a row
            kc = np.argmin(cc[None, :] - 2.0 * (Xo @ C.T), axis=1)
            lo = cidx[np.maximum(kc - 2, 0)]
            fine = np.minimum(lo[:, None] + np.arange(width)[None, :], samples - 2)
            d2, s = _project(Xo, P[fine], P[fine + 1] - P[fine])
            k = np.argmin(d2, axis=1)
            rows = np.arange(len(k))
            g = grid[fine[rows, k]] + s[rows, k] * (grid[1] - grid[0])
            block = out[start : start + 512, i]
            block[ok] = g
    return out


def nominal_arrivals(paths: PathSet, arrival_radius_m: float, step_s: float = 1e-3) -> Array:
    """Per vehicle the first t at which x_d(t) is within arrival_radius_m of its end point: when
    a vehicle that keeps the schedule (gamma = t) arrives."""
    ends = paths.end_points()[:, None, :]
    # a coarse pass finds the interval of the first crossing, a fine one within it
    coarse = np.arange(0.0, paths.duration_s + 10 * step_s, 10 * step_s)
    coarse[-1] = min(coarse[-1], paths.duration_s)
    d = once_away(np.linalg.norm(paths.sample(coarse) - ends, axis=2).T, arrival_radius_m)
    t_hit = first_within(coarse, d, arrival_radius_m)
    out = np.full(len(paths), np.nan)
    for i in np.flatnonzero(np.isfinite(t_hit)):
        fine = np.arange(max(t_hit[i] - 10 * step_s, 0.0), t_hit[i] + 0.5 * step_s, step_s)
        d_i = np.linalg.norm(paths.sample(fine, rows=[int(i)])[0] - ends[i], axis=1)
        out[i] = first_within(fine, d_i[:, None], arrival_radius_m)[0]
    return out


def once_away(dist: Array, radius: float) -> Array:
    """dist (T, N) to the end point, infinite until the first step at which it is beyond the
    radius: a closed path (a full ring) starts at its end, and has not arrived there then."""
    left = np.maximum.accumulate(dist > radius, axis=0)
    return np.where(left, dist, np.inf)


def first_within(times: Array, dist: Array, radius: float) -> Array:
    """Per column of dist (T, N) the first of times (T,) at which it is <= radius; NaN if
    never (a NaN distance, a step without a row, is not within)."""
    hit = dist <= radius
    return np.where(hit.any(axis=0), times[np.argmax(hit, axis=0)], np.nan)


def spread(a: Array) -> Array:
    """max - min over the last axis (vehicles); NaN where there is no vehicle."""
    if a.shape[-1] == 0:
        return np.full(a.shape[:-1], np.nan)
    return np.asarray(np.nanmax(a, axis=-1) - np.nanmin(a, axis=-1))


def closest_pair(
    P: Array, iu: tuple[NDArray[np.intp], NDArray[np.intp]], block: int = 256
) -> tuple[float, int, int]:
    """The smallest distance between two vehicles over the steps of P (T, N, 3): (distance,
    step, pair index in ``iu``), NaN positions left out, (nan, -1, -1) when there is none.
    Block by block over the steps and over the pairs of ``iu`` only: all N x N distances at
    once were 300 MB at 64 vehicles, most of gcs sim's peak memory."""
    best, at, pair = math.inf, -1, -1
    if iu[0].size == 0:
        return math.nan, at, pair
    for s in range(0, len(P), block):
        d = np.linalg.norm(P[s : s + block, iu[0]] - P[s : s + block, iu[1]], axis=2)
        if np.isnan(d).all():
            continue
        m = float(np.nanmin(d))
        if m < best:  # strictly: the first step of the closest approach, as one argmin
            k, j = np.unravel_index(int(np.nanargmin(d)), d.shape)
            best, at, pair = m, s + int(k), int(j)
    return (best if at >= 0 else math.nan), at, pair


def passage_times(progress: Array, t: Array, at_gamma: Array) -> Array:
    """(F, N) the first instants at which each vehicle's progress (T, N) passes each of
    ``at_gamma`` (F,) from below, linearly interpolated between steps t (T,); NaN if it never
    does (it was past it from the first row: gcs.summary passes the rows from t = 3 s on, so
    that a vehicle that started off its path and joined it beyond the point is not counted).
    The first passage: a vehicle that moves slowly there (a short path) may wander back over
    the point by its position error and pass it again later."""
    out = np.full((len(at_gamma), progress.shape[1]), np.nan)
    p = np.where(np.isfinite(progress), progress, -np.inf)
    for f, g in enumerate(at_gamma):
        crossed = (p[:-1] < g) & (p[1:] >= g)
        for i in np.flatnonzero(crossed.any(axis=0)):
            k = int(np.argmax(crossed[:, i])) + 1
            w = (g - p[k - 1, i]) / (p[k, i] - p[k - 1, i]) if np.isfinite(p[k - 1, i]) else 1.0
            out[f, i] = t[k - 1] + w * (t[k] - t[k - 1])
    return out


@dataclass(frozen=True)
class Rows:
    """Which rows of a log each figure is taken over."""

    coord: NDArray[np.bool_]
    """(T,) the coordinated phase."""
    hold: NDArray[np.bool_]
    """(T,) the fleet holding at its ends."""
    settled: NDArray[np.bool_]
    """(T, N) coordinated, from SETTLED_FROM_S on."""
    flown: NDArray[np.bool_]
    """(N,) the vehicles that stayed in the graph: the spreads are theirs."""
    after0: NDArray[np.bool_]
    """(T,) t >= 0."""

    @classmethod
    def of(cls, log: FlightLog) -> Rows:
        coord = np.any(log.phase == "coordinated", axis=1)
        out_of_graph = np.isin(log.phase, ("lost", "held"))
        return cls(
            coord,
            np.all((log.phase == "hold") | out_of_graph, axis=1) & ~coord,
            (log.phase == "coordinated") & (log.t >= SETTLED_FROM_S)[:, None],
            ~np.any(out_of_graph, axis=0),
            log.t >= 0.0,
        )


@dataclass(frozen=True)
class Track:
    """The figures of one set of positions along the paths: the estimate the law flew on, or
    the truth."""

    arrivals: Array
    arrival_spread: float
    progress_spread_max: float
    passage_spread: float
    closest: tuple[float, int, int]
    """The closest approach in the coordinated phase: (m, its step, its pair of triu)."""
    max_ex_settled: Array
    rms_ex: Array
    dist_end: Array
    """(T, N) each vehicle's distance from its path's end."""


def track_figures(
    log: FlightLog, paths: PathSet, pos: Array, ex_all: Array, rows: Rows, radius: float
) -> Track:
    t, flown, coord = log.t, rows.flown, rows.coord
    dist_end = np.linalg.norm(pos - paths.end_points()[None], axis=2)
    arrivals = first_within(
        t, once_away(np.where(rows.after0[:, None], dist_end, 0.0), radius), radius
    )
    arr = arrivals[flown]
    arrival_spread = float(spread(arr)) if np.all(np.isfinite(arr)) else math.nan
    max_ex = np.where(rows.settled, ex_all, -np.inf).max(axis=0, initial=-np.inf)
    n = len(log.names)
    if not coord.any():
        nan = np.full(n, np.nan)
        return Track(
            arrivals, arrival_spread, math.nan, math.nan, (math.nan, -1, -1), max_ex, nan, dist_end
        )
    progress = progress_along(paths, pos[coord])[:, flown]
    # none stayed in the graph (an agent whose one vehicle was lost): no spread
    progress_spread_max = float(np.nanmax(spread(progress))) if flown.any() else math.nan
    settled = t[coord] >= SETTLED_FROM_S  # once the initial errors are absorbed, as for |e_x|
    passages = passage_times(
        progress[settled], t[coord][settled], np.array(PASSAGE_FRACTIONS) * paths.duration_s
    )
    # a point of the paths counts where every vehicle passed it (a vehicle that joined its path
    # beyond it did not)
    passed = np.all(np.isfinite(passages), axis=1)
    passage_spread = float(np.max(spread(passages[passed]))) if passed.any() else math.nan
    closest = closest_pair(pos[coord], np.triu_indices(n, 1))
    rms_ex = np.sqrt(np.nanmean(ex_all[coord] ** 2, axis=0))
    return Track(
        arrivals,
        arrival_spread,
        progress_spread_max,
        passage_spread,
        closest,
        max_ex,
        rms_ex,
        dist_end,
    )
