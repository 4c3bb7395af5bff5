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


def test_a_sample_some_milliseconds_old_is_carried_forward_to_the_tick():
    """gcs.control.predict: at constant velocity and body rates the state an age a ago,
    carried forward by a, is the state now; an age past MAX_PREDICTION_S goes no further."""
    from gcs.control.predict import MAX_PREDICTION_S, predict_state
    from gcs.control.so3 import expm_so3

    x0, v = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 1.0]]), np.array([[1.5, -0.5, 0.2], [0, 0, 0]])
    R0 = expm_so3(np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 1.0]]))
    omega = np.array([[0.4, 0.1, -0.8], [0.0, 0.0, 0.0]])
    age = np.array([0.012, 1.0])
    x, R = predict_state(x0, v, R0, omega, age)
    assert np.allclose(x[0], x0[0] + 0.012 * v[0]) and np.allclose(
        R[0], R0[0] @ expm_so3(0.012 * omega[0])
    )
    assert np.allclose(x[1], x0[1]) and np.allclose(R[1], R0[1])  # standing still
    x, _ = predict_state(x0, v, R0, omega, np.array([1.0, 0.0]))
    assert np.allclose(x[0], x0[0] + MAX_PREDICTION_S * v[0])  # a lost link is not flown on


def test_the_tick_flies_on_the_state_at_its_instant_not_at_the_samples():
    """Two ticks on samples of one vehicle moving at 1 m/s north: one taken now, one 8 ms ago
    with its age given. The controller sees the same position and so commands the same."""
    m = load_mission(CONFIGS / "square_swap.toml")
    names = [v.name for v in m.vehicles]
    plan = build_plan(m)
    flags = np.zeros(4, dtype=bool)
    now = standing_odometry(m)
    now[:, 3] = 1.0  # vel north, m/s
    old = now.copy()
    old[:, 0] -= 0.008  # 8 ms ago
    outs = []
    for odo, age in ((now, None), (old, np.full(4, 0.008))):
        tick = FleetTick(m, plan, names, np.zeros((4, 3)))
        outs.append(tick(0, TickIn(-plan.pre_s, odo, flags, ~flags, [], age)))
    assert np.allclose(outs[0].x, outs[1].x, atol=1e-12)
    assert np.allclose(outs[0].thrust, outs[1].thrust) and np.allclose(
        outs[0].rates_frd, outs[1].rates_frd
    )
    stale = FleetTick(m, plan, names, np.zeros((4, 3)))(
        0, TickIn(-plan.pre_s, old, flags, ~flags, [])
    )
    assert not np.allclose(stale.x, outs[0].x, atol=1e-3)  # unaccounted, the age is an error
