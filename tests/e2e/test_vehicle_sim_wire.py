"""vehicle-sim as a real separate process on loopback UDP, driven by a plain MAVLink client:
PX4 heartbeat and command semantics, parameters, stream rates, the offboard-loss failsafe, and
a fuzz run of 10,000 hostile datagrams after which the vehicle still flies."""

from __future__ import annotations

import random
import re
import time

import pytest
from pymavlink.dialects.v20 import common as m2

from tests.helpers import NO_FLIGHT, REALTIME_B, mutate
from tests.mavclient import GroundLink, vehicle_sim
from vehicle_sim.model import QuadParams
from vehicle_sim.px4.params import ParamTable

pytestmark = [pytest.mark.slow]  # real processes (pyproject.toml)

OFFBOARD = 6


def main_mode(hb) -> int:
    return (hb.custom_mode >> 16) & 0xFF


def start_offboard_climb(g: GroundLink, thrust: float = 0.56) -> None:
    g.wait_ready_to_arm()
    assert g.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m2.MAV_RESULT_ACCEPTED
    for _ in range(10):
        g.rates(0, 0, 0, thrust)
        g.poll(0.02)
    assert g.command(m2.MAV_CMD_DO_SET_MODE, 1, OFFBOARD, 0) == m2.MAV_RESULT_ACCEPTED


def stream(g: GroundLink, seconds: float, thrust: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        g.rates(0, 0, 0, thrust)
        g.poll(0.02)


@REALTIME_B
def test_px4_heartbeat_commands_params_and_streams():
    with vehicle_sim("--instance", "3", "--sysid", "4") as (proc, vp, gp):
        g = GroundLink(gp[0], vp[0])
        try:
            hb = g.wait_for("HEARTBEAT", 10)
            assert hb.get_srcSystem() == 4 and hb.get_srcComponent() == 1
            assert hb.type == m2.MAV_TYPE_QUADROTOR and hb.autopilot == m2.MAV_AUTOPILOT_PX4
            assert hb.base_mode & 1 and not hb.base_mode & 128  # custom mode, disarmed
            assert main_mode(hb) == 4 and hb.custom_mode >> 24 == 3  # AUTO.LOITER (Hold)
            assert hb.system_status == m2.MAV_STATE_STANDBY
            assert g.wait_for("EXTENDED_SYS_STATE").landed_state == m2.MAV_LANDED_STATE_ON_GROUND
            # commands are answered with PX4's results, addressed to the sender
            c = m2.MAV_CMD_DO_SET_MODE
            # disarmed, OFFBOARD is accepted even without setpoints (PX4 v1.16), and shows in the
            # heartbeat; its pre-arm checks then fail (no offboard signal)
            assert g.command(c, 1, OFFBOARD, 0, target=4) == m2.MAV_RESULT_ACCEPTED
            assert main_mode(g.wait_for("HEARTBEAT", 3, lambda m: main_mode(m) == OFFBOARD))
            assert g.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=4) == 1
            assert g.command(c, 1, 4, 3, target=4) == m2.MAV_RESULT_ACCEPTED  # back to Hold
            assert g.command(m2.MAV_CMD_DO_REPOSITION, target=4) == m2.MAV_RESULT_UNSUPPORTED
            ack = None
            g.send(
                g.mav.command_long_encode(
                    9, 1, m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                )
            )
            for m in g.poll(0.5):
                if m.get_type() == "COMMAND_ACK":
                    ack = m
            assert ack is None  # a command for sysid 9 is ignored
            # arming before the pre-arm checks pass (EKF2 aligning) is refused, as on PX4
            assert g.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=4) == 1
            g.wait_ready_to_arm()
            assert g.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=4) == m2.MAV_RESULT_ACCEPTED
            hb = g.wait_for("HEARTBEAT", 3, lambda m: m.base_mode & 128)
            assert hb.system_status == m2.MAV_STATE_ACTIVE
            ack_to = g.last["COMMAND_ACK"]
            assert ack_to.target_system == 255 and ack_to.target_component == 190
            # REQUEST_MESSAGE
            assert g.command(m2.MAV_CMD_REQUEST_MESSAGE, 148, target=4) == m2.MAV_RESULT_ACCEPTED
            av = g.wait_for("AUTOPILOT_VERSION", 2)
            assert av.capabilities & m2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            assert g.command(m2.MAV_CMD_REQUEST_MESSAGE, 242, target=4) == m2.MAV_RESULT_ACCEPTED
            g.wait_for("HOME_POSITION", 2)
            # SET_MESSAGE_INTERVAL: LOCAL_POSITION_NED to 10 Hz
            assert g.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 100_000, target=4) == 0
            g.poll(0.3)
            n = sum(m.get_type() == "LOCAL_POSITION_NED" for m in g.poll(2.0))
            assert 15 <= n <= 25, n
            # parameters
            g.send(g.mav.param_request_list_encode(4, 1))
            params = {m.param_id: m for m in g.poll(1.0) if m.get_type() == "PARAM_VALUE"}
            for name in ("MPC_THR_HOVER", "COM_OF_LOSS_T", "SIH_MASS", "SIH_T_MAX"):
                assert name in params
            # PX4's default, not the 9.80665 / 20 = 0.490 that SIH's vehicle needs (as on PX4)
            assert abs(params["MPC_THR_HOVER"].param_value - 0.5) < 1e-6
            assert params["SIH_MASS"].param_count == len(params)
            g.pending.clear()
            g.send(g.mav.param_set_encode(4, 1, b"COM_OF_LOSS_T", 0.7, m2.MAV_PARAM_TYPE_REAL32))
            pv = g.wait_for("PARAM_VALUE", 2, lambda m: m.param_id == "COM_OF_LOSS_T")
            assert abs(pv.param_value - 0.7) < 1e-6
            g.send(g.mav.param_set_encode(4, 1, b"SIH_MASS", 3.0, m2.MAV_PARAM_TYPE_REAL32))
            pv = g.wait_for("PARAM_VALUE", 2, lambda m: m.param_id == "SIH_MASS")
            assert pv.param_value == 1.0  # read-only: answered with the unchanged value
            g.send(g.mav.param_request_read_encode(4, 1, b"", 0))
            assert g.wait_for("PARAM_VALUE", 2).param_index == 0
            # TIMESYNC
            g.send(g.mav.timesync_encode(0, 123456789))
            ts = g.wait_for("TIMESYNC", 2)
            assert ts.ts1 == 123456789 and ts.tc1 > 0
            # telemetry rates: ODOMETRY at PX4's onboard default of 30 Hz, and asked for 400 Hz
            # at most at EKF2's 100 Hz (accepted, as PX4 does)
            n_odo = sum(m.get_type() == "ODOMETRY" for m in g.poll(1.0))
            assert 22 <= n_odo <= 38, n_odo
            assert g.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 2500, target=4) == 0
            g.poll(0.2)
            n_odo = sum(m.get_type() == "ODOMETRY" for m in g.poll(1.0))
            assert 80 <= n_odo <= 110, n_odo
        finally:
            g.close()


