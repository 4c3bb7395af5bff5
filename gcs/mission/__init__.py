"""Mission files: TOML parsed once into frozen, typed dataclasses (``load_mission``)."""

from gcs.mission.errors import MissionError
from gcs.mission.parse import load_mission, parse_mission
from gcs.mission.schema import (
    CoordinationConfig,
    DisturbanceConfig,
    DropoutConfig,
    GainsConfig,
    Mission,
    MissionSection,
    NetworkConfig,
    PathConfig,
    VehicleConfig,
    VehicleParamsConfig,
)

__all__ = [
    "CoordinationConfig",
    "DisturbanceConfig",
    "DropoutConfig",
    "GainsConfig",
    "Mission",
    "MissionError",
    "MissionSection",
    "NetworkConfig",
    "PathConfig",
    "VehicleConfig",
    "VehicleParamsConfig",
    "load_mission",
    "parse_mission",
]
