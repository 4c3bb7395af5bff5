"""Reading the TOML files a user writes (missions, fleet files): typed getters that name the
file, the key path and the value in every error (:class:`gcs.mission.errors.MissionError`)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from gcs.mission.errors import MissionError
from gcs.mission.schema import Vec3

__all__ = ["Table", "read_toml"]


def read_toml(path: str | Path) -> dict[str, Any]:
    """The file's TOML as a dict; a missing, unreadable or broken file is a MissionError."""
    p = Path(path)
    file = str(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise MissionError(file, "", "no such file") from None
    except OSError as exc:
        raise MissionError(file, "", f"cannot be read: {exc.strerror}") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise MissionError(file, "", "is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(file, "", f"is not valid TOML: {exc}") from None


class Table:
    """A TOML table being read: typed getters that name the key path in every error."""

    def __init__(self, file: str, path: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise MissionError(file, path, "must be a table", data)
        self.file, self.path, self.data = file, path, data

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, problem: str, value: Any = ...) -> MissionError:
        return MissionError(self.file, self.key(name), problem, value)

    def check_keys(self, allowed: set[str]) -> None:
        for k in self.data:
            if k not in allowed:
                raise self.error(k, "unknown key; expected one of " + ", ".join(sorted(allowed)))

    def has(self, name: str) -> bool:
        return name in self.data

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        strict_min: bool = False,
    ) -> float:
        if name not in self.data:
            if default is None:
                raise self.error(name, "is required")
            return default
        v = self.data[name]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.error(name, "must be a number", v)
        v = float(v)
        if not math.isfinite(v):
            raise self.error(name, "must be finite", v)
        if minimum is not None and (v < minimum or (strict_min and v <= minimum)):
            raise self.error(name, f"must be {'>' if strict_min else '>='} {minimum:g}", v)
        if maximum is not None and v > maximum:
            raise self.error(name, f"must be <= {maximum:g}", v)
        return v

    def integer(self, name: str, default: int | None = None, *, minimum: int = 0) -> int:
        if name not in self.data:
            if default is None:
                raise self.error(name, "is required")
            return default
        v = self.data[name]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(name, "must be an integer", v)
        if v < minimum:
            raise self.error(name, f"must be >= {minimum}", v)
        return v

    def string(self, name: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        if name not in self.data:
            if default is None:
                raise self.error(name, "is required")
            return default
        v = self.data[name]
        if not isinstance(v, str) or not v:
            raise self.error(name, "must be a non-empty string", v)
        if choices and v not in choices:
            raise self.error(name, "must be one of " + ", ".join(repr(c) for c in choices), v)
        return v

    def boolean(self, name: str, default: bool) -> bool:
        v = self.data.get(name, default)
        if not isinstance(v, bool):
            raise self.error(name, "must be true or false", v)
        return v

    def vec3(self, name: str, value: Any = ..., key: str | None = None) -> Vec3:
        v = self.data.get(name) if value is ... else value
        k = key or name
        if not isinstance(v, list) or len(v) != 3:
            raise self.error(k, "must be a list of 3 numbers [x, y, z]", v)
        out = []
        for c in v:
            if isinstance(c, bool) or not isinstance(c, int | float) or not math.isfinite(c):
                raise self.error(k, "must be a list of 3 finite numbers [x, y, z]", v)
            out.append(float(c))
        return (out[0], out[1], out[2])

    def sub(self, name: str, required: bool = False) -> Table:
        if name not in self.data:
            if required:
                raise self.error(name, "is required")
            return Table(self.file, self.key(name), {})
        return Table(self.file, self.key(name), self.data[name])

    def array_of_tables(self, name: str) -> list[Table]:
        v = self.data.get(name, [])
        if not isinstance(v, list):
            raise self.error(name, "must be an array of tables ([[...]])", v)
        return [Table(self.file, f"{self.key(name)}[{i}]", t) for i, t in enumerate(v)]
