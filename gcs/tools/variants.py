"""``gcs variants MISSION``: the same mission under each coordination variant, side by side.

The paper's literal law, the clock baseline and the documented remedies (chain-rule reference,
bounds on gamma_dot, scale on alpha_bar, the a/b balance, consensus damping d, a low-pass on
alpha_bar, the delay scaling), the steady force estimates of the path-following law
(``gains.disturbance``), the on-time schedule and the keep-apart barrier off, each run by
``gcs sim`` with everything else in the file unchanged. Rows built on the paper's law have
neither the delay scaling nor the bound on gamma_ddot; the others have the defaults. The tables
of docs/results.md are this command's output.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any

from gcs.mission.schema import CoordinationConfig, GainsConfig, Mission, MissionSection
from gcs.sim.runner import run_sim
from gcs.summary import format_figure as fig
from gcs.summary import largest_over_vehicles

__all__ = ["VARIANTS", "run_variants", "format_table"]

_UNBOUNDED = {"gamma_dot_min": -10.0, "gamma_dot_max": 10.0}
_PAPER = {
    "reference": "literal",
    "a": 1.0,
    "b": 2.0,
    "d": 0.0,
    "alpha_scale": 1.0,
    "delay_ref_s": 0.0,
    "gamma_ddot_max": 1000.0,
}

_UNKEPT = {"keep_apart_m": 0.0}

VARIANTS: list[tuple[str, dict[str, Any]]] = [
    # coordination overrides; a "gains" entry holds overrides of the path-following gains, a
    # "mission" entry those of the [mission] table
    ("clock baseline (gamma = t)", {"mode": "clock"}),
    ("clock baseline, keep-apart barrier off", {"mode": "clock", "mission": _UNKEPT}),
    ("paper, literal law (a 1, b 2)", {**_PAPER, **_UNBOUNDED}),
    ("literal + gamma_dot in [0, 2]", dict(_PAPER)),
    ("chain rule, a 1, b 2", {**_PAPER, "reference": "chain_rule"}),
    (
        "chain rule, a 20, b 1, s 5",
        {**_PAPER, "reference": "chain_rule", "a": 20.0, "b": 1.0, "alpha_scale": 5.0},
    ),
    (
        "chain rule, a 20, b 2, s 3, d 0",
        {**_PAPER, "reference": "chain_rule", "a": 20.0, "alpha_scale": 3.0},
    ),
    (
        "chain rule, a 20, b 2, s 3, d 0, filter 0.3 s",
        {
            **_PAPER,
            "reference": "chain_rule",
            "a": 20.0,
            "alpha_scale": 3.0,
            "alpha_filter_s": 0.3,
        },
    ),
    ("chain rule, a 20, b 2, d 4, s 1", {"reference": "chain_rule", "alpha_scale": 1.0}),
    ("literal, a 20, b 2, d 4, s 3", {"reference": "literal"}),
    ("default without the delay scaling", {"delay_ref_s": 0.0}),
    ("default, no force estimate (eq 27 as printed)", {"gains": {"disturbance": "none"}}),
    ("default, integral of e_x for the force", {"gains": {"disturbance": "integral"}}),
    ("default, on-time schedule", {"schedule": "on_time"}),
    ("default, keep-apart barrier off", {"mission": _UNKEPT}),
    ("default: chain rule, a 20, b 2, d 4, s 3, delay scaling, observer", {}),
]

# every variant starts from the schema's defaults, not from what the file sets
_DEFAULTS = {
    k: getattr(CoordinationConfig(), k)
    for k in (
        "mode",
        "a",
        "b",
        "d",
        "alpha_scale",
        "reference",
        "alpha_filter_s",
        "gamma_dot_min",
        "gamma_dot_max",
        "delay_ref_s",
        "gamma_ddot_max",
        "schedule",
        "schedule_gain",
        "catch_up_max",
    )
}
_GAIN_DEFAULTS = {"disturbance": GainsConfig().disturbance}
_MISSION_DEFAULTS = {
    "keep_apart_m": MissionSection.keep_apart_m,
    "keep_apart_rate": MissionSection.keep_apart_rate,
}


def run_variants(m: Mission, out_root: Path | None = None) -> list[tuple[str, dict[str, Any]]]:
    """Fly ``m`` under every variant; returns (name, summary) pairs."""
    results = []
    root = out_root or Path(tempfile.mkdtemp(prefix="gcs-variants-"))
    for k, (name, overrides) in enumerate(VARIANTS):
        over = dict(overrides)
        gains = dataclasses.replace(m.gains, **{**_GAIN_DEFAULTS, **over.pop("gains", {})})
        section = dataclasses.replace(m.mission, **{**_MISSION_DEFAULTS, **over.pop("mission", {})})
        coord = dataclasses.replace(m.coordination, **{**_DEFAULTS, **over})
        mm = dataclasses.replace(m, mission=section, coordination=coord, gains=gains)
        s = run_sim(mm, root / f"v{k:02d}", mcap=out_root is not None)  # kept: with its mcap
        results.append((name, s.summary))
    return results


def format_table(results: list[tuple[str, dict[str, Any]]]) -> str:
    lines = [
        "| variant | status | progress spread max [s] | min separation [m] | "
        "arrival spread [s] | last arrival [s] | max e_x from 3 s [m] | "
        "final gamma spread [s] | max final error [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in results:
        err = largest_over_vehicles(s, "final_position_error_m")
        arrival = largest_over_vehicles(s, "arrival_time_s")
        e_x = largest_over_vehicles(s, "max_position_error_settled_m")
        lines.append(
            f"| {name} | {s['status']} | {fig(s['progress_spread_max_s'], '.3f')} | "
            f"{fig(s['min_separation_m'], '.3f')} | {fig(s['arrival_spread_s'], '.2f')} | "
            f"{fig(arrival, '.2f')} | {fig(e_x, '.3f')} | "
            f"{fig(s['gamma_spread_final'], '.1e')} | {fig(err, '.4f')} |"
        )
    return "\n".join(lines)