@REALTIME_B
def test_pymavlinks_ground_counts_no_loss_on_each_link():
    """Each link numbers its frames 0..255 and round again, as PX4's channels do: pymavlink's
    mavutil (what MAVProxy's link statistics read) counts the API link's and the GCS link's
    telemetry, and no frame as lost; a COMMAND_ACK on the API link takes the next number."""
    from pymavlink import mavutil

    from gcs.netutil import free_port_block

    gcs_vehicle = free_port_block(2)
    gcs_ground = gcs_vehicle + 1
    extra = ("--gcs-bind-port", str(gcs_vehicle), "--gcs-remote-port", str(gcs_ground))
    with vehicle_sim(*extra) as (proc, vp, gp):
        api = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gp[0]}", source_system=255)
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_ground}", source_system=254)
        try:

            def drain(seconds: float, until: str | None = None) -> set[str]:
                """Both links read side by side (a socket left unread overflows in a second),
                for ``seconds`` or until a message of type ``until`` has come."""
                seen, end = set(), time.monotonic() + seconds
                while time.monotonic() < end and until not in seen:
                    for conn in (api, gcs):
                        while (m := conn.recv_match(blocking=False)) is not None:
                            seen.add(m.get_type())
                    time.sleep(0.002)
                return seen

            # the simulator's start-up first (it has taken over 3 s on a busy CI machine)
            assert "HEARTBEAT" in drain(15.0, until="HEARTBEAT"), proc.poll()
            assert "HEARTBEAT" in drain(2.0)  # then the streams counted over seconds
            api.mav.command_long_send(1, 1, m2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
            assert "COMMAND_ACK" in drain(1.0)
            for conn in (api, gcs):
                assert conn.mav_count > 150, conn.mav_count
                assert conn.mav_loss == 0, (conn.mav_loss, conn.mav_count)
        finally:
            api.close()
            gcs.close()


@REALTIME_B
def test_offboard_climb_then_loss_failsafe_within_timeout():
    with vehicle_sim() as (proc, vp, gp):
        g = GroundLink(gp[0], vp[0])
        try:
            g.wait_for("HEARTBEAT", 10)
            start_offboard_climb(g)
            stream(g, 2.0, 0.56)
            lpn = g.last["LOCAL_POSITION_NED"]
            assert lpn.z < -0.3 and lpn.vz < 0  # climbing (NED: up is negative)
            assert g.last["EXTENDED_SYS_STATE"].landed_state == m2.MAV_LANDED_STATE_IN_AIR
            assert main_mode(g.last["HEARTBEAT"]) == OFFBOARD
            g.pending.clear()  # only heartbeats after the last setpoint count
            t_last = time.monotonic()
            g.rates(0, 0, 0, 0.5)  # the last setpoint
            hb = g.wait_for("HEARTBEAT", 3, lambda m: main_mode(m) != OFFBOARD)
            dt = time.monotonic() - t_last
            assert main_mode(hb) == 4 and hb.custom_mode >> 24 == 3  # Hold
            # not before the timeout, seen from here; how long after it, this process's own
            # scheduling adds to (1.26 s once in CI): the vehicle's own account says
            assert dt >= 0.8, f"left offboard {dt:.3f} s after the last setpoint"
            # it holds: vertical speed comes down
            g.poll(4.0)
            assert abs(g.last["LOCAL_POSITION_NED"].vz) < 0.6
        finally:
            g.close()
        proc.terminate()
        report = proc.communicate(timeout=10)[1]
    gap = re.search(r"failsafe: no setpoint for ([0-9.]+) s", report)
    assert gap is not None, report
    # COM_OF_LOSS_T 1 s, checked at the commander's 100 Hz ticks
    assert 1.0 < float(gap.group(1)) <= 1.0 + 0.05, report


def read_param(g: GroundLink, name: str) -> float:
    g.pending.clear()
    g.send(g.mav.param_request_read_encode(1, 1, name.encode(), -1))
    return float(g.wait_for("PARAM_VALUE", 2, lambda m: m.param_id == name).param_value)


WRITABLE = [n for n, sp in ParamTable(QuadParams()).specs.items() if sp.writable]


@REALTIME_B
def test_fuzz_10000_datagrams_then_fly_normally():
    with vehicle_sim() as (proc, vp, gp):
        g = GroundLink(gp[0], vp[0])
        try:
            g.wait_for("HEARTBEAT", 10)
            mav = g.mav
            nan = float("nan")
            valid = [
                mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], nan, 0, 0, 0.5).pack(
                    mav
                ),
                mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 1e9, -1e9, 0, 7.0).pack(
                    mav
                ),
                mav.set_attitude_target_encode(0, 1, 1, 3, [0, 0, 0, 0], 0, 0, 0, 0.5).pack(mav),
                mav.command_long_encode(1, 1, 400, 0, nan, 0, 0, 0, 0, 0, 0).pack(mav),
                mav.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0).pack(mav),
                mav.command_long_encode(1, 1, 511, 0, 331, 10, 0, 0, 0, 0, 0).pack(mav),
                mav.command_long_encode(1, 1, 9999, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
                mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", nan, 9).pack(mav),
                mav.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1, 9).pack(mav),
                mav.param_request_read_encode(1, 1, b"", 999).pack(mav),
                mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav),
                mav.gps_raw_int_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
            ]
            before = {name: read_param(g, name) for name in WRITABLE}
            rng = random.Random(1234)
            for k in range(10_000):
                g.send_raw(mutate(rng, valid))
                if k % 200 == 0:
                    g.poll(0.005)
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            g.wait_for("HEARTBEAT", 3)
            # A mutated datagram whose CRC happens to match (about 1 in 65,536) is a real
            # command: it may have armed, flown or set a parameter, as it would on PX4. Put the
            # vehicle back as an operator would (force-disarm, parameters as they were) ...
            g.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
            for name, value in before.items():
                g.pending.clear()
                g.send(g.mav.param_set_encode(1, 1, name.encode(), value, 9))
                g.wait_for("PARAM_VALUE", 2, lambda m, n=name: m.param_id == n)
            # (a mutation may have left it in OFFBOARD, which PX4 accepts while disarmed)
            assert g.command(m2.MAV_CMD_DO_SET_MODE, 1, 4, 3) == m2.MAV_RESULT_ACCEPTED
            # ... and it flies normally afterwards
            g.wait_ready_to_arm()
            assert g.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m2.MAV_RESULT_ACCEPTED
            for _ in range(10):
                g.rates(0, 0, 0, 0.56)
                g.poll(0.02)
            assert g.command(m2.MAV_CMD_DO_SET_MODE, 1, OFFBOARD, 0) == m2.MAV_RESULT_ACCEPTED
            stream(g, 2.0, 0.56)
            assert g.last["LOCAL_POSITION_NED"].z < -0.3
            assert main_mode(g.last["HEARTBEAT"]) == OFFBOARD
        finally:
            g.close()
        proc.terminate()
        _, err = proc.communicate(timeout=10)
        assert "rejected" in err
        assert "bad CRC" in err and "malformed datagram" in err and "non-finite setpoint" in err
        assert "Traceback" not in err


