"""gcs sim's exports (gcs.sim.exports): log.csv and flight.mcap written by a child process, the
same bytes as written in the flight's own process, complete up to a crash of the flight, and a
failure of the child reported as such."""

from __future__ import annotations

import pytest

from gcs.fleet.plan import build_plan
from gcs.flightlog import FlightLogWriter, read_log
from gcs.mission import load_mission
from gcs.sim import lockstep, runner
from gcs.sim.exports import ExportError, Exports
from gcs.viewer.recorder import MCAP_NAME, FoxgloveRecorder
from tests.helpers import CONFIGS

MISSION = CONFIGS / "square_swap_dropouts.toml"


@pytest.fixture(scope="module")
def steps():
    """The first 1.5 s of the dropout mission, step by step."""
    m = load_mission(MISSION)
    got = []
    limit = lockstep.time_limit
    try:
        lockstep.time_limit = lambda plan: -plan.pre_s + 1.5  # type: ignore[assignment]
        lockstep.fly([m], on_step=lambda k, frame: got.append((k, frame)))
    finally:
        lockstep.time_limit = limit  # type: ignore[assignment]
    return m, got


def test_the_child_writes_the_bytes_the_flights_process_would(tmp_path, steps):
    m, got = steps
    (tmp_path / "child").mkdir()
    with Exports(tmp_path / "child", m, mcap=True) as exports:
        for k, frame in got:
            exports.write(k, frame)
    here = tmp_path / "here"
    here.mkdir()
    names = [v.name for v in m.vehicles]
    log = FlightLogWriter(here / "log.csv", names)
    rec_ = FoxgloveRecorder(names, build_plan(m).paths, mcap_path=here / MCAP_NAME)
    for k, frame in got:
        log.write(frame)
        rec_.write(frame, round(k * 0.01 * 1e9))
    log.close()
    rec_.close()
    for name in ("log.csv", MCAP_NAME):
        assert (tmp_path / "child" / name).read_bytes() == (here / name).read_bytes()


def test_a_crash_of_the_flight_leaves_every_step_it_logged(tmp_path, steps, monkeypatch):
    m, got = steps

    def fly(missions, *, physics_hz, on_step):  # the flight fails after 40 steps
        for k, frame in got[:40]:
            on_step(k, frame)
        raise RuntimeError("the flight broke")

    monkeypatch.setattr(runner, "fly", fly)
    with pytest.raises(RuntimeError, match="the flight broke"):
        runner.run_sim(m, tmp_path, mcap=False)
    log = read_log(tmp_path / "log.csv")
    assert len(log.t) == 40 and log.t[-1] == got[39][1].t


def test_a_failure_of_the_child_is_an_export_error(tmp_path, steps):
    m, got = steps
    (tmp_path / "log.csv").mkdir()  # the child cannot open its file
    exports = Exports(tmp_path, m, mcap=False)
    with pytest.raises(ExportError, match="IsADirectoryError"):
        for k, frame in got:
            exports.write(k, frame)
        exports.close()


def test_gcs_sim_says_in_one_line_that_its_files_could_not_be_written(tmp_path, capsys):
    from gcs.cli import main

    (tmp_path / "log.csv").mkdir()
    assert main(["sim", str(MISSION), "--out", str(tmp_path), "--no-mcap"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "log.csv" in err[0] and "IsADirectoryError" in err[0]
