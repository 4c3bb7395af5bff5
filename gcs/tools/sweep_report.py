"""What ``gcs sweep`` shows of its ``sweep.json``: the table of docs/results.md (per mode and
figure p50 / p95 / max) and the histograms of ``sweep.png``. No flying here (gcs.tools.sweep)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gcs.summary import format_figure

__all__ = ["format_table", "plot_sweep"]


def format_table(report: dict[str, Any]) -> str:
    """The table of docs/results.md: per mode and figure p50 / p95 / max."""
    lines = [
        "| schedule | runs completed | arrival spread [s] p50 / p95 / max | progress spread max "
        "[s] | min separation [m] p50 / p5 (min) | final gamma spread [s] |",
        "|---|---|---|---|---|---|",
    ]
    for mode, pc in report["percentiles"].items():
        runs = [r for r in report["runs"] if r["mode"] == mode]
        done = sum(1 for r in runs if r["status"] == "completed")
        seps = np.array([r["min_separation_m"] for r in runs if r["min_separation_m"] is not None])
        sep = (
            f"{np.percentile(seps, 50):.2f} / {np.percentile(seps, 5):.2f} ({seps.min():.2f})"
            if seps.size
            else "n/a"
        )

        def trio(k: str, fmt: str, pc: dict[str, Any] = pc) -> str:
            return " / ".join(format_figure(pc[k][q], fmt) for q in ("p50", "p95", "max"))

        lines.append(
            f"| {mode} | {done} of {len(runs)} | {trio('arrival_spread_s', '.2f')} | "
            f"{trio('progress_spread_max_s', '.2f')} | {sep} | "
            f"{trio('gamma_spread_final', '.1e')} |"
        )
    return "\n".join(lines)


def plot_sweep(report: dict[str, Any], path: Path) -> None:
    """Histograms of the figures, one colour per mode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ("arrival_spread_s", "progress_spread_max_s", "min_separation_m", "gamma_spread_final")
    fig, axes = plt.subplots(1, len(keys), figsize=(4.0 * len(keys), 3.2))
    for ax, k in zip(axes, keys, strict=True):
        every = [r[k] for r in report["runs"] if r[k] is not None]
        if not every:
            continue
        lo, hi = min(every), max(every)
        pad = max(hi - lo, abs(hi), 1e-9) * 0.05
        bins = np.linspace(lo - pad, hi + pad, 31)  # one set of bins for every mode
        for mode in report["percentiles"]:
            xs = [r[k] for r in report["runs"] if r["mode"] == mode and r[k] is not None]
            if xs:
                ax.hist(xs, bins=bins, alpha=0.6, label=mode)
        ax.set_xlabel(k)
        ax.set_ylabel("runs")
    axes[0].legend()
    fig.suptitle(f"{report['mission']}: {len(report['runs'])} runs")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
