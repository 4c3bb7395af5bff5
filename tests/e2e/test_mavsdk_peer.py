"""MAVSDK, a MAVLink client we did not write, flies a vehicle-sim instance the way it flies PX4:
it sees a PX4 autopilot, reads position and attitude, arms, starts offboard with an attitude
rate and a climbing thrust, sees the vehicle climb, stops offboard and sees it hold."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

import pytest

from tests.helpers import NO_FLIGHT, REALTIME_B
from tests.mavclient import vehicle_sim

pytestmark = [pytest.mark.slow]  # real processes (pyproject.toml)

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")


async def _first(gen, timeout: float = 5.0):
    async def get():
        async for item in gen:
            return item
        return None

    return await asyncio.wait_for(get(), timeout)


async def _until(gen, pred, timeout: float = 5.0):
    """The first item of a subscription that satisfies ``pred`` (the first one may be stale)."""

    async def get():
        async for item in gen:
            if pred(item):
                return item
        return None

    try:
        return await asyncio.wait_for(get(), timeout)
    except TimeoutError:
        return None


@contextlib.asynccontextmanager
async def first_autopilot(port: int) -> AsyncIterator[Any]:
    """A MAVSDK ground station listening on ``port``, and the first autopilot it hears."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None, f"MAVSDK found no autopilot on udp {port}"
        yield system


async def fly(ground_port: int) -> dict:
    from mavsdk.asyncio import Autopilot
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import AttitudeRate

    out: dict = {}
    async with first_autopilot(ground_port) as system:
        out["autopilot"] = await system.autopilot_type()
        out["autopilot_is_px4"] = out["autopilot"] == Autopilot.PX4
        telemetry = TelemetryAsync(system)
        action = ActionAsync(system)
        offboard = OffboardAsync(system)
        pv = await _first(telemetry.subscribe_position_velocity_ned())
        att = await _first(telemetry.subscribe_attitude_quaternion())
        out["start_down_m"] = pv.position.down_m
        out["attitude_w"] = att.w
        # MAVSDK reads SYS_STATUS's pre-arm bit as is_armable: wait for it, as for PX4's EKF2
        health = await _until(telemetry.subscribe_health(), lambda h: h.is_armable, 15.0)
        out["armable"] = health is not None
        await action.arm()
        out["armed"] = await _until(telemetry.subscribe_armed(), lambda a: a is True)
        await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.56))
        await offboard.start()
        await asyncio.sleep(2.5)
        pv = await _first(telemetry.subscribe_position_velocity_ned())
        out["climb_down_m"] = pv.position.down_m
        out["climb_vel_down"] = pv.velocity.down_m_s
        out["mode_in_offboard"] = (await _first(telemetry.subscribe_flight_mode())).name
        await offboard.stop()
        await asyncio.sleep(3.0)
        out["mode_after_stop"] = (await _first(telemetry.subscribe_flight_mode())).name
        pv = await _first(telemetry.subscribe_position_velocity_ned())
        out["hold_vel_down"] = pv.velocity.down_m_s
    return out


@pytest.mark.timeout(120)
@REALTIME_B
def test_mavsdk_arms_flies_offboard_and_sees_hold():
    with vehicle_sim() as (proc, vp, gp):
        r = asyncio.run(fly(gp[0]))
    assert r["autopilot_is_px4"], r
    # on the ground at the origin, as an EKF2-like estimate sees it (a few cm off, as on PX4)
    assert abs(r["start_down_m"]) < 0.25 and abs(r["attitude_w"] - 1.0) < 1e-3
    assert r["armable"] and r["armed"] is True
    assert r["mode_in_offboard"] == "OFFBOARD", r
    assert r["climb_down_m"] < -0.5 and r["climb_vel_down"] < 0.0, r  # climbing: down < 0
    assert r["mode_after_stop"] == "HOLD", r
    assert abs(r["hold_vel_down"]) < 1.5, r


async def read_over_the_gcs_link(gcs_port: int) -> dict:
    """What QGroundControl does first: hear the vehicle on 14550 (here a free port), read its
    mode, attitude and position and a parameter."""
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    out: dict = {}
    async with first_autopilot(gcs_port) as system:
        telemetry = TelemetryAsync(system)
        out["mode"] = (await _first(telemetry.subscribe_flight_mode())).name
        out["position"] = await _first(telemetry.subscribe_position())
        out["attitude"] = await _first(telemetry.subscribe_attitude_euler())
        out["hover"] = await ParamAsync(system).get_param_float("MPC_THR_HOVER")
    return out


@pytest.mark.timeout(120)
@NO_FLIGHT
def test_mavsdk_reads_the_vehicle_over_its_gcs_link_as_qgroundcontrol_would():
    from gcs.netutil import free_port_block

    gcs_bind, gcs_remote = free_port_block(1), free_port_block(1)
    args = ("--gcs-bind-port", str(gcs_bind), "--gcs-remote-port", str(gcs_remote))
    with vehicle_sim(*args) as (proc, vp, gp):
        r = asyncio.run(read_over_the_gcs_link(gcs_remote))
    assert r["mode"] == "HOLD", r
    # SIH's home (47.397742 N, 8.545594 E, 489.4 m): the local origin on QGroundControl's map
    assert abs(r["position"].latitude_deg - 47.397742) < 1e-5
    assert abs(r["position"].longitude_deg - 8.545594) < 1e-5
    assert abs(r["attitude"].roll_deg) < 1.0 and abs(r["attitude"].pitch_deg) < 1.0
    assert r["hover"] == pytest.approx(0.5)
