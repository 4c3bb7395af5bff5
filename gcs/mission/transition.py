"""Formation transitions: a mission that takes N vehicles from one set of positions to another
(``gcs generate transition``).

The method is CAPT (Turpin, Michael and Kumar, "CAPT: Concurrent assignment and planning of
trajectories for multiple robots", IJRR 33(1), 2014): each start is assigned the goal that
minimizes the sum of the squared distances travelled (the Hungarian method: a minimum-cost
perfect matching), and every vehicle flies a straight line to its goal on one shared timing
law. At equal gamma every vehicle is then at the same fraction of its line, and CAPT proves
that these synchronized lines never bring two vehicles closer than the smaller of the starts'
and the goals' own spacing divided by sqrt 2; TCPF's coordination is what keeps them
synchronized in flight. The closest approach at equal gamma is computed exactly (a quadratic
in the fraction for each pair), and positions that the lines cannot keep ``min_separation_m``
apart are refused with the pair and the spacing they would need.

Skybrush (the drone-show suite) plans its show transitions the same way in spirit: a
minimum-distance matching of the drones to the next formation's points and straight moves
in a common time, with the formation designer asked for spacing; docs/results.md compares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = [
    "TransitionSpec",
    "TransitionError",
    "assign",
    "closest_on_lines",
    "transition_mission",
    "SEPTIC_PEAK_SPEED",
]

SEPTIC_PEAK_SPEED = 35.0 / 16.0
"""The rest-to-rest septic timing law's peak speed over its mean (at gamma = t_f / 2)."""


class TransitionError(ValueError):
    pass


@dataclass(frozen=True)
class TransitionSpec:
    name: str = "transition"
    min_separation_m: float = 1.0
    duration_s: float | None = None
    """None: the shortest whole second at which no line's peak speed exceeds max_speed_mps."""
    max_speed_mps: float = 2.0
    neighbours: int = 4
    """Each vehicle is linked to this many nearest at the start (and the graph made connected)."""


