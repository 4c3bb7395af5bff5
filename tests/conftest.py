"""pytest configuration: keep hypothesis quick and deterministic on shared CI machines."""

from hypothesis import settings

pytest_plugins = ["tests.netns"]  # the two_hosts fixture (network namespaces)

settings.register_profile("ci", derandomize=True, deadline=None)
settings.load_profile("ci")


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: three workers for two usable cores (cgroup quota included), one for one.
    Most of the slow tests are either CPU-bound flights in virtual time or real-time flights
    of real processes that use about half a core for their 25 s; a third worker fills the
    cores the real-time flights leave idle (measured: the suite 447 s on two workers, 295 s
    on three, this 2-core VM). The real-time flights run at SCHED_FIFO where allowed
    (gcs.realtime) and so keep their time beside it. Inside a quota of one core there is no
    room to share: one worker."""
    from gcs.machine import usable_cores

    cores = usable_cores()
    return 1 if cores < 1.5 else int(cores * 1.5)
