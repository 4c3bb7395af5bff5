"""gcs run's control period driven in-process, without sockets or clocks (gcs.fleet.tick)."""

from __future__ import annotations

import numpy as np

from gcs.fleet.plan import build_plan
from gcs.fleet.tick import FleetTick, TickIn, standing_odometry
from gcs.mission import load_mission
from gcs.network.payload import GammaMessage
from tests.helpers import CONFIGS


def test_commands_gamma_and_received_messages_of_each_tick():
    m = load_mission(CONFIGS / "square_swap.toml")
    names = [v.name for v in m.vehicles]
    plan = build_plan(m)
    tick = FleetTick(m, plan, names, np.zeros((4, 3)))
    dt = 1.0 / m.mission.control_rate_hz
    odo, flags = standing_odometry(m), np.zeros(4, dtype=bool)
    k0 = round(plan.pre_s / dt)  # the tick at mission t = 0
    published: list[list[GammaMessage]] = []
    for k in range(k0 + 30):
        t = -plan.pre_s + k * dt
        out = tick(k, TickIn(t, odo, flags, ~flags, []))
        assert out.command.all() and not out.idle.any()
        assert np.all((out.thrust > 0.0) & (out.thrust <= 1.0)), out.thrust
        assert np.all(np.isfinite(out.rates_frd))
        if t < 0.0:
            assert out.gamma_out == []
        elif out.gamma_out:
            published.append(out.gamma_out)
    # gamma_rate_hz: one message per agent every gamma_every ticks, sequence numbers increasing
    every = tick.gamma_every
    assert len(published) == -(-30 // every)
    assert all([g.sender for g in p] == names for p in published)
    seqs = [p[0].seq for p in published]
    assert seqs == sorted(set(seqs))
    # a neighbour's gamma reaches eq 29 (L gamma) of its receiver; a replay is counted, not used
    t = -plan.pre_s + (k0 + 30) * dt
    ahead = GammaMessage("B", 10**9, t, 5.0, 1.0)
    out = tick(k0 + 30, TickIn(t, odo, flags, ~flags, [(0, ahead)]))
    assert out.received == 1 and out.replayed == 0
    assert out.estimates.linked[0, 1] and out.step.L_gamma[0] != 0.0
    again = tick(k0 + 31, TickIn(t + dt, odo, flags, ~flags, [(0, ahead)]))
    assert again.received == 0 and again.replayed == 1
    # a vehicle lost leaves the graph and gets no more commands
    tick.lose(1)
    after = tick(k0 + 32, TickIn(t + 2 * dt, odo, flags, ~flags, []))
    assert not after.command[1] and after.command[[0, 2, 3]].all()
    assert not after.estimates.linked[0, 1]
