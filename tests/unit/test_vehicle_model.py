"""The vehicle model (NED/FRD): hover, ground contact, inner loops, delay, disturbances."""

import numpy as np
import pytest

from vehicle_sim.model import DisturbanceWindow, QuadParams, QuadrotorFleet
from vehicle_sim.model.params import GRAVITY

DT = 0.002


def fleet(autopilot: str, n: int = 1, disturbances=None, **kw) -> QuadrotorFleet:
    p = QuadParams(autopilot=autopilot, **kw)  # type: ignore[arg-type]
    return QuadrotorFleet([p] * n, np.zeros((n, 3)), np.zeros(n), disturbances)


def run(f: QuadrotorFleet, seconds: float, t0: float = 0.0) -> float:
    t = t0
    for _ in range(int(round(seconds / DT))):
        f.step(t, DT)
        t += DT
    return t


@pytest.mark.parametrize("autopilot", ["ideal", "first_order", "rate_loop"])
def test_hover_throttle_holds_the_weight(autopilot):
    f = fleet(autopilot, drag_n_s_per_m=0.0)
    f.set_armed(True)
    hover = f.params[0].hover_throttle
    assert np.isclose(hover * f.params[0].max_thrust_n, GRAVITY * f.params[0].mass_kg)
    f.command(0.0, np.zeros((1, 3)), np.array([hover * 1.3]))
    t = run(f, 1.0)  # climb off the ground
    assert f.pos_ned[0, 2] < -0.2 and not f.landed[0]
    f.command(t, np.zeros((1, 3)), np.array([hover]))
    t = run(f, 0.5, t)  # let the thrust settle
    v0 = f.vel_ned[0, 2]
    run(f, 1.0, t)
    assert abs(f.vel_ned[0, 2] - v0) < 0.02  # no vertical acceleration at hover throttle


def test_linear_drag_slows_a_climb_at_hover_throttle():
    """SIH's F = -c v: at hover throttle a vertical speed decays as exp(-c t / m) (to the
    forward-Euler step's first order: (c / m)^2 DT t / 2 = 0.1 % after 1 s at DT = 2 ms)."""
    f = fleet("ideal", drag_n_s_per_m=1.0)
    f.set_armed(True)
    hover = f.params[0].hover_throttle
    f.command(0.0, np.zeros((1, 3)), np.array([hover * 1.3]))
    t = run(f, 1.0)
    f.command(t, np.zeros((1, 3)), np.array([hover]))
    v0 = f.vel_ned[0, 2]
    run(f, 1.0, t)
    assert v0 < -0.5
    assert np.isclose(f.vel_ned[0, 2], v0 * np.exp(-1.0 / f.params[0].mass_kg), rtol=2e-3)


def test_ground_contact():
    f = fleet("first_order")
    assert f.landed[0]
    run(f, 1.0)  # disarmed
    assert f.pos_ned[0, 2] == 0.0 and f.landed[0]
    f.set_armed(True)
    f.command(0.0, np.zeros((1, 3)), np.array([0.4]))  # below the weight
    run(f, 1.0)
    assert f.pos_ned[0, 2] == 0.0 and f.landed[0]
    f.command(0.0, np.zeros((1, 3)), np.array([0.7]))
    t = run(f, 1.0)
    assert f.pos_ned[0, 2] < -0.1 and not f.landed[0]
    f.command(t, np.zeros((1, 3)), np.array([0.0]))
    run(f, 2.0, t)
    assert f.pos_ned[0, 2] == 0.0 and f.landed[0] and np.allclose(f.vel_ned, 0)


def airborne(autopilot: str, **kw) -> tuple[QuadrotorFleet, float]:
    f = fleet(autopilot, **kw)
    f.set_armed(True)
    f.command(0.0, np.zeros((1, 3)), np.array([0.6]))
    return f, run(f, 0.5)


def test_rate_loop_tracks_a_rate_step_and_reports_tracking_bounds():
    f, t = airborne("rate_loop")
    hover = f.params[0].hover_throttle
    f.command(t, np.array([[0.5, -0.3, 0.0]]), np.array([hover]))
    run(f, 0.6, t)
    assert np.allclose(f.rates_frd[0], [0.5, -0.3, 0.0], atol=0.03)
    b = f.tracking_bounds()[0]
    assert 0.45 < b.delta_p <= 0.6  # the step itself is the largest tracking error
    assert b.samples > 0


