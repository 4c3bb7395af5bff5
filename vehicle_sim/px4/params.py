"""The parameters a vehicle-sim instance serves over the MAVLink parameter protocol.

Names follow PX4 where PX4 has them (MPC_THR_HOVER, COM_OF_LOSS_T, COM_OBL_ACT, COM_DISARM_LAND,
MIS_TAKEOFF_ALT, MPC_LAND_SPEED, and the SIH model's SIH_MASS, SIH_T_MAX); SIM_* are this
simulator's own. Model parameters (SIH_*) are read-only: a PARAM_SET on them is answered with
the unchanged value, which is how PX4 signals a refused set.
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicle_sim.model import QuadParams

__all__ = ["ParamSpec", "ParamTable"]

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    value: float
    type: int
    writable: bool
    minimum: float
    maximum: float
    doc: str


# fmt: off
_TABLE: tuple[tuple[str, float | None, int, bool, float, float, str], ...] = (
    # name, default (None: the model's), type, writable, minimum, maximum, doc
    ("MPC_THR_HOVER", None, REAL32, True, 0.05, 0.95,
     "normalized thrust that holds the weight"),
    ("COM_OF_LOSS_T", 1.0, REAL32, True, 0.1, 60.0,
     "offboard setpoint loss timeout, s"),
    ("COM_OBL_ACT", 1.0, INT32, True, 0, 1,
     "failsafe after offboard loss: 0 land, 1 hold (then land after SIM_OBL_LAND_T)"),
    ("SIM_OBL_LAND_T", 10.0, REAL32, True, 0.0, 600.0,
     "hold time after an offboard loss before landing, s"),
    ("COM_DISARM_LAND", 2.0, REAL32, True, -1.0, 20.0,
     "disarm this long after landing, s (< 0: never)"),
    ("COM_DISARM_PRFLT", 10.0, REAL32, True, -1.0, 60.0,
     "disarm this long after arming if not taken off, s (< 0: never)"),
    ("MIS_TAKEOFF_ALT", 2.5, REAL32, True, 0.5, 100.0,
     "AUTO.TAKEOFF altitude above home, m"),
    ("MPC_LAND_SPEED", 0.7, REAL32, True, 0.1, 3.0,
     "AUTO.LAND descent rate, m/s"),
    ("SIM_PREARM_T", 2.0, REAL32, True, 0.0, 60.0,
     "time after boot until the pre-arm checks pass (PX4: EKF2 aligning), s"),
    ("SIH_MASS", None, REAL32, False, 0.0, 1e3,
     "vehicle mass, kg"),
    ("SIH_T_MAX", None, REAL32, False, 0.0, 1e3,
     "thrust of one rotor at full command, N"),
)
# fmt: on


class ParamTable:
    """Ordered parameters with typed values; ``set`` clamps nothing and refuses out-of-range."""

    def __init__(self, model: QuadParams) -> None:
        from_model = {
            "MPC_THR_HOVER": model.mpc_thr_hover,
            "SIH_MASS": model.mass_kg,
            "SIH_T_MAX": model.motor_max_thrust_n,
        }
        specs = [
            ParamSpec(name, from_model[name] if value is None else value, kind, w, lo, hi, doc)
            for name, value, kind, w, lo, hi, doc in _TABLE
        ]
        self.specs = {s.name: s for s in specs}
        self.names = [s.name for s in specs]
        self.values = {s.name: float(s.value) for s in specs}

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def set(self, name: str, value: float) -> bool:
        """Set a writable parameter within its range; False (value unchanged) otherwise."""
        spec = self.specs.get(name)
        if spec is None or not spec.writable or not (spec.minimum <= value <= spec.maximum):
            return False
        self.values[name] = float(round(value)) if spec.type == INT32 else float(value)
        return True
