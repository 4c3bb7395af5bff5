"""vehicle-sim telemetry against its own model, through the NED/FRD conversions (in process),
and the commander's PX4 semantics without sockets."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.control.so3 import quat_to_rot
from gcs.frames import ned_to_enu, rot_ned_frd_to_enu_flu, state_ned_to_enu
from gcs.mavlink.codec import new_mav
from gcs.mavlink.geodesy import SIH_ORIGIN, geodetic_to_ned
from gcs.mavlink.px4_modes import HOLD, LAND, OFFBOARD, TAKEOFF
from vehicle_sim.host import InstanceConfig, VehicleHost
from vehicle_sim.instance import Ports
from vehicle_sim.mavlink import telemetry
from vehicle_sim.model import QuadParams
from vehicle_sim.px4.commander import Commander, Result, Setpoint
from vehicle_sim.px4.params import ParamTable


def host(**kw) -> VehicleHost:
    kw.setdefault("estimator", "truth")
    cfg = InstanceConfig(0, 1, Ports.for_instance(0), QuadParams(**kw), (1.0, -2.0, 0.0), 0.4)
    h = VehicleHost([cfg])
    h.t = 3.0  # booted: past SIM_PREARM_T, the pre-arm checks pass
    return h


def decode(built: telemetry.Built) -> object:
    mav = new_mav(255, 190)
    return mav.parse_buffer(telemetry.message(built).pack(new_mav(1, 1)))[0]


def fly_offboard(h: VehicleHost, rates, thrust, seconds: float) -> None:
    inst = h.instances[0]
    cm = inst.commander
    for _ in range(int(seconds / h.dt)):
        if h.stats.steps % 5 == 0:
            cm.on_setpoint(Setpoint(h.t, np.array(rates, dtype=float), thrust))
            h.fleet.command(h.t, np.array([rates], dtype=float), np.array([thrust]))
        h.step_physics()


def test_telemetry_agrees_with_the_model_state():
    h = host(autopilot="rate_loop")
    cm = h.instances[0].commander
    assert cm.arm(True, False, True, h.t) == Result.ACCEPTED
    fly_offboard(h, [0.0, 0.0, 0.0], 0.62, 0.5)
    cm.on_setpoint(Setpoint(h.t, np.zeros(3), 0.62))
    cm.on_setpoint(Setpoint(h.t, np.zeros(3), 0.62))
    assert cm.set_mode(OFFBOARD, h.t, h.fleet.pos_ned[0], 0.0) == Result.ACCEPTED
    fly_offboard(h, [0.3, -0.2, 0.5], 0.6, 0.4)
    s = h.instances[0].snapshot()
    odo, lpn, att = (
        decode(telemetry.BUILDERS[getattr(mavlink2, f"MAVLINK_MSG_ID_{name}")](s))
        for name in ("ODOMETRY", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION")
    )
    f = h.fleet
    # positions and attitude: same instant, same numbers (float32 on the wire)
    assert np.allclose([odo.x, odo.y, odo.z], f.pos_ned[0], atol=1e-5)
    assert np.allclose([lpn.x, lpn.y, lpn.z], f.pos_ned[0], atol=1e-5)
    assert np.allclose(odo.q, f.quat_ned_frd[0], atol=1e-6)
    assert np.allclose([att.q1, att.q2, att.q3, att.q4], f.quat_ned_frd[0], atol=1e-6)
    assert np.allclose([att.rollspeed, att.pitchspeed, att.yawspeed], f.rates_frd[0], atol=1e-6)
    assert odo.time_usec == s.boot_us and lpn.time_boot_ms == s.boot_us // 1000
    # ODOMETRY's velocity is in LOCAL_NED, as PX4 v1.16's EKF2 odometry comes
    assert odo.frame_id == mavlink2.MAV_FRAME_LOCAL_NED
    assert odo.child_frame_id == mavlink2.MAV_FRAME_LOCAL_NED
    assert np.allclose([odo.vx, odo.vy, odo.vz], f.vel_ned[0], atol=1e-5)
    R = quat_to_rot(np.array(odo.q))
    assert np.allclose([lpn.vx, lpn.vy, lpn.vz], f.vel_ned[0], atol=1e-5)
    # and through gcs.frames into the controller's ENU / FLU
    x, v, R_enu = state_ned_to_enu(f.pos_ned, f.vel_ned, f.quat_ned_frd)
    assert np.allclose(x[0], ned_to_enu(np.array([odo.x, odo.y, odo.z])), atol=1e-5)
    assert np.allclose(R_enu[0], rot_ned_frd_to_enu_flu(R), atol=1e-6)
    assert np.allclose(v[0], ned_to_enu(np.array([odo.vx, odo.vy, odo.vz])), atol=1e-4)


def test_telemetry_reports_the_estimate_not_the_truth():
    """With the EKF2-like estimator (the default) the streams carry the estimate: a few cm and
    cm/s off the model's truth, wandering, as PX4's EKF2 on SIH."""
    h = host(estimator="ekf2")
    f = h.fleet
    offsets = []
    for _ in range(400):
        h.step_physics()
        offsets.append(h.instances[0].snapshot().pos_ned - f.pos_ned[0])
    off = np.array(offsets)
    assert 0.005 < np.abs(off).max() < 0.3
    assert np.ptp(off, axis=0).max() > 1e-3  # it wanders
    s = h.instances[0].snapshot()
    assert np.allclose(s.pos_ned, f.est_pos_ned[0]) and np.allclose(s.vel_ned, f.est_vel_ned[0])


@pytest.mark.parametrize("autopilot", ["ideal", "first_order", "rate_loop"])
def test_hover_needs_m_g_over_f_max_while_MPC_THR_HOVER_reads_px4s_default(autopilot):
    """SIH's thrust is linear in the command (THR_MDL_FAC 0): hover takes m g / f_max, and
    MPC_THR_HOVER says 0.5 whatever the vehicle, as on PX4 (the ground service estimates the
    difference in flight)."""
    h = host(autopilot=autopilot, mass_kg=1.3, drag_n_s_per_m=0.0)
    assert h.instances[0].params["MPC_THR_HOVER"] == 0.5
    hover = h.fleet.params[0].hover_throttle
    assert np.isclose(hover, 1.3 * 9.80665 / 20.0)
    h.instances[0].commander.arm(True, False, True, h.t)
    h.fleet.set_armed(np.array([True]))
    fly_offboard(h, [0, 0, 0], hover + 0.1, 1.0)  # climb off the ground
    fly_offboard(h, [0, 0, 0], hover, 0.5)  # settle the thrust
    v0 = h.fleet.vel_ned[0, 2]
    fly_offboard(h, [0, 0, 0], hover, 1.0)
    assert abs(h.fleet.vel_ned[0, 2] - v0) < 0.02


def test_commander_px4_semantics():
    params = ParamTable(QuadParams())
    cm = Commander(params, np.zeros(3))
    p0 = np.zeros(3)
    assert cm.mode == HOLD and not cm.armed
    assert cm.arm(True, False, landed=True, t=1.0) == Result.TEMPORARILY_REJECTED  # aligning
    # disarmed, OFFBOARD is accepted without setpoints (PX4 v1.16), but then arming is not
    assert cm.set_mode(OFFBOARD, 3.0, p0, 0.0) == Result.ACCEPTED and cm.mode == OFFBOARD
    assert not cm.ready_to_arm(3.0)
    assert cm.arm(True, False, landed=True, t=3.0) == Result.TEMPORARILY_REJECTED
    cm.update(6.0, p0, 0.0, landed=True)
    assert cm.mode == OFFBOARD  # no failsafe while disarmed
    assert cm.set_mode(HOLD, 6.0, p0, 0.0) == Result.ACCEPTED and cm.ready_to_arm(6.0)
    assert cm.arm(True, False, landed=True, t=0.0 + 6.0) == Result.ACCEPTED
    # armed, OFFBOARD needs a running stream
    assert cm.set_mode(OFFBOARD, 6.0, p0, 0.0) == Result.TEMPORARILY_REJECTED
    cm.on_setpoint(Setpoint(-0.5, np.zeros(3), 0.5))
    assert cm.set_mode(OFFBOARD, 0.05, p0, 0.0) == Result.TEMPORARILY_REJECTED  # 0.55 s old
    cm.on_setpoint(Setpoint(0.1, np.zeros(3), 0.5))
    cm.on_setpoint(Setpoint(0.2, np.zeros(3), 0.5))
    assert cm.set_mode(OFFBOARD, 0.25, p0, 0.0) == Result.ACCEPTED
    air = np.array([0.0, 0.0, -2.0])
    cm.update(1.1, air, 0.0, landed=False)
    assert cm.offboard  # 0.9 s since the last setpoint
    assert cm.arm(False, False, landed=False, t=1.1) == Result.DENIED  # not in the air
    cm.update(1.25, air, 0.0, landed=False)
    assert cm.mode == HOLD and cm.failsafe  # COM_OF_LOSS_T = 1 s passed
    assert np.allclose(cm.target_ned, air)
    cm.update(1.25 + params["SIM_OBL_LAND_T"], air, 0.0, landed=False)
    assert cm.mode == LAND
    cm.update(20.0, np.zeros(3), 0.0, landed=True)
    cm.update(20.0 + params["COM_DISARM_LAND"], np.zeros(3), 0.0, landed=True)
    assert not cm.armed
    assert params.set("COM_OF_LOSS_T", 0.5) and params["COM_OF_LOSS_T"] == 0.5
    assert not params.set("SIH_MASS", 2.0) and not params.set("COM_OF_LOSS_T", -1.0)


def test_the_host_skips_integrating_a_fleet_at_rest_and_flies_once_armed():
    h = host(autopilot="rate_loop", estimator="ekf2")
    for _ in range(1000):
        h.step_physics()
    assert h.stats.rest_steps > 900  # disarmed on the ground: nothing to integrate
    s0 = h.instances[0].snapshot()
    for _ in range(50):
        h.step_physics()
    assert not np.array_equal(h.instances[0].snapshot().pos_ned, s0.pos_ned)  # EKF2 wanders
    cm = h.instances[0].commander
    assert cm.arm(True, False, True, h.t) == Result.ACCEPTED
    resting = h.stats.rest_steps
    fly_offboard(h, [0.0, 0.0, 0.0], 0.62, 0.2)
    cm.on_setpoint(Setpoint(h.t, np.zeros(3), 0.62))
    assert cm.set_mode(OFFBOARD, h.t, h.fleet.pos_ned[0], 0.0) == Result.ACCEPTED
    fly_offboard(h, [0.0, 0.0, 0.0], 0.62, 1.0)
    assert h.stats.rest_steps - resting <= h.steps_per_tick  # at most until the next tick
    assert h.fleet.pos_ned[0, 2] < -0.1  # climbing (NED)


def test_a_fleet_at_rest_reports_the_time_moving_on():
    h = host(estimator="truth")  # nothing else moves on the ground
    for _ in range(600):
        h.step_physics()
    t1 = h.instances[0].snapshot().boot_us
    for _ in range(10):
        h.step_physics()
    assert h.stats.rest_steps > 500
    assert h.instances[0].snapshot().boot_us - t1 == 10 * round(h.dt * 1e6)


def test_set_attitude_target_decoded_hot_or_by_pymavlink_gives_the_same_setpoint():
    """vehicle-sim reads a datagram of one SET_ATTITUDE_TARGET without pymavlink's objects
    (gcs.mavlink.hot); in a datagram with another frame pymavlink reads it: the same setpoint,
    the same clamping, the same count of what was received."""
    got = []
    for with_heartbeat in (False, True):
        h = host()
        inst = h.instances[0]
        g = new_mav(255, 190)
        frames = b""
        if with_heartbeat:
            frames += g.heartbeat_encode(6, 8, 0, 0, 0).pack(g)
        sat = g.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.3, -25.0, 0.1, 0.61)
        frames += sat.pack(g)
        inst.now = 3.5
        assert inst.handle_datagram(frames, ("127.0.0.1", 5), "api") == []
        sp = inst.commander.setpoint
        assert sp is not None and inst.peer == ("127.0.0.1", 5)
        got.append((sp.t, sp.rates_frd.tolist(), sp.thrust, dict(inst.errors.counts)))
        assert inst.received == 1 + with_heartbeat
    assert got[0][:3] == got[1][:3]
    assert got[0][1][1] == -20.0 and got[0][3] == {"body rate clamped": 1}  # MAX_RATE


def _onboard_fleet(modes: list[str]) -> VehicleHost:
    """Armed vehicles in the given modes: "takeoff" (PX4's position controller flies it),
    "attitude" (an offboard attitude setpoint: PX4's attitude loop) or "rates" (offboard
    body rates, straight to the rate loop)."""
    cfgs = [
        InstanceConfig(
            i, i + 1, Ports.for_instance(i), QuadParams(estimator="truth"), (float(i), 0.0, 0.0)
        )
        for i in range(len(modes))
    ]
    h = VehicleHost(cfgs)
    h.t = 3.0  # past SIM_PREARM_T
    q_tilted = np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0])
    for inst, mode in zip(h.instances, modes, strict=True):
        cm = inst.commander
        assert cm.arm(True, False, True, h.t) == Result.ACCEPTED
        pos = h.fleet.pos_ned[inst.row]
        if mode == "takeoff":
            assert cm.set_mode(TAKEOFF, h.t, pos, 0.0) == Result.ACCEPTED
            continue
        q = q_tilted if mode == "attitude" else None
        cm.on_setpoint(Setpoint(h.t, np.array([0.0, 0.0, 0.2]), 0.6, q))
        assert cm.set_mode(OFFBOARD, h.t, pos, 0.0) == Result.ACCEPTED
    return h


def _fly_onboard(h: VehicleHost, seconds: float) -> None:
    for _ in range(int(seconds / h.dt)):
        for inst in h.instances:
            sp = inst.commander.setpoint
            if sp is not None:  # keep the offboard stream alive
                inst.commander.on_setpoint(Setpoint(h.t, sp.rates_frd, sp.thrust, sp.attitude_q))
                if sp.attitude_q is None:
                    h.fleet.command_row(h.t, inst.row, sp.rates_frd, sp.thrust)
        h.step_physics()


def test_px4s_onboard_loops_fly_a_vehicle_alike_alone_and_beside_others_in_other_modes():
    """The commander tick batches the position controller and the attitude loop over the rows
    that use them: each vehicle flies as it does alone in its process."""
    modes = ["takeoff", "attitude", "rates"]
    together = _onboard_fleet(modes)
    _fly_onboard(together, 2.0)
    climbed = 0
    for row, mode in enumerate(modes):
        alone = _onboard_fleet([mode])
        _fly_onboard(alone, 2.0)
        assert together.instances[row].commander.mode == alone.instances[0].commander.mode
        np.testing.assert_allclose(
            together.fleet.pos_ned[row] - [row, 0.0, 0.0], alone.fleet.pos_ned[0], atol=1e-12
        )
        np.testing.assert_allclose(
            together.fleet.quat_ned_frd[row], alone.fleet.quat_ned_frd[0], atol=1e-12
        )
        climbed += alone.fleet.pos_ned[0, 2] < -0.3
    assert climbed == 3  # each mode flew: up from the ground (NED)
    # the attitude loop held the commanded roll of 0.2 rad
    w, x = together.fleet.quat_ned_frd[1, :2]
    assert abs(2 * np.arctan2(x, w) - 0.2) < 0.05


def test_stream_payloads_made_for_a_fleet_in_one_pass_are_each_vehicles_own():
    """The host makes the payloads of the state's stream messages for all its vehicles in one
    pass per message (telemetry.BATCHED): each vehicle's bytes are those it gets alone, and
    those of its one-vehicle builder through the hot encoder; decoded, they say what the state
    says (Euler angles ZYX, a flat Earth around SIH's home, heading in centidegrees)."""
    import math

    from gcs.mavlink.hot import HotEncoder

    rng = np.random.default_rng(11)
    k = 9
    q = rng.normal(size=(k, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pos, vel, rates = (
        rng.normal(size=(k, 3)) * 50,
        rng.normal(size=(k, 3)) * 4,
        rng.normal(size=(k, 3)),
    )
    boot_us = 4_321_987_654
    fleet = telemetry.StateRows(boot_us, pos, vel, q, rates)
    enc = HotEncoder(mavlink2.mavlink_map[i] for i in telemetry.BUILDERS)
    for msg_id, records in telemetry.BATCHED.items():
        raw = records(fleet).tobytes()
        size = len(raw) // k
        assert size == mavlink2.mavlink_map[msg_id].unpacker.size
        for i in range(k):
            own = raw[i * size : (i + 1) * size]
            one = telemetry.StateRows(
                boot_us, pos[i : i + 1], vel[i : i + 1], q[i : i + 1], rates[i : i + 1]
            )
            assert own == records(one).tobytes()
            snap = telemetry.Snapshot(
                boot_us, pos[i], vel[i], q[i], rates[i], True, False, HOLD, np.zeros(3)
            )
            assert own == enc.payload(msg_id, telemetry.BUILDERS[msg_id](snap)[1])
    for i in range(k):
        snap = telemetry.Snapshot(
            boot_us, pos[i], vel[i], q[i], rates[i], True, False, HOLD, np.zeros(3)
        )
        w, x, y, z = q[i]
        att = decode(telemetry.BUILDERS[mavlink2.MAVLINK_MSG_ID_ATTITUDE](snap))
        R = quat_to_rot(q[i][None])[0]  # body FRD -> NED
        assert att.time_boot_ms == boot_us // 1000 % 2**32
        assert att.yaw == pytest.approx(math.atan2(R[1, 0], R[0, 0]), abs=1e-6)
        assert att.pitch == pytest.approx(-math.asin(R[2, 0]), abs=1e-5)
        assert att.roll == pytest.approx(math.atan2(R[2, 1], R[2, 2]), abs=1e-6)
        gpi = decode(telemetry.BUILDERS[mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT](snap))
        d = pos[i, 2]
        # PX4's map about SIH's home, read back (1e-7 degrees: about 1 cm)
        back = np.array(geodetic_to_ned(gpi.lat / 1e7, gpi.lon / 1e7, gpi.alt / 1e3, SIH_ORIGIN))
        np.testing.assert_allclose(back, pos[i], atol=0.012)
        assert gpi.relative_alt == round(-d * 1000) and gpi.vz == round(vel[i, 2] * 100)
        assert (
            gpi.hdg == round(math.degrees(math.atan2(R[1, 0], R[0, 0])) % 360 * 100) % 36000
            or gpi.hdg == 36000
        )


def test_the_truth_is_sent_as_px4_sih_sends_it_hil_state_quaternion():
    """HIL_STATE_QUATERNION carries the simulated truth, not the estimate the other streams
    report: read back through PX4's map about the origin that GPS_GLOBAL_ORIGIN names, it is
    the true position to the message's 1e-7 degrees and the true velocity to its cm/s."""
    true_pos, est_pos = np.array([12.3, -45.6, -7.8]), np.array([12.35, -45.62, -7.75])
    true_vel = np.array([1.234, -0.567, 0.089])
    q = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
    snap = telemetry.Snapshot(
        7_000_000,
        est_pos,
        true_vel + 0.05,
        q,
        np.array([0.1, -0.2, 0.3]),
        True,
        False,
        HOLD,
        np.zeros(3),
        True,
        true_pos,
        true_vel,
    )
    hil = decode(telemetry.BUILDERS[mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION](snap))
    origin = decode(telemetry.BUILDERS[mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN](snap))
    o = type(SIH_ORIGIN)(origin.latitude / 1e7, origin.longitude / 1e7, origin.altitude / 1e3)
    assert o == SIH_ORIGIN
    back = np.array(geodetic_to_ned(hil.lat / 1e7, hil.lon / 1e7, hil.alt / 1e3, o))
    np.testing.assert_allclose(back, true_pos, atol=0.012)
    assert np.linalg.norm(back - est_pos) > 0.04
    np.testing.assert_allclose(np.array([hil.vx, hil.vy, hil.vz]) / 100, true_vel, atol=0.005)
    np.testing.assert_allclose(hil.attitude_quaternion, q, atol=1e-7)
    assert hil.time_usec == 0  # as PX4 v1.16 sends it


def test_a_host_sends_each_vehicle_the_frames_it_would_build_alone():
    """The host's streams with the state's payloads made for every vehicle in one pass: byte
    for byte the frames each instance builds by itself, over two seconds of ticks in which
    one vehicle flies and its streams run at other rates than the others'."""

    def make() -> VehicleHost:
        cfgs = [
            InstanceConfig(
                i, i + 1, Ports.for_instance(i), QuadParams(estimator="ekf2"), (float(i), 0.0, 0.0)
            )
            for i in range(3)
        ]
        h = VehicleHost(cfgs)
        h.t = 3.0
        cm = h.instances[1].commander
        assert cm.arm(True, False, True, h.t) == Result.ACCEPTED
        assert cm.set_mode(TAKEOFF, h.t, h.fleet.pos_ned[1], 0.0) == Result.ACCEPTED
        streams = h.instances[1].link_streams["api"]
        streams.set_interval(mavlink2.MAVLINK_MSG_ID_ODOMETRY, 1e4, 0.0)  # 100 Hz
        return h

    batched, alone = make(), make()
    sent: list[tuple[int, bytes]] = []

    class Capture:
        def send(self, inst: object, data: bytes) -> None:
            sent.append((inst.row, data))  # type: ignore[attr-defined]

        def has_gcs(self, row: int) -> bool:
            return False

    batched.links = Capture()  # type: ignore[assignment]
    own: list[tuple[int, bytes]] = []
    for _ in range(200):  # commander ticks of 10 ms
        for h in (batched, alone):
            for _ in range(h.steps_per_tick):
                h.step_physics()
        batched._send_telemetry()
        for inst in alone.instances:
            due = inst.due_streams(alone.t)
            if due is not None:
                own += [(inst.row, f) for f in inst.stream_frames(due)["api"]]
    assert len(sent) > 500 and sent == own
    odometry_of = [row for row, f in sent if f[7] | f[8] << 8 == mavlink2.MAVLINK_MSG_ID_ODOMETRY]
    assert odometry_of.count(1) > 2 * odometry_of.count(0)  # 100 Hz against the default 30