@REALTIME_B
def test_takeoff_hold_and_land_work_on_their_own():
    # the true state on the wire: the landing is checked to the centimetre, which EKF2's
    # ~6 cm of position error (the default estimator model) would hide
    with vehicle_sim("--autopilot", "first_order", "--estimator", "truth") as (proc, vp, gp):
        g = GroundLink(gp[0], vp[0])
        try:
            g.wait_for("HEARTBEAT", 10)
            g.wait_ready_to_arm()
            assert g.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            assert g.command(m2.MAV_CMD_DO_SET_MODE, 1, 4, 2) == 0  # AUTO.TAKEOFF
            # it boots in AUTO.LOITER, as PX4 does: a heartbeat sent before the switch says
            # Hold and armed too, so first the take-off itself
            g.wait_for("HEARTBEAT", 5, lambda m: m.custom_mode >> 24 == 2)
            # climbs to MIS_TAKEOFF_ALT (2.5 m) and switches to Hold by itself
            hb = g.wait_for(
                "HEARTBEAT", 15, lambda m: m.custom_mode >> 24 == 3 and m.base_mode & 128
            )
            assert main_mode(hb) == 4
            g.poll(1.0)
            assert abs(g.last["LOCAL_POSITION_NED"].z + 2.5) < 0.2
            assert g.command(m2.MAV_CMD_NAV_LAND) == 0
            g.wait_for(
                "EXTENDED_SYS_STATE", 15, lambda m: m.landed_state == m2.MAV_LANDED_STATE_ON_GROUND
            )
            hb = g.wait_for("HEARTBEAT", 5, lambda m: not m.base_mode & 128)  # auto-disarmed
            assert abs(g.last["LOCAL_POSITION_NED"].z) < 0.05
        finally:
            g.close()