def assign(cost: Array) -> NDArray[np.intp]:
    """The minimum-cost perfect matching of an (n, n) cost matrix: goal index per start (the
    Hungarian method with potentials, O(n^3))."""
    n = len(cost)
    u, v = np.zeros(n + 1), np.zeros(n + 1)
    match = np.zeros(n + 1, dtype=np.intp)  # match[j]: the row given column j (1-based; 0 none)
    way = np.zeros(n + 1, dtype=np.intp)
    for i in range(1, n + 1):
        match[0] = i
        j0 = 0
        minv = np.full(n + 1, math.inf)
        used = np.zeros(n + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = match[j0]
            cur = cost[i0 - 1] - u[i0] - v[1:]
            free = ~used[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], math.inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            u[match[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if match[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            match[j0] = match[j1]
            j0 = j1
    goal = np.empty(n, dtype=np.intp)
    goal[match[1:] - 1] = np.arange(n)
    return goal


def closest_on_lines(a: Array, b: Array) -> tuple[float, int, int, float]:
    """The closest approach of vehicles moving from a (n, 3) to b (n, 3) at one common fraction
    s in [0, 1] of their lines: (distance, i, j, s)."""
    n = len(a)
    i, j = np.triu_indices(n, 1)
    d0 = a[i] - a[j]
    dd = (b[i] - b[j]) - d0
    den = (dd * dd).sum(axis=1)
    s = np.clip(-(d0 * dd).sum(axis=1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    s = np.where(den > 0, s, 0.0)
    dist = np.linalg.norm(d0 + s[:, None] * dd, axis=1)
    k = int(np.argmin(dist))
    return float(dist[k]), int(i[k]), int(j[k]), float(s[k])


def _spacing(p: Array) -> float:
    d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.diag(np.full(len(p), math.inf))
    return float(d.min())


def _links(a: Array, k: int) -> list[tuple[int, int]]:
    """Each vehicle to its k nearest at the start, then the nearest pair between the graph's
    parts until it is connected."""
    n = len(a)
    d = np.linalg.norm(a[:, None] - a[None], axis=2) + np.diag(np.full(n, math.inf))
    links = {(min(i, j), max(i, j)) for i in range(n) for j in np.argsort(d[i])[: min(k, n - 1)]}
    part = list(range(n))

    def root(x: int) -> int:
        while part[x] != x:
            part[x] = part[part[x]]
            x = part[x]
        return x

    for i, j in links:
        part[root(i)] = root(j)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    for i, j in sorted(pairs, key=lambda pair: d[pair]):
        if root(i) != root(j):
            links.add((i, j))
            part[root(i)] = root(j)
    return sorted(links)


def _fmt(x: float) -> str:
    return f"{x:.4f}".rstrip("0").rstrip(".") if abs(x) >= 5e-5 else "0.0"


def _vec(p: Array) -> str:
    return "[" + ", ".join(_fmt(float(c)) for c in p) + "]"


def transition_mission(
    starts: Array, goals: Array, spec: TransitionSpec
) -> tuple[str, dict[str, float]]:
    """The mission file's text for the transition from ``starts`` to ``goals`` (n, 3) ENU m,
    and its figures (closest approach at equal gamma, the longest line, the duration)."""
    n = len(starts)
    if n < 2 or len(goals) != n:
        raise TransitionError(
            f"{n} start and {len(goals)} goal positions: give as many of each, at least 2"
        )
    if np.any(starts[:, 2] <= 0.0) or np.any(goals[:, 2] <= 0.0):
        raise TransitionError(
            "every position must be in the air (z > 0): the vehicles take off below their starts"
        )
    goal = assign(((starts[:, None] - goals[None]) ** 2).sum(axis=2))
    b = goals[goal]
    dist, i, j, s = closest_on_lines(starts, b)
    names = [f"V{k:0{max(2, len(str(n - 1)))}d}" for k in range(n)]
    if dist < spec.min_separation_m:
        need = math.sqrt(2.0) * spec.min_separation_m
        raise TransitionError(
            f"{names[i]} and {names[j]} would come within {dist:.2f} m of each other at "
            f"{100 * s:.0f} % of the way, below min_separation_m {spec.min_separation_m:g}: "
            f"space the starts and the goals at least {need:.2f} m apart (now "
            f"{_spacing(starts):.2f} m and {_spacing(goals):.2f} m)"
        )
    longest = float(np.linalg.norm(b - starts, axis=1).max())
    duration = spec.duration_s
    if duration is None:
        duration = max(4.0, math.ceil(SEPTIC_PEAK_SPEED * longest / spec.max_speed_mps))
    peak = SEPTIC_PEAK_SPEED * longest / duration
    if peak > spec.max_speed_mps:
        raise TransitionError(
            f"the longest line, {longest:.1f} m, needs {peak:.2f} m/s at its peak in "
            f"{duration:g} s, over max_speed_mps {spec.max_speed_mps:g}: a duration of at "
            f"least {SEPTIC_PEAK_SPEED * longest / spec.max_speed_mps:.1f} s"
        )
    links = _links(starts, spec.neighbours)
    figures = {
        "closest_approach_m": dist,
        "longest_line_m": longest,
        "duration_s": float(duration),
        "peak_speed_mps": peak,
    }
    return _mission_text(names, starts, b, links, spec, figures), figures


def _mission_text(
    names: list[str],
    starts: Array,
    b: Array,
    link_pairs: list[tuple[int, int]],
    spec: TransitionSpec,
    fig: dict[str, float],
) -> str:
    """The mission file: the lines from ``starts`` to ``b`` on one duration, the links."""
    n, dist, longest = len(names), fig["closest_approach_m"], fig["longest_line_m"]
    duration, peak = fig["duration_s"], fig["peak_speed_mps"]
    lines = [
        f"# generated by gcs generate transition (gcs.mission.transition): {n} vehicles, "
        f"each start assigned the goal of least squared distance (CAPT), straight lines",
        f"# closest approach at equal gamma {dist:.2f} m; longest line {longest:.2f} m, "
        f"peak speed {peak:.2f} m/s",
        "",
        "[mission]",
        f'name = "{spec.name}"',
        f"duration_s = {_fmt(duration)}",
        "control_rate_hz = 100",
        "arrival_radius_m = 0.15",
        "hold_s = 2.0",
        "heading_deg = 0.0",
        'end = "land"',
        f"min_separation_m = {_fmt(spec.min_separation_m)}",
        "",
        "[coordination]",
        'mode = "tcpf"',
        "gamma_rate_hz = 20",
        "",
    ]
    for k in range(n):
        ground = starts[k].copy()
        ground[2] = 0.0
        lines += [
            "[[vehicles]]",
            f'name = "{names[k]}"',
            f"initial_position_m = {_vec(ground)}",
            f'path = {{ kind = "line", from_m = {_vec(starts[k])}, to_m = {_vec(b[k])} }}',
            "",
        ]
    links = ", ".join(f'["{names[p]}", "{names[q]}"]' for p, q in link_pairs)
    lines += ["[network]", f"links = [{links}]", ""]
    return "\n".join(lines)


def read_positions(text: str, source: str) -> Array:
    """Positions from a TOML file's ``positions_m = [[x, y, z], ...]`` or a CSV file's rows
    x, y, z (a header row is skipped); ``source`` names the file in errors."""
    if source.endswith(".toml"):
        import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise TransitionError(f"{source}: {exc}") from None
        rows = data.get("positions_m")
        if not isinstance(rows, list):
            raise TransitionError(f"{source}: positions_m: is required, a list of [x, y, z]")
    else:
        rows = []
        for k, line in enumerate(text.splitlines(), 1):
            cells = [c.strip() for c in line.split(",")]
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                if rows:
                    raise TransitionError(
                        f"{source}: line {k}: not three numbers: {line!r}"
                    ) from None
    try:
        p = np.array(rows, dtype=float)
    except (TypeError, ValueError):
        raise TransitionError(f"{source}: positions_m: each position must be [x, y, z]") from None
    if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
        raise TransitionError(f"{source}: positions_m: each position must be three finite numbers")
    return p


def formation(kind: str, count: int, spacing_m: float, altitude_m: float) -> Array:
    """A grid (rows of ceil(sqrt n)) or a circle of ``count`` points ``spacing_m`` apart."""
    if kind == "grid":
        cols = math.ceil(math.sqrt(count))
        k = np.arange(count)
        x, y = (k % cols) * spacing_m, (k // cols) * spacing_m
        x, y = x - x.mean(), y - y.mean()
    elif kind == "circle":
        r = spacing_m / (2.0 * math.sin(math.pi / count))
        th = 2.0 * math.pi * np.arange(count) / count
        x, y = r * np.cos(th), r * np.sin(th)
    else:
        raise TransitionError(f"formation {kind!r}: grid or circle")
    return np.column_stack([x, y, np.full(count, altitude_m)])
