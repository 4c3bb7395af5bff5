"""Pure vehicle model (numpy only, batched over vehicles), in local NED and body FRD as PX4 uses.

``QuadParams`` holds one vehicle's constants (PX4 SIH quadx defaults); ``QuadrotorFleet`` steps
N rigid bodies with their autopilot inner loops, motors, ground contact and disturbances.
"""

from vehicle_sim.model.disturbances import DisturbanceWindow
from vehicle_sim.model.params import AUTOPILOTS, BOOT_YAW_NED_RAD, ESTIMATORS, QuadParams
from vehicle_sim.model.quadrotor import QuadrotorFleet
from vehicle_sim.model.tracking import TrackingBounds

__all__ = [
    "AUTOPILOTS",
    "BOOT_YAW_NED_RAD",
    "ESTIMATORS",
    "DisturbanceWindow",
    "QuadParams",
    "QuadrotorFleet",
    "TrackingBounds",
]