@NO_FLIGHT
def test_sigint_shuts_down_cleanly_with_a_report():
    import signal

    with vehicle_sim() as (proc, vp, gp):
        g = GroundLink(gp[0], vp[0])
        try:
            g.wait_for("HEARTBEAT", 10)
            g.send_raw(b"not mavlink")
            g.poll(0.2)
        finally:
            g.close()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 0
        assert "physics:" in err and "malformed datagram" in err and "Traceback" not in err


@NO_FLIGHT
def test_bad_flags_and_files_exit_2_with_one_line(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "v.toml"
    bad.write_text('[vehicle]\nautopilot = "px5"\n')
    for args, expected in [
        (["--count", "0"], "vehicle-sim: --count: must be 1..254 (got 0)"),
        (["--physics-hz", "100"], "vehicle-sim: --physics-hz: must be 200..5000 (got 100)"),
        (["--config", str(bad)], f"vehicle-sim: {bad}: vehicle.autopilot: must be one of"),
        (["--config", str(tmp_path / "none.toml")], "no such file"),
    ]:
        r = subprocess.run(
            [sys.executable, "-m", "vehicle_sim", *args], capture_output=True, text=True, timeout=30
        )
        assert r.returncode == 2, (args, r.stderr)
        assert expected in r.stderr and r.stderr.count("\n") == 1, r.stderr
