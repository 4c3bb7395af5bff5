"""A PX4-like simulated quadrotor: a pure model (``vehicle_sim.model``) and, around it, the
MAVLink endpoint. This package never imports ``gcs``."""
