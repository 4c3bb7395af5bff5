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
    with pytest.raises(ConfigError, match=r"^c.toml: vehicle.mass_kg: must be >= 0.01 \(got 0\)$"):
        params_from_table("c.toml", {"mass_kg": 0}, QuadParams())
    with pytest.raises(ConfigError, match=r"^c.toml: vehicle.autopilot: must be one of ideal"):
        params_from_table("c.toml", {"autopilot": "px4"}, QuadParams())
    with pytest.raises(ConfigError, match=r"^c.toml: vehicle.wings: unknown key$"):
        params_from_table("c.toml", {"wings": 2}, QuadParams())
