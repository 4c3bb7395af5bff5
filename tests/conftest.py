"""pytest configuration: keep hypothesis quick and deterministic on shared CI machines."""

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None)
settings.load_profile("ci")
