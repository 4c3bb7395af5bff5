"""Mission vehicles -> the simulator's model parameters and disturbances (NED), via gcs.frames.

Used by ``gcs sim`` (in process) and by ``gcs run`` when it starts ``vehicle-sim`` processes,
so that both fly the same vehicle model with the same disturbances.
"""

from __future__ import annotations

import numpy as np

from gcs.frames import enu_to_ned
from gcs.mission.schema import Mission
from gcs.vehicle_spec import FACTS, model_params
from vehicle_sim.model import DisturbanceWindow, QuadParams

__all__ = ["quad_params", "disturbance_windows", "estimator_seed"]


def estimator_seed(m: Mission, instance: int) -> int:
    """Seed of a vehicle's estimator errors: the same in gcs sim and in the vehicle-sim that
    gcs run starts for it (instance k of a process hosting several gets seed + k)."""
    return m.network.seed * 1000 + instance


def quad_params(m: Mission) -> list[QuadParams]:
    """One :class:`QuadParams` per mission vehicle: PX4 SIH quadx with the mission's
    [vehicle] keys (gcs.vehicle_spec says which field each sets)."""
    return [
        QuadParams(**model_params({f.key: getattr(v.params, f.key) for f in FACTS}))
        for v in m.vehicles
    ]


def disturbance_windows(m: Mission, only: str | None = None) -> list[DisturbanceWindow]:
    """Disturbances in mission time with forces in NED newtons, rows by mission order.

    With ``only`` set to a vehicle name, its windows with row 0 (for a single-vehicle sim).
    """
    index = {v.name: k for k, v in enumerate(m.vehicles)}
    out = []
    for d in m.disturbances:
        if only is not None and d.vehicle != only:
            continue
        row = 0 if only is not None else index[d.vehicle]
        force = tuple(float(c) for c in enu_to_ned(np.array(d.force_n)))
        out.append(DisturbanceWindow(row, d.kind, d.start_s, d.end_s, force))  # type: ignore[arg-type]
    return out
