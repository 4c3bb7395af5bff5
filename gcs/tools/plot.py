"""``gcs plot DIR``: PNG figures from a run's ``log.csv`` (matplotlib, non-interactive).

The counterparts of the paper's figures: Fig. 3 (paths flown against the desired ones, 3D),
Fig. 4 (gamma_dot), Fig. 5 (gamma, and its spread), Fig. 6 (|e_x|, |e_v|, |e_R|), plus the link
schedule over time and the pairwise separation.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gcs.flightlog import FlightLog, read_log  # noqa: E402

__all__ = ["plot_run"]


def _coordinated_span(log: FlightLog) -> tuple[float, float]:
    rows = np.any(log.phase == "coordinated", axis=1)
    if not rows.any():
        return float(log.t[0]), float(log.t[-1])
    k = np.flatnonzero(rows)
    return float(log.t[k[0]]), float(log.t[k[-1]])


def _shade(ax: plt.Axes, span: tuple[float, float]) -> None:
    ax.axvspan(span[0], span[1], color="0.93", zorder=0, label="_coordinated")


class _Run:
    """What every figure of one run draws from."""

    def __init__(self, log: FlightLog) -> None:
        self.log = log
        self.names = log.names
        self.t = log.t
        self.span = _coordinated_span(log)
        self.pos, self.xd = log.vec("pos"), log.vec("xd")
        self.colors = [f"C{k % 10}" for k in range(len(self.names))]
        self.pairs = list(combinations(range(len(self.names)), 2))


def _paths_3d(r: _Run) -> plt.Figure:
    """Fig. 3: paths flown vs desired."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    coord = (r.t >= r.span[0]) & (r.t <= r.span[1])
    for i, n in enumerate(r.names):
        ax.plot(*r.xd[coord, i].T, "--", color=r.colors[i], lw=1, label=f"{n} desired")
        ax.plot(*r.pos[:, i].T, "-", color=r.colors[i], lw=1.5, label=f"{n} flown")
        ax.scatter(*r.pos[0, i], color=r.colors[i], marker="o", s=15)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    ax.set_title("Paths flown (solid) and desired x_d(gamma) (dashed)")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    return fig


def _gamma_dot(r: _Run) -> plt.Figure:
    """Fig. 4: gamma_dot."""
    fig, ax = plt.subplots(figsize=(8, 4))
    _shade(ax, r.span)
    for i, n in enumerate(r.names):
        ax.plot(r.t, r.log.num["gamma_dot"][:, i], color=r.colors[i], label=n)
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel("mission time t [s]")
    ax.set_ylabel("gamma_dot [-]")
    ax.set_title("Rate of the virtual time (eq 29); shaded: coordinated phase")
    ax.legend()
    return fig


def _gamma(r: _Run) -> plt.Figure:
    """Fig. 5: gamma and its spread."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    g = r.log.num["gamma"]
    for i, n in enumerate(r.names):
        a1.plot(r.t, g[:, i], color=r.colors[i], label=n)
    a1.set_ylabel("gamma [s]")
    a1.set_title("Virtual times gamma_i and their spread max - min")
    a1.legend()
    _shade(a1, r.span)
    spread = np.nanmax(g, axis=1) - np.nanmin(g, axis=1)
    a2.semilogy(r.t, np.maximum(spread, 1e-9), color="k")
    a2.set_ylabel("gamma spread [s]")
    a2.set_xlabel("mission time t [s]")
    _shade(a2, r.span)
    return fig


def _pf_errors(r: _Run) -> plt.Figure:
    """Fig. 6: the path-following errors."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, key, label in zip(
        axes, ("ex", "ev", "eR"), ("|e_x| [m]", "|e_v| [m/s]", "|e_R| [-]"), strict=True
    ):
        norm = np.linalg.norm(r.log.vec(key), axis=2)
        for i, n in enumerate(r.names):
            ax.semilogy(r.t, np.maximum(norm[:, i], 1e-9), color=r.colors[i], label=n)
        ax.set_ylabel(label)
        _shade(ax, r.span)
    axes[0].set_title("Path-following errors (eqs 2, 3, 12)")
    axes[0].legend(ncol=len(r.names))
    axes[-1].set_xlabel("mission time t [s]")
    return fig


def _links(r: _Run) -> plt.Figure:
    """The link schedule, and the gamma heard and used."""
    log, names, t = r.log, r.names, r.t
    fig, ax = plt.subplots(figsize=(8, 1 + 0.35 * max(len(r.pairs), 1)))
    for row, (i, j) in enumerate(r.pairs):
        up = np.array([names[j] in log.links_up[k][i].split("+") for k in range(len(t))])
        used = np.array([names[j] in log.neighbours[k][i].split("+") for k in range(len(t))])
        ax.fill_between(
            t, row - 0.35, row + 0.35, where=up, color="C2", alpha=0.35, step="post", lw=0
        )
        ax.fill_between(t, row - 0.12, row + 0.12, where=used, color="C0", step="post", lw=0)
    ax.set_yticks(range(len(r.pairs)))
    ax.set_yticklabels([f"{names[i]}-{names[j]}" for i, j in r.pairs])
    ax.set_xlabel("mission time t [s]")
    ax.set_title(
        "Links: up (green band: scheduled, and in range with a range radio), "
        "gamma heard and used by the first (blue)",
        fontsize=9,
    )
    return fig


def _separation(r: _Run) -> plt.Figure:
    """The distance between every pair of vehicles, and where the barrier braked."""
    t, names = r.t, r.names
    fig, ax = plt.subplots(figsize=(8, 4))
    _shade(ax, r.span)
    for i, j in r.pairs:
        d = np.linalg.norm(r.pos[:, i] - r.pos[:, j], axis=1)
        ax.plot(t, d, label=f"{names[i]}-{names[j]}")
    kept = r.log.num.get("kept_apart")
    braking = np.zeros(len(t), dtype=bool) if kept is None else np.nan_to_num(kept).max(axis=1) > 0
    if braking.any():
        ax.fill_between(
            t, 0, 1, where=braking, transform=ax.get_xaxis_transform(), color="C3", alpha=0.15,
            step="post", lw=0, label="keep-apart barrier braking",
        )  # fmt: skip
    ax.set_xlabel("mission time t [s]")
    ax.set_ylabel("separation [m]")
    ax.set_title("Distance between every pair of vehicles")
    ax.legend(fontsize=7, ncol=3)
    return fig


FIGURES = (
    ("fig3_paths_3d.png", _paths_3d),
    ("fig4_gamma_dot.png", _gamma_dot),
    ("fig5_gamma.png", _gamma),
    ("fig6_pf_errors.png", _pf_errors),
    ("links.png", _links),
    ("separation.png", _separation),
)
"""Each file and the figure drawn into it."""


def plot_run(run_dir: Path) -> list[Path]:
    """Write the figures next to the log; returns their paths."""
    run = _Run(read_log(run_dir / "log.csv"))
    out: list[Path] = []
    for name, draw in FIGURES:
        fig = draw(run)
        p = run_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)
    return out
