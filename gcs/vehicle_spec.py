"""One definition of each vehicle fact that the two sides share: the table a mission's
``[vehicle]`` keys, vehicle-sim's config file and command line, and the vehicle model's
parameters (:class:`vehicle_sim.model.QuadParams`) are all derived from.

Each :class:`Fact` is a key (the mission's and the config file's; ``--mass-kg`` on
vehicle-sim's command line), its unit, its default, its bounds or choices and what it means;
and which field of the model it sets, and how (``max_thrust_n`` is four motors'
``motor_max_thrust_n``). The defaults are PX4 SIH's quadx, flown by PX4's rate controller and
reporting EKF2's estimate: where the mission says nothing, the vehicle is PX4-like. This module
is at the bottom: it imports nothing of gcs or vehicle_sim, and both import it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, get_args

__all__ = [
    "model_params",
    "Autopilot",
    "Estimator",
    "AUTOPILOTS",
    "DEFAULT_AUTOPILOT",
    "DEFAULT_ESTIMATOR",
    "ESTIMATORS",
    "FACT",
    "FACTS",
    "GRAVITY",
    "MOTORS",
    "Fact",
]

GRAVITY = 9.80665
"""m/s^2, as PX4's CONSTANTS_ONE_G."""
MOTORS = 4
Autopilot = Literal["ideal", "first_order", "rate_loop"]
AUTOPILOTS: tuple[str, ...] = get_args(Autopilot)
"""Inner-loop models of vehicle-sim: the commanded rates and thrust at once (the paper's
assumption), a first-order lag, or PX4 v1.16's multicopter rate controller on SIH's rotors."""
Estimator = Literal["truth", "ekf2"]
ESTIMATORS: tuple[str, ...] = get_args(Estimator)
"""What a simulated vehicle reports as its state: the truth, or errors like PX4 EKF2's on SIH."""
DEFAULT_AUTOPILOT: Autopilot = "rate_loop"
DEFAULT_ESTIMATOR: Estimator = "ekf2"


@dataclass(frozen=True)
class Fact:
    key: str
    unit: str
    default: float | str
    doc: str
    minimum: float | None = None
    strict_min: bool = False
    """The minimum itself is not allowed (``> minimum``)."""
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    model_field: str = ""
    """The QuadParams field it sets ("": the key)."""
    per_model: float = 1.0
    """key value = model field value * per_model (max_thrust_n: four motors)."""

    @property
    def field(self) -> str:
        return self.model_field or self.key

    @property
    def flag(self) -> str:
        """vehicle-sim's command-line option."""
        return "--" + self.key.replace("_", "-")

    def model_value(self, value: float | str) -> float | str:
        """The model field's value for the key's ``value``."""
        return value if self.choices else float(value) / self.per_model

    def key_value(self, model_value: float | str) -> float | str:
        """The key's value for the model field's."""
        return model_value if self.choices else float(model_value) * self.per_model

    def problem(self, value: object) -> str | None:
        """What is wrong with ``value`` for this key, as the end of a one-line error ("must be
        > 0 (got -1)"); None if nothing."""
        if self.choices:
            if value not in self.choices:
                return f"must be one of {', '.join(self.choices)} (got {value!r})"
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"must be a number (got {value!r})"
        if not math.isfinite(value):
            return f"must be finite (got {value!r})"
        if self.minimum is not None:
            if self.strict_min and value <= self.minimum:
                return f"must be > {self.minimum:g} (got {value!r})"
            if value < self.minimum:
                return f"must be >= {self.minimum:g} (got {value!r})"
        if self.maximum is not None and value > self.maximum:
            return f"must be <= {self.maximum:g} (got {value!r})"
        return None


FACTS: tuple[Fact, ...] = (
    Fact("mass_kg", "kg", 1.0, "vehicle mass (PX4 SIH quadx: SIH_MASS)", 0.0, True, 1000.0),
    Fact(
        "max_thrust_n",
        "N",
        20.0,
        "total thrust at full command (4 x SIH_T_MAX 5 N)",
        0.0,
        True,
        1e5,
        model_field="motor_max_thrust_n",
        per_model=MOTORS,
    ),
    Fact(
        "autopilot",
        "",
        DEFAULT_AUTOPILOT,
        "inner-loop model of the simulated vehicle: " + ", ".join(AUTOPILOTS),
        choices=AUTOPILOTS,
    ),
    Fact(
        "autopilot_tau_s",
        "s",
        0.05,
        "first_order: time constant of rates and thrust",
        0.0,
        True,
        2.0,
    ),
    Fact(
        "command_delay_s",
        "s",
        0.0,
        "pure delay of every command before the inner loop",
        0.0,
        False,
        2.0,
    ),
    Fact(
        "drag_n_s_per_m",
        "N s/m",
        1.0,
        "linear drag per m/s of velocity (SIH_KDV): the vehicles feel it, the law feeds it forward",
        0.0,
        False,
        100.0,
    ),
    Fact(
        "estimator",
        "",
        DEFAULT_ESTIMATOR,
        "the state the vehicle reports: the truth, or errors like PX4 EKF2's on SIH",
        choices=ESTIMATORS,
    ),
)
FACT: dict[str, Fact] = {f.key: f for f in FACTS}


def model_params(values: Mapping[str, float | str]) -> dict[str, Any]:
    """QuadParams keyword arguments for the keys' ``values`` (those given)."""
    return {FACT[k].field: FACT[k].model_value(v) for k, v in values.items()}
