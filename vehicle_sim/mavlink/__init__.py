"""The vehicle's MAVLink side: datagram parsing with error accounting, telemetry builders."""