def step_response(axis: int, amplitude: float, seconds: float) -> np.ndarray:
    f, t = airborne("rate_loop")
    rates = np.zeros((1, 3))
    rates[0, axis] = amplitude
    f.command(t, rates, np.array([f.params[0].hover_throttle]))
    out = []
    for _ in range(int(round(seconds / DT))):
        f.step(t, DT)
        t += DT
        out.append(f.rates_frd[0, axis] / amplitude)
    return np.array(out)


def test_rate_loop_answers_like_px4_sih_fast_in_roll_slow_in_yaw():
    """As measured on PX4 v1.16 SIH with PX4's default gains: roll and pitch settle within
    0.15-0.2 s; yaw (drag torque, MC_YAWRATE_P 0.2, a 2 Hz torque low-pass) shows ~0.1 s of
    dead time, then a time constant of ~0.45 s, and reaches 0.9 of a 2 rad/s step after 1 s."""
    roll = step_response(0, 0.5, 0.3)
    assert roll[int(0.2 / DT)] > 0.9
    yaw = step_response(2, 2.0, 1.5)
    assert yaw[int(0.08 / DT)] < 0.1  # dead time
    assert 0.55 < yaw[int(0.5 / DT)] < 0.8
    assert 0.85 < yaw[int(1.0 / DT)] < 0.95


def test_first_order_lag_and_command_delay():
    tau, delay = 0.05, 0.02
    f, t = airborne("first_order", autopilot_tau_s=tau, command_delay_s=delay)
    f.command(t, np.array([[1.0, 0.0, 0.0]]), np.array([0.6]))
    t1 = run(f, delay - DT, t)
    assert abs(f.rates_frd[0, 0]) < 1e-9  # nothing yet: the command is still in the delay line
    run(f, tau + DT, t1)
    # one time constant after the delay: 1 - 1/e of the step
    assert np.isclose(f.rates_frd[0, 0], 1 - np.exp(-1), atol=0.03)


def test_each_vehicle_waits_its_own_command_delay():
    """Vehicles with different delays in one fleet (or in gcs sweep's batch of runs): a short
    delay is not held behind a longer one's commands."""
    slow = QuadParams(autopilot="ideal", command_delay_s=0.03)
    fast = QuadParams(autopilot="ideal", command_delay_s=0.01)
    f = QuadrotorFleet([slow, fast], np.array([[0, 0, -2.0], [3, 0, -2.0]]), np.zeros(2))
    f.set_armed(True)
    t = 0.0
    applied = []
    for k in range(10):  # a new yaw-rate command every 10 ms: 0.1 k rad/s
        f.command(t, np.array([[0.0, 0.0, 0.1 * k]] * 2), np.array([0.5, 0.5]))
        for _ in range(5):
            f.step(t, DT)
            t += DT
        applied.append(f.rates_frd[:, 2].copy())
    # over the 10 ms after command k: the newest command that is at least its delay old
    for k, rates in enumerate(applied):
        assert rates[0] == pytest.approx(0.1 * max(k - 3, 0))  # 30 ms
        assert rates[1] == pytest.approx(0.1 * max(k - 1, 0))  # 10 ms


def test_ideal_inner_loop_follows_at_once():
    f, t = airborne("ideal")
    f.command(t, np.array([[0.0, 0.0, 0.7]]), np.array([0.6]))
    run(f, DT, t)
    assert np.allclose(f.rates_frd[0], [0, 0, 0.7])
    assert np.isclose(f.thrust_n()[0], 0.6 * f.params[0].max_thrust_n)


def test_wind_pushes_and_hold_pins():
    wind = DisturbanceWindow(0, "wind", 0.5, 1.5, (2.0, 0.0, 0.0))
    f, t = airborne("ideal", disturbances=[wind], drag_n_s_per_m=0.0)
    f.command(t, np.zeros((1, 3)), np.array([f.params[0].hover_throttle]))
    run(f, 1.0, t)  # 0.5..1.5 s: 1 s of 2 N on 1 kg
    assert np.isclose(f.vel_ned[0, 0], 2.0, atol=1e-6)
    hold = DisturbanceWindow(0, "hold", 0.5, 1.0)
    g, t = airborne("ideal", disturbances=[hold])
    g.command(t, np.zeros((1, 3)), np.array([0.9]))
    t = run(g, DT, t)  # the hold takes the position it has at the window's first step
    p0 = g.pos_ned[0].copy()
    t = run(g, 0.45, t)
    assert np.allclose(g.pos_ned[0], p0) and np.allclose(g.vel_ned[0], 0)
    run(g, 0.2, t)
    assert g.pos_ned[0, 2] < p0[2]  # released: it climbs


