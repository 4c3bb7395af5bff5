"""The UDP port layout of gcs run: PX4's where it holds the fleet, a wide one for a larger fleet
of vehicle-sim started here, and given bases that clash refused in one line (exit 2)."""

from __future__ import annotations

from gcs.run.spawn import PX4_LAYOUT, WIDE_LAYOUT, Ports, port_clashes
from tests.helpers import CONFIGS, gcs_cli


def test_px4_layout_holds_ten_vehicles_and_no_more():
    assert port_clashes(PX4_LAYOUT, list(range(10))) == []
    (first, *_) = port_clashes(PX4_LAYOUT, list(range(11)))
    assert "udp 14550" in first and "QGroundControl" in first and "instance 10" in first
    # without GCS links, the ground of instance 40 is the vehicle port of instance 0
    no_gcs = Ports(sim_gcs_base=0)
    assert port_clashes(no_gcs, list(range(40))) == []
    assert port_clashes(no_gcs, list(range(41))) == [
        "udp 14580 is both the vehicle port of instance 0 and the ground port of instance 40"
    ]


def test_wide_layout_holds_a_thousand():
    assert port_clashes(WIDE_LAYOUT, list(range(1000))) == []


def test_clashing_bases_are_refused_before_anything_starts(tmp_path):
    mission = CONFIGS / "square_swap.toml"
    r = gcs_cli(
        "run",
        mission,
        "--out",
        tmp_path / "run",
        "--ground-port-base",
        "21000",
        "--vehicle-port-base",
        "21002",
    )
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith(
        f"gcs run: {mission}: --vehicle-port-base: the ports clash: udp 21002 is both the "
        "vehicle port of instance 0 and the ground port of instance 2"
    )
    assert line.endswith("(got 21002)")
    assert not (tmp_path / "run").exists()
