"""vehicle-sim's [vehicle] table and QuadParams: one definition, read and written."""

from __future__ import annotations

import pytest

from gcs.mission import load_mission
from gcs.run.spawn import config_toml
from gcs.vehicles import quad_params
from tests.helpers import CONFIGS, with_vehicle_params
from vehicle_sim.config import ConfigError, params_from_table, params_table
from vehicle_sim.model import QuadParams


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"autopilot": "rate_loop", "estimator": "ekf2", "drag_n_s_per_m": 0.37},
        {"mass_kg": 1.7, "autopilot": "first_order", "autopilot_tau_s": 0.08},
    ],
)
def test_what_gcs_run_writes_reads_back_as_what_gcs_sim_flies(kw, tmp_path):
    import tomllib

    m = with_vehicle_params(load_mission(CONFIGS / "square_swap.toml"), **kw)
    table = tomllib.loads(config_toml(m, [m.vehicles[0]]))["vehicle"]
    assert params_from_table("x.toml", table, QuadParams()) == quad_params(m)[0]
    p = quad_params(m)[0]
    assert params_from_table("x.toml", params_table(p), QuadParams()) == p


def test_mistakes_name_the_file_key_and_value():
    with pytest.raises(ConfigError, match=r"^c.toml: vehicle.mass_kg: must be > 0 \(got 0\)$"):
        params_from_table("c.toml", {"mass_kg": 0}, QuadParams())
    with pytest.raises(ConfigError, match=r"^c.toml: vehicle.autopilot: must be one of ideal"):
        params_from_table("c.toml", {"autopilot": "px4"}, QuadParams())
    with pytest.raises(ConfigError, match=r"^c.toml: vehicle.wings: unknown key$"):
        params_from_table("c.toml", {"wings": 2}, QuadParams())


def test_every_side_takes_its_defaults_and_bounds_from_the_one_table():
    """gcs.vehicle_spec: the mission's defaults, the model's, vehicle-sim's flags and its
    file all say the same; a value out of bounds is refused alike by the mission and by
    vehicle-sim (the mission once allowed a mass vehicle-sim refused)."""
    import dataclasses

    from gcs.mission.schema import VehicleParamsConfig
    from gcs.vehicle_spec import FACTS
    from vehicle_sim.cli import build_parser

    mission, model = VehicleParamsConfig(), QuadParams()
    flags = build_parser().parse_args([])
    for f in FACTS:
        assert getattr(mission, f.key) == f.default, f.key
        assert f.key_value(getattr(model, f.field)) == f.default, f.key
        assert getattr(flags, f.key) == f.default, f.key
    assert {fl.name for fl in dataclasses.fields(VehicleParamsConfig)} == {f.key for f in FACTS}
    for f in FACTS:
        bad = "px5" if f.choices else (f.maximum or 0.0) + 1.0
        assert f.problem(bad) is not None
        with pytest.raises(ConfigError, match=f"vehicle.{f.key}: "):
            params_from_table("c.toml", {f.key: bad}, QuadParams())


def test_the_config_file_reads_back_as_written_disturbances_included(tmp_path):
    from gcs.vehicle_file import DisturbanceEntry, InstanceEntry, VehicleFile

    m = load_mission(CONFIGS / "square_swap_dropouts.toml")
    written = config_toml(m, list(m.vehicles))
    back = VehicleFile.from_toml(written, "x.toml")
    assert back.to_toml() == VehicleFile.from_toml(back.to_toml(), "y.toml").to_toml()
    assert [e.instance for e in back.instances] == [v.instance for v in m.vehicles]
    assert len(back.disturbances) == len(m.disturbances) > 0
    f = VehicleFile(
        {"mass_kg": 1.5, "autopilot": "first_order"},
        (InstanceEntry(3, (1.0, -2.0, 0.0), 90.0),),
        (DisturbanceEntry("wind", 1.0, 2.5, (0.5, 0.0, 0.0), 3), DisturbanceEntry("hold", 4, 5)),
    )
    assert VehicleFile.from_toml(f.to_toml(), "z.toml") == dataclasses_replace_floats(f)
    with pytest.raises(ConfigError, match=r"^w.toml: disturbances\[0\].end_s: must be after"):
        VehicleFile.from_toml('[[disturbances]]\nkind = "hold"\nstart_s = 2\nend_s = 1\n', "w.toml")


def dataclasses_replace_floats(f):
    """The file as it reads back: numbers as floats."""
    import dataclasses

    return dataclasses.replace(
        f,
        disturbances=tuple(
            dataclasses.replace(d, start_s=float(d.start_s), end_s=float(d.end_s))
            for d in f.disturbances
        ),
    )


@pytest.mark.parametrize("watching", [False, True])
def test_a_port_that_is_taken_is_one_line_naming_it(capsys, watching):
    """vehicle-sim on a UDP port another program holds, alone or as gcs run starts it (beside
    the watch of its parent, in a task group): exit 1, one line with the port, no traceback."""
    import os
    import socket

    from gcs.netutil import free_port_block
    from vehicle_sim.cli import main

    port = free_port_block(2)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", port))
        argv = ["--bind-port", str(port), "--remote-port", str(port + 1), "--no-gcs-link"]
        watch = ["--exit-when-orphaned", str(os.getpid())] if watching else []
        code = main([*argv, *watch, "--no-realtime"])
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert err == (
        f"vehicle-sim: cannot open UDP sockets: udp 127.0.0.1:{port} of instance 0: "
        "Address already in use"
    )
