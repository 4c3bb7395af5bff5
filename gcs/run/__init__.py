"""``gcs run``: the ground service over MAVLink (vehicles) and zenoh (gamma between agents)."""
