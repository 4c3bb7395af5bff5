"""A Foxglove layout for a mission's flight.mcap and live view: ``gcs layout MISSION``.

Left, the 3D panel in the mission's world frame (Fig. 3: the desired paths, the vehicles,
x_d(gamma) and the links up); right, tabs of plots, one series per vehicle in its ``gcs plot``
colour: Fig. 4 (gamma_dot), Fig. 5 (gamma), Fig. 6 (||e_x||, ||e_v||, ||e_R|| of the first
vehicle, UAV_A in the paper), every vehicle's ||e_x||, thrust and the neighbours it uses.

The file is the JSON that Foxglove's "Export layout" writes and "Import from file" reads
(panels by id in ``configById``, their arrangement as a tree of splits in ``layout``, a tab
panel holding a tree per tab), which Lichtblick reads too. Plots run against the messages'
log time: in gcs sim the time since the take-off, in gcs run wall time (each message's ``t``
field is mission time).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from gcs.viewer.messages import WORLD_FRAME, colour_hex
from gcs.viewer.series import vehicle_topic

__all__ = ["build_layout", "layout_json", "panel_ids", "plot_paths"]

Tree = str | dict[str, Any]
"""A panel id, or a split: {"first", "second", "direction", "splitPercentage"}."""


class _Builder:
    def __init__(self) -> None:
        self.config: dict[str, dict[str, Any]] = {}

    def add(self, kind: str, config: dict[str, Any]) -> str:
        pid = f"{kind}!tcpf{len(self.config)}"
        self.config[pid] = config
        return pid

    def plot(self, title: str, series: list[tuple[str, str, str]]) -> str:
        """A plot of (path, label, colour) series against log time."""
        return self.add(
            "Plot",
            {
                "foxglovePanelTitle": title,
                "paths": [
                    {
                        "value": path,
                        "enabled": True,
                        "timestampMethod": "receiveTime",
                        "label": label,
                        "color": col,
                    }
                    for path, label, col in series
                ],
                "xAxisVal": "timestamp",
                "showLegend": True,
                "legendDisplay": "floating",
                "showXAxisLabels": True,
                "showYAxisLabels": True,
                "isSynced": True,
            },
        )


def _split(items: Sequence[Tree], direction: str) -> Tree:
    """Items side by side (row) or one above the other (column), in equal parts."""
    if len(items) == 1:
        return items[0]
    return {
        "first": items[0],
        "second": _split(items[1:], direction),
        "direction": direction,
        "splitPercentage": 100.0 / len(items),
    }


def _scene(b: _Builder) -> str:
    """The 3D panel of Fig. 3, following the world frame."""
    return b.add(
        "3D",
        {
            "foxglovePanelTitle": "Fig. 3: paths, vehicles, x_d(gamma), links",
            "followTf": WORLD_FRAME,
            "followMode": "follow-pose",
            "cameraState": {
                "distance": 18.0,
                "perspective": True,
                "phi": 55.0,
                "thetaOffset": 30.0,
                "targetOffset": [0.0, 0.0, 0.0],
                "fovy": 45.0,
                "near": 0.1,
                "far": 5000.0,
            },
            "scene": {"transforms": {"showLabel": False, "axisScale": 0.4}},
            "topics": {t: {"visible": True} for t in ("/mission", "/references", "/links")},
            "layers": {
                "grid": {
                    "visible": True,
                    "layerId": "foxglove.Grid",
                    "frameId": WORLD_FRAME,
                    "size": 20,
                    "divisions": 20,
                    "position": [0.0, 0.0, 0.0],
                    "rotation": [0.0, 0.0, 0.0],
                }
            },
        },
    )


def _tabs(b: _Builder, names: Sequence[str]) -> str:
    """The plots of Figs. 4-6 and of the commands and links, in three tabs."""

    def each(field: str) -> list[tuple[str, str, str]]:
        return [(f"{vehicle_topic(n)}.{field}", n, colour_hex(k)) for k, n in enumerate(names)]

    first = vehicle_topic(names[0])
    tabs = [
        (
            "coordination",
            [
                b.plot("Fig. 4: gamma_dot", each("gamma_dot")),
                b.plot("Fig. 5: gamma, s", each("gamma")),
            ],
        ),
        (
            "path following",
            [
                b.plot(
                    f"Fig. 6: path-following errors of {names[0]}",
                    [
                        (f"{first}.e_x", "||e_x||, m", colour_hex(0)),
                        (f"{first}.e_v", "||e_v||, m/s", colour_hex(1)),
                        (f"{first}.e_r", "||e_R||", colour_hex(2)),
                    ],
                ),
                b.plot("||e_x|| of every vehicle, m", each("e_x")),
            ],
        ),
        (
            "commands and links",
            [
                b.plot("thrust of eq 27, N", each("f_n")),
                b.plot("neighbours used in eq 29", each("neighbours_count")),
            ],
        ),
    ]
    return b.add(
        "Tab",
        {
            "activeTabIdx": 0,
            "tabs": [{"title": t, "layout": _split(ids, "column")} for t, ids in tabs],
        },
    )


def build_layout(names: Sequence[str]) -> dict[str, Any]:
    """The layout for a fleet of these vehicles (their topics are /vehicles/<name>): the 3D
    scene beside the tabs of plots."""
    b = _Builder()
    scene = _scene(b)
    tab = _tabs(b, names)
    return {
        "configById": b.config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {"first": scene, "second": tab, "direction": "row", "splitPercentage": 60.0},
    }


def panel_ids(tree: Tree) -> list[str]:
    """The panels a split tree shows, in order."""
    if isinstance(tree, str):
        return [tree]
    return panel_ids(tree["first"]) + panel_ids(tree["second"])


def plot_paths(layout: dict[str, Any]) -> list[str]:
    """Every series of every plot: "/topic.field"."""
    return [
        p["value"]
        for pid, cfg in layout["configById"].items()
        if pid.startswith("Plot!")
        for p in cfg["paths"]
    ]


def layout_json(names: Sequence[str]) -> str:
    """The layout as the JSON file Foxglove imports (indented, with a final newline)."""
    return json.dumps(build_layout(names), indent=2) + "\n"
