"""The vehicle's MAVLink side: the telemetry it sends (the codec, signing and PX4's modes are
gcs.mavlink's, shared with the ground service)."""