def test_a_fleet_disarmed_on_the_ground_is_at_rest_and_a_step_would_not_move_it():
    """QuadrotorFleet.at_rest: what lets vehicle-sim skip integrating an idle fleet. Where it
    says so, a real step leaves the rigid bodies and inner loops exactly as they were."""
    params = [QuadParams(), QuadParams(autopilot="first_order")]
    f = QuadrotorFleet(params, np.zeros((2, 3)), np.array([0.3, -1.0]))
    for k in range(1000):  # the yaw-torque filter runs down after boot
        f.step(k * 0.002, 0.002)
    assert f.at_rest(2.0)
    before = f._s.copy()
    f.step(2.0, 0.002)
    assert np.array_equal(f._s, before)
    f.rest(0.01)
    assert np.array_equal(f._s, before)
    # armed, or a command waiting, or a disturbance acting: not at rest
    f.set_armed(np.array([True, False]))
    assert not f.at_rest(2.0)
    f.set_armed(False)
    f.disturbances = [DisturbanceWindow(0, "wind", 1.0, 3.0, (0.0, 0.0, -30.0))]
    assert not f.at_rest(2.0) and f.at_rest(3.5)


def test_command_row_is_command_with_one_row_masked():
    ps = [QuadParams(command_delay_s=0.0), QuadParams(command_delay_s=0.02)]
    a = QuadrotorFleet(ps, np.zeros((2, 3)), np.zeros(2))
    b = QuadrotorFleet(ps, np.zeros((2, 3)), np.zeros(2))
    for fl in (a, b):
        fl.set_armed(True)
    for row in (0, 1):
        rates = np.array([0.1, -0.2, 0.3]) * (row + 1)
        mask = np.arange(2) == row
        a.command(0.0, np.tile(rates, (2, 1)), np.full(2, 0.7), mask)
        b.command_row(0.0, row, rates, 0.7)
    for k in range(20):
        a.step(k * 0.002, 0.002)
        b.step(k * 0.002, 0.002)
    assert np.array_equal(a._s, b._s)


def _manoeuvre(integrator: str, dt: float, seconds: float = 3.0) -> QuadrotorFleet:
    """Climbing, rolling and yawing on PX4's rate loop, body rates and thrust commanded at
    100 Hz; a command acts from the step it arrives in (as a datagram steps vehicle-sim)."""
    fl = QuadrotorFleet(
        [QuadParams()], np.array([[0.0, 0.0, -2.0]]), np.zeros(1), integrator=integrator
    )
    fl.set_armed(True)
    sent = 0
    for k in range(round(seconds / dt)):
        t = k * dt
        while sent * 0.01 < t + dt - 1e-9:
            tc = sent * 0.01
            rates = np.array([[0.8 * np.sin(3 * tc), -0.5 * np.cos(2 * tc), 0.6]])
            fl.command(t, rates, np.array([0.55]))
            sent += 1
        fl.step(t, dt)
    return fl


def test_euler_at_px4_sihs_rate_follows_rk4_over_a_manoeuvre():
    """vehicle-sim steps as PX4's SIH does, one forward-Euler step at 250 Hz (PX4's rate loop
    runs at that rate on SIH's gyro), gcs sim at 500 Hz; RK4 is the yardstick. Over 3 s of
    climbing, rolling and yawing the integrators alone differ by under a millimetre (Euler at
    500 Hz: measured 0.4 mm), and the 250 Hz rate loop by about a centimetre (measured 9.8 mm and
    0.003 rad/s, over 5 m of flight)."""
    rk4 = _manoeuvre("rk4", 0.002)
    euler_500, euler_250 = _manoeuvre("euler", 0.002), _manoeuvre("euler", 0.004)
    assert np.abs(rk4.pos_ned - euler_500.pos_ned).max() < 1e-3
    assert np.abs(rk4.rates_frd - euler_500.rates_frd).max() < 1e-3
    assert np.abs(rk4.pos_ned - euler_250.pos_ned).max() < 0.02
    assert np.abs(rk4.rates_frd - euler_250.rates_frd).max() < 0.01
    assert np.linalg.norm(rk4.pos_ned[0] - [0.0, 0.0, -2.0]) > 3.0  # it did move
    with pytest.raises(ValueError, match="integrator"):
        QuadrotorFleet([QuadParams()], np.zeros((1, 3)), np.zeros(1), integrator="rk2")  # type: ignore[arg-type]
