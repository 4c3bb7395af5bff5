"""The one error a bad mission file raises: it names the file, the key path and the value."""

from __future__ import annotations

from typing import Any


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class MissionError(ValueError):
    """``file: key.path: problem (got value)`` on one line."""

    def __init__(self, file: str, key: str, problem: str, value: Any = ...) -> None:
        self.file = file
        self.key = key
        self.problem = problem
        self.value = value
        got = "" if value is ... else f" (got {_short(value)})"
        where = f"{file}: {key}: " if key else f"{file}: "
        super().__init__(f"{where}{problem}{got}")
