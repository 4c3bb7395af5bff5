"""gcs sweep's batch (gcs.sim.lockstep.fly): runs flown side by side are each, bit for bit, the
run flown alone, whatever the others do (a vehicle held in another run's way, a fleet that
finishes earlier, other disturbance windows, another command delay)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.mission import load_mission
from gcs.sim.lockstep import fly
from tests.helpers import CONFIGS

SHORT_HOLD = {"mission.hold_s": 0.5}
"""Half a second of hover after the arrival, not 2 s: a batch is the run alone whatever the
mission's length."""
SHORTER = {**SHORT_HOLD, "mission.duration_s": 8.0}
"""The paths flown in 8 s, not 12, too: the dropout windows still fall in flight (a quarter of
the flights' CPU). Not for the held fleet, whose faster paths no longer meet the barrier."""


@pytest.mark.slow
def test_runs_side_by_side_are_each_the_run_alone():
    f = CONFIGS / "square_swap_held.toml"
    clock = {**SHORT_HOLD, "coordination.mode": "clock", "vehicle.command_delay_s": 0.01}
    missions = [
        # the clock baseline: the keep-apart barrier binds behind the held vehicle
        load_mission(f, {**clock, "network.seed": 1}),
        # heavier vehicles: this fleet's land detection comes later than the others'
        load_mission(f, {**clock, "vehicle.mass_kg": 1.3}),
        load_mission(f, {**clock, "disturbances[0].start_s": 3.0}),
        # a longer command delay than the others' (each vehicle waits its own)
        load_mission(f, {**clock, "vehicle.command_delay_s": 0.03}),
    ]
    batch = fly(missions)
    assert batch[0].log.num["kept_apart"].any()
    assert batch[1].steps > batch[0].steps
    same_as_alone(missions, batch)


@pytest.mark.slow
def test_a_hover_that_ends_first_is_the_run_alone_too():
    """end = "hover": a finished fleet's vehicles fly on in the batch; what it reports stops at
    its own end."""
    f = CONFIGS / "square_swap_held.toml"
    missions = [
        load_mission(f, {"mission.end": "hover", "disturbances[0].end_s": end})
        for end in (6.0, 8.0)
    ]
    batch = fly(missions)
    assert batch[1].steps > batch[0].steps
    same_as_alone(missions, batch)


@pytest.mark.slow
def test_runs_with_other_gains_fly_in_one_batch_as_alone():
    """A sweep that tunes eq 29's or eq 27's gains: they are per vehicle in the batch."""
    from gcs.fleet.plan import batch_key, build_plan

    f = CONFIGS / "square_swap_dropouts.toml"
    integral = {**SHORTER, "gains.disturbance": "integral"}  # its window 2 max_n / k_x follows k_x
    missions = [
        load_mission(f, integral),
        load_mission(f, {**integral, "coordination.a": 8.0, "coordination.d": 1.0}),
        load_mission(f, {**integral, "gains.k_x": 8.0, "gains.k_v": 5.0, "gains.k_R": 5.0}),
    ]
    assert len({batch_key(build_plan(m)) for m in missions}) == 1
    batch = fly(missions)
    assert batch[1].log.num["gamma"][-1, 0] != batch[0].log.num["gamma"][-1, 0]
    same_as_alone(missions, batch)


def same_as_alone(missions, batch) -> None:
    for m, together in zip(missions, batch, strict=True):
        (alone,) = fly([m])
        assert together.steps == alone.steps and together.status == alone.status
        assert together.sim_time_s == alone.sim_time_s and together.network == alone.network
        assert np.array_equal(together.log.phase, alone.log.phase)
        assert together.log.links_up == alone.log.links_up
        assert together.log.neighbours == alone.log.neighbours
        for c, a in alone.log.num.items():
            assert np.array_equal(together.log.num[c], a, equal_nan=True), c
        assert together.tracking == alone.tracking
