"""The UDP port layout of gcs run: PX4's where it holds the fleet, a wide one for a larger fleet
of vehicle-sim started here, and given bases that clash refused in one line (exit 2)."""

from __future__ import annotations

import os

import pytest

from gcs.run.ports import PX4_LAYOUT, WIDE_LAYOUT, Ports, port_clashes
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


def _args(**kw):
    import argparse

    base = dict(
        mission="m.toml",
        ground_port_base=None,
        vehicle_port_base=None,
        host="127.0.0.1",
        sim_gcs_port_base=18570,
    )
    return argparse.Namespace(**{**base, **kw})


def test_a_large_spawned_fleet_gets_the_wide_layout_and_says_so(capsys, tmp_path):
    from gcs.commands.run import run_ports as _run_ports
    from gcs.mission import load_mission
    from gcs.mission.generate import RingSpec, ring_mission

    path = tmp_path / "ring16.toml"
    path.write_text(ring_mission(RingSpec(count=16, hold_vehicle=None)))
    ring = load_mission(path)
    ports = _run_ports(_args(), ring, None, sim=True)
    assert (ports.ground_base, ports.vehicle_base, ports.sim_gcs_base) == (15000, 16000, 18570)
    err = capsys.readouterr().err
    assert err.startswith("gcs run: 16 vehicles do not fit PX4's ports (udp 14550 is both")
    # PX4 SITL or vehicles already running: PX4's layout, which holds 16 without GCS links
    ports = _run_ports(_args(), ring, None, sim=False)
    assert (ports.ground_base, ports.vehicle_base) == (14540, 14580)
    square = load_mission(CONFIGS / "square_swap.toml")
    assert _run_ports(_args(), square, None, sim=True).ground_base == 14540
    assert capsys.readouterr().err == ""


def test_vehicles_per_process_batches_what_fits_a_process_and_spreads_over_the_cores():
    from gcs.run.spawn import vehicles_per_process

    assert vehicles_per_process(1, 2) == 1
    assert vehicles_per_process(4, 2) == 4  # the README's first flight: one process
    assert vehicles_per_process(16, 2) == 9  # two processes, of nine and seven
    assert vehicles_per_process(64, 2) == 32  # never more processes than cores
    assert vehicles_per_process(64, 16) == 9


def test_free_port_args_never_overlap_their_own_udp_ports():
    from gcs.run.ports import free_port_args

    for _ in range(50):
        a = free_port_args(8)
        g, v, s = (
            int(a[a.index(k) + 1])
            for k in ("--ground-port-base", "--vehicle-port-base", "--sim-gcs-port-base")
        )
        ports = [*range(g, g + 8), *range(v, v + 8), *range(s, s + 8)]
        assert len(set(ports)) == 24 and max(ports) < 32768


def test_a_claimed_block_goes_to_no_other_caller_until_let_go_or_its_process_ends(
    tmp_path, monkeypatch
):
    """With the claims file (as every test run has: tests/conftest.py), a block handed out
    and not yet bound is not handed out again: here the range holds one block only."""
    import subprocess

    from gcs import netutil

    low = netutil.free_port_block(16)  # 16 ports free now: every base below is a block of 8
    monkeypatch.setattr(netutil, "LOW", low)
    monkeypatch.setattr(netutil, "HIGH", low + 16)  # bases low .. low+7: any two overlap
    claims = tmp_path / "claims"
    monkeypatch.setenv(netutil.CLAIMS_ENV, str(claims))
    first = netutil.free_port_block(8)
    assert low <= first < low + 8
    assert claims.read_text() == f"{os.getpid()} {first} 8\n"
    with pytest.raises(RuntimeError, match="no block of 8 free ports"):
        netutil.free_port_block(8)  # free to bind, but claimed
    netutil.release_port_blocks()
    assert claims.read_text() == ""
    ended = subprocess.Popen(["true"])
    ended.wait()
    claims.write_text(f"{ended.pid} {low} 16\n")
    assert low <= netutil.free_port_block(8) < low + 8  # a process that ended holds nothing
