"""The ``[vehicle]`` table of a vehicle-sim config file <-> :class:`QuadParams`, one definition.

``vehicle-sim --config`` reads it (checked, one line per mistake); ``gcs run`` writes it for
the simulators it starts from the same :class:`QuadParams` that ``gcs sim`` flies
(``gcs.vehicles.quad_params``), so the two cannot fly different vehicles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from vehicle_sim.model import AUTOPILOTS, ESTIMATORS, QuadParams

__all__ = ["ConfigError", "VEHICLE_KEYS", "params_from_table", "params_table", "number"]

MOTORS = 4


class ConfigError(ValueError):
    pass


@dataclass(frozen=True)
class _Key:
    field: str
    """The QuadParams field."""
    scale: float = 1.0
    """file value = field value * scale (max_thrust_n: four motors)."""
    minimum: float | None = None
    choices: tuple[str, ...] = ()


VEHICLE_KEYS = {
    "mass_kg": _Key("mass_kg", minimum=0.01),
    "max_thrust_n": _Key("motor_max_thrust_n", scale=MOTORS, minimum=0.01),
    "autopilot": _Key("autopilot", choices=AUTOPILOTS),
    "autopilot_tau_s": _Key("autopilot_tau_s", minimum=1e-3),
    "command_delay_s": _Key("command_delay_s", minimum=0.0),
    "drag_n_s_per_m": _Key("drag_n_s_per_m", minimum=0.0),
    "estimator": _Key("estimator", choices=ESTIMATORS),
}


def number(where: str, key: str, v: Any, lo: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{where}: {key}: must be a finite number (got {v!r})")
    if lo is not None and v < lo:
        raise ConfigError(f"{where}: {key}: must be >= {lo:g} (got {v!r})")
    return float(v)


def params_from_table(where: str, table: dict[str, Any], base: QuadParams) -> QuadParams:
    kw: dict[str, Any] = {}
    for k, v in table.items():
        spec = VEHICLE_KEYS.get(k)
        if spec is None:
            raise ConfigError(f"{where}: vehicle.{k}: unknown key")
        if spec.choices:
            if v not in spec.choices:
                raise ConfigError(
                    f"{where}: vehicle.{k}: must be one of {', '.join(spec.choices)} (got {v!r})"
                )
            kw[spec.field] = v
        else:
            kw[spec.field] = number(where, f"vehicle.{k}", v, spec.minimum) / spec.scale
    return replace(base, **kw)


def params_table(p: QuadParams) -> dict[str, Any]:
    """The [vehicle] table that reads back as ``p`` (the fields of VEHICLE_KEYS)."""
    out: dict[str, Any] = {}
    for k, spec in VEHICLE_KEYS.items():
        v = getattr(p, spec.field)
        out[k] = v if spec.choices else float(v) * spec.scale
    return out
