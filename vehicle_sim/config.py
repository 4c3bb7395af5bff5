"""The ``[vehicle]`` table of vehicle-sim's config file (gcs.vehicle_file) <-> :class:`QuadParams`.

The keys, their bounds and which model field each sets are gcs.vehicle_spec's; ``gcs run``
writes the table for the simulators it starts from the mission's keys that ``gcs sim`` flies
(``gcs.vehicles.quad_params``), so the two cannot fly different vehicles.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from gcs.vehicle_file import VehicleFileError, vehicle_table
from gcs.vehicle_spec import FACTS, model_params
from vehicle_sim.model import QuadParams

__all__ = ["ConfigError", "params_from_table", "params_table"]


ConfigError = VehicleFileError
"""A mistake in vehicle-sim's flags or config file: one line, exit code 2."""


def params_from_table(where: str, table: dict[str, Any], base: QuadParams) -> QuadParams:
    """The [vehicle] table over ``base``: the keys of gcs.vehicle_spec, each checked there."""
    return replace(base, **model_params(vehicle_table(where, table)))


def params_table(p: QuadParams) -> dict[str, Any]:
    """The [vehicle] table that reads back as ``p`` (every key of gcs.vehicle_spec)."""
    return {f.key: f.key_value(getattr(p, f.field)) for f in FACTS}
