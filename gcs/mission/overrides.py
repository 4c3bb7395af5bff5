"""Key-path overrides of a mission file's values: ``network.seed``,
``vehicles[1].initial_position_m[0]``, ``disturbances[0].force_n[0]``,
``vehicle.autopilot_tau_s``.

Applied to the decoded TOML document before it is validated, so an overridden value is checked
exactly as one written in the file (``gcs sim --seed``/``--set``, ``gcs sweep --vary``). A path
that names no value of the file (an index past the end of a list, a value inside a number) is a
:class:`MissionError` naming the file and the key path; a missing table is created (an
override may set a key the file leaves at its default).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

from gcs.mission.errors import MissionError

__all__ = ["apply_overrides", "parse_key_path", "parse_value"]

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def parse_key_path(key: str) -> list[str | int]:
    """``a.b[2].c`` -> ["a", "b", 2, "c"]; ValueError if it is not of that form."""
    out: list[str | int] = []
    for part in key.split("."):
        m = _PART.match(part)
        if not m:
            raise ValueError(f"not a key path: {key!r}")
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def parse_value(text: str) -> Any:
    """A command-line value: an integer, a number, true/false, or else the text itself."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def apply_overrides(
    data: dict[str, Any], overrides: Mapping[str, Any], file: str
) -> dict[str, Any]:
    """A copy of ``data`` with each key path set to its value."""
    out = copy.deepcopy(data)
    for key, value in overrides.items():
        try:
            parts = parse_key_path(key)
        except ValueError as exc:
            raise MissionError(file, key, str(exc)) from None
        node: Any = out
        for k, (part, nxt) in enumerate(zip(parts, parts[1:] + [None], strict=True)):
            last = nxt is None
            where = _render(parts[: k + 1])
            if isinstance(part, int):
                if not isinstance(node, list) or part >= len(node):
                    raise MissionError(file, where, "names no value of the file (override)")
            elif not isinstance(node, dict):
                raise MissionError(file, where, "names no value of the file (override)")
            if last:
                node[part] = value
            elif isinstance(part, str) and part not in node:
                if isinstance(nxt, int):
                    raise MissionError(file, where, "names no value of the file (override)")
                node[part] = {}
            node = node[part]
    return out


def _render(parts: list[str | int]) -> str:
    text = ""
    for p in parts:
        text += f"[{p}]" if isinstance(p, int) else ("." if text else "") + p
    return text
