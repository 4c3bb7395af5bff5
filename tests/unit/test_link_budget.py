"""The link budget (gcs.mavlink.budget, gcs.run.link_budget) from the dialect's frame sizes, and
vehicle-sim's PX4-like rate multiplier that keeps a serial link's streams within baud / 20."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.mavlink.budget import (
    fitting_rate_hz,
    frame_bytes,
    link_load,
    px4_datarate,
    vehicle_bytes_per_s,
)
from gcs.mavlink.codec import mavlink2
from gcs.mission.fleet_file import load_fleet
from gcs.run.link_budget import budget_rows, fleet_loads
from tests.helpers import CONFIGS, fleet_toml, mission, signed
from tests.unit.test_vehicle_sim_telemetry import host


def test_frames_are_the_payload_and_12_bytes_and_13_more_signed():
    odo = mavlink2.MAVLINK_MSG_ID_ODOMETRY
    assert frame_bytes(odo, False) == 12 + 233 and frame_bytes(odo, True) == 12 + 233 + 13
    assert frame_bytes(mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, False) == 12 + 39


def test_a_vehicle_at_100_hz_sends_25_kb_a_second_and_takes_5():
    down, up = vehicle_bytes_per_s(100.0, 100.0, False)
    # ODOMETRY 245 B x 100, HEARTBEAT 21 x 1, SYS_STATUS 55 x 5, EXTENDED_SYS_STATE 14 x 5,
    # HOME_POSITION 72 x 0.5; SET_ATTITUDE_TARGET 51 x 100 and HEARTBEAT 21 x 1
    assert down == pytest.approx(24500 + 21 + 275 + 70 + 36)
    assert up == pytest.approx(5100 + 21)


def test_what_fits_at_57600_115200_and_921600_baud():
    """Signed, one vehicle a radio: 921,600 carries 100 Hz; 115,200 refuses it (PX4 sends at
    most 5,760 B/s there) and carries 20 Hz with ODOMETRY at 20 Hz; 57,600 carries no rate of
    10 Hz or more."""
    for baud, fits_100, fitting in ((921_600, True, None), (115_200, False, 20.0)):
        load = link_load("s", ("A",), 100.0, (100.0,), True, baud / 10, px4_datarate(baud))
        assert load.fits is fits_100
        if not fits_100:
            assert fitting_rate_hz(1, True, baud / 10, px4_datarate(baud), None, 1.0) == fitting
    assert fitting_rate_hz(1, True, 5760.0, px4_datarate(57_600), None, 1.0) is None
    # a network link: no capacity, nothing to refuse
    assert link_load("udp", ("A", "B"), 100.0, (100.0, 100.0), False, None).fits


def test_the_fleet_files_links_are_budgeted_by_endpoint(tmp_path: Path):
    m_file = signed(CONFIGS / "square_swap.toml", tmp_path)
    fleet = tmp_path / "fleet.toml"
    radio = "serial:///dev/ttyUSB0?baud=57600"
    udp = "udpin://0.0.0.0:14550"
    fleet.write_text(
        fleet_toml([(n, radio if n in "AB" else udp, i + 1) for i, n in enumerate("ABCD")])
    )
    from gcs.mission import load_mission

    m = load_mission(m_file)
    loads = fleet_loads(m, load_fleet(fleet, m))
    assert [ld.vehicles for ld in loads] == [("A", "B"), ("C", "D")]
    assert loads[0].capacity_bytes_per_s == 5760.0 and not loads[0].fits
    assert loads[1].capacity_bytes_per_s is None and loads[1].fits
    rows = budget_rows(m, load_fleet(fleet, m))
    assert rows[0]["fitting_control_rate_hz"] is None
    assert rows[0]["in_bytes_per_s"] == pytest.approx(2 * vehicle_bytes_per_s(100, 100, True)[0])
    assert mission("square_swap").security.signing is False  # the shipped one is not signed


def test_vehicle_sim_slows_its_streams_to_px4s_data_rate_on_a_slow_link():
    """PX4's rate multiplier: beyond the data rate every stream but HEARTBEAT slows down by one
    factor, HEARTBEAT stays at 1 Hz; under it nothing changes."""
    h = host()
    inst = h.instances[0]
    inst.view = lambda: h.snapshot(inst)
    sent: dict[int, int] = {}

    def count(seconds: float) -> float:
        """Bytes a second over ``seconds`` of commander ticks."""
        sent.clear()
        total = 0
        t0 = h.t
        for k in range(int(seconds * 100)):
            due = inst.due_streams(t0 + k * 0.01)
            for data in inst.stream_frames(due)["api"] if due else []:
                msg_id = data[7] | data[8] << 8 | data[9] << 16
                sent[msg_id] = sent.get(msg_id, 0) + 1
                total += len(data)
        return total / seconds

    free = count(10.0)
    assert sent[mavlink2.MAVLINK_MSG_ID_ODOMETRY] == pytest.approx(300, abs=2)  # 30 Hz
    inst.limit_datarate(px4_datarate(19_200))  # 960 B/s: far less than the streams ask
    h.t += 10.0
    slowed = count(10.0)
    assert slowed <= 960 * 1.05 < free
    assert sent[mavlink2.MAVLINK_MSG_ID_HEARTBEAT] == pytest.approx(10, abs=1)
    assert 0 < sent[mavlink2.MAVLINK_MSG_ID_ODOMETRY] < 60


def test_gcs_run_refuses_four_vehicles_on_a_57600_radio_in_one_line_naming_the_agent(
    tmp_path: Path, capsys
):
    """Nothing of 10 Hz or more fits a 57,600-baud radio from the ground, even for one vehicle:
    refused before anything opens (the port named is never opened), exit 2, and the cure is
    the law onboard."""
    from gcs.cli import main

    m_file = signed(CONFIGS / "square_swap.toml", tmp_path)
    fleet = tmp_path / "fleet.toml"
    radio = "serial:///dev/ttyUSB9?baud=57600"
    fleet.write_text(fleet_toml([(n, radio, i + 1) for i, n in enumerate("ABCD")]))
    code = main(["run", str(m_file), "--fleet", str(fleet), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "vehicles[0].endpoint" in err[0] and "carries 5,760 B/s" in err[0]
    assert "does not fit even at 10 Hz: fly the law onboard (gcs agent" in err[0]
    assert not (tmp_path / "run").exists()
