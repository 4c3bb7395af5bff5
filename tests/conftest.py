"""pytest configuration: keep hypothesis quick and deterministic on shared CI machines."""

import fcntl
import os
import shutil
import tempfile

import pytest
from hypothesis import settings

from gcs.netutil import CLAIMS_ENV, release_port_blocks

pytest_plugins = ["tests.netns"]  # the two_hosts fixture (network namespaces)

settings.register_profile("ci", derandomize=True, deadline=None)
settings.load_profile("ci")


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: two workers a usable core (cgroup quota included), one for one core.
    Most of the slow tests are either CPU-bound flights in virtual time or real-time flights
    of real processes that use about half a core for their 25 s, and these run in two chains
    (tests.helpers.REALTIME, REALTIME_B), one worker each: the other two workers fill the
    cores that the chains leave idle. Measured on this 2-core VM: the suite 447 s on two
    workers, 295 s on three (2026-12-18); 360-380 s on three, 295 s on four (2026-12-25, one
    after the other), the chains then the longest path (REALTIME_B 286 s with its waits for
    the heavy fleets; with those last, REALTIME 274 s and REALTIME_B 199 s, in a 372 s run
    that was CPU-bound). The real-time flights run at SCHED_FIFO where allowed (gcs.realtime)
    and so keep their time beside the CPU-bound workers. Inside a quota of one core there is
    no room to share: one worker."""
    from gcs.machine import usable_cores

    cores = usable_cores()
    return 1 if cores < 1.5 else int(cores * 2)


HEAVY = "heavy_fleet"
"""Marks a real-time test that takes the machine alone (four agents and four simulators, about
a core at SCHED_FIFO): the light real-time tests (tests.helpers.REALTIME_B), which otherwise
run beside a REALTIME fleet, wait for it, and it for them."""


def pytest_configure(config):
    from tests.helpers import FLIGHTS_ENV, NO_FLIGHT

    config.addinivalue_line("markers", f"{HEAVY}: a real-time test that takes the machine alone")
    config.addinivalue_line("markers", f"{NO_FLIGHT.name}: real processes that fly nothing")
    if "PYTEST_XDIST_WORKER" not in os.environ:  # the run's first process: its workers inherit
        folder = tempfile.mkdtemp(prefix="tcpf-flights-")
        os.environ[FLIGHTS_ENV] = folder
        # the port blocks handed out to the run's tests, so that two never get one block
        os.environ[CLAIMS_ENV] = os.path.join(folder, "port-claims")
        config.add_cleanup(lambda: shutil.rmtree(folder, ignore_errors=True))
        _compile_the_tree()


def _compile_the_tree() -> None:
    """The project's modules compiled once for the run, beside their sources (as an import
    would, where PYTHONDONTWRITEBYTECODE does not forbid it): the suite starts about 140
    Python processes (gcs run, vehicle-sim, the CLI, sweep and Dask workers; counted in one
    run) from this tree, and each would otherwise compile every module it imports again,
    0.3 CPU-s a start (measured: 0.99-1.10 s to import gcs run's modules from the tree against
    0.70-0.72 s with their bytecode; the CI machine's environment sets PYTHONDONTWRITEBYTECODE).
    A tree that cannot be written is left as it is."""
    import compileall
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    for package in ("gcs", "vehicle_sim", "tests"):
        compileall.compile_dir(str(root / package), quiet=2)


def pytest_collection_modifyitems(config, items):
    """The heavy fleets last (their chain, REALTIME, takes them in this order): first in it,
    as the files' order put them, they held the light chain (REALTIME_B) waiting for their
    78 s from the run's start (2026-12-25); last, the light chain flies while the REALTIME
    chain flies its other fleets, and the heavy ones find the machine with less beside them.
    The processes that fly nothing (tests.helpers.NO_FLIGHT) go last too, rather than start
    together beside the first flights."""

    from tests.helpers import NO_FLIGHT

    def rank(item: pytest.Item) -> int:
        if item.get_closest_marker(HEAVY) is not None:
            return 2
        return 1 if item.get_closest_marker(NO_FLIGHT.name) is not None else 0

    items.sort(key=rank)  # stable: the files' order within a rank


@pytest.fixture(autouse=True)
def _port_blocks_let_go():
    """The free port blocks this test was handed (gcs.netutil's claims) let go at its end."""
    yield
    release_port_blocks()


@pytest.fixture(autouse=True)
def _heavy_fleet_alone(request, tmp_path_factory):
    """An exclusive lock for a heavy_fleet test, a shared one for a realtime-b test, on a file
    of this pytest run (every xdist worker's base folder has the run's folder as its parent)."""
    groups = [m.args[0] for m in request.node.iter_markers("xdist_group") if m.args]
    heavy = request.node.get_closest_marker(HEAVY) is not None
    if not heavy and "realtime-b" not in groups:
        yield
        return
    lock = tmp_path_factory.getbasetemp().parent / "realtime.lock"
    with open(lock, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX if heavy else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
