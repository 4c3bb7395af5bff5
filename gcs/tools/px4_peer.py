"""``gcs bench px4 DIR``: the TCPF path-following law against PX4's own position controller,
side by side on PX4 SIH, the same x_d(t), in one run.

Two PX4 SITL SIH instances fly at the same time (so that they share the machine's load):

* instance 0 is flown by ``gcs run``'s service with this project's law, one vehicle, the clock
  baseline (gamma = t, so that it flies exactly x_d(t));
* instance 1 is flown by PX4's multicopter position controller in OFFBOARD, fed
  SET_POSITION_TARGET_LOCAL_NED at 50 Hz with the same x_d(t) and, by default, its velocity
  and acceleration as feedforward (type_mask 2048, "full feedforward"; ``position_only``:
  2552).

Both start hovering at the path's start, and both errors are taken against each vehicle's own
ODOMETRY (EKF2's estimate), over the path's duration, as RMS and max of |x_d(t) - x|. The
figures are printed; nothing is asserted here (these machines are shared and noisy).
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gcs.fleet.plan import FlightPlan, build_plan
from gcs.flightlog import read_log
from gcs.frames import enu_to_ned, yaw_enu_to_ned
from gcs.mavlink.codec import mavlink2
from gcs.mavlink.px4_modes import AutoSubMode, MainMode
from gcs.mission import Mission, load_mission
from gcs.run.link import VehicleLink
from gcs.run.link_hub import LinkHub
from gcs.run.ports import Ports
from gcs.run.px4_sitl import spawn_px4
from gcs.run.service import RunOptions, run_mission

__all__ = ["PeerResult", "run_px4_peer"]

SETPOINT_HZ = 50.0
FULL_FEEDFORWARD = 2048  # position, velocity, acceleration and yaw; yaw rate ignored
POSITION_ONLY = 2552  # velocity and acceleration ignored as well
CLIMB_S, SETTLE_S = 4.0, 4.0


@dataclass(frozen=True)
class PeerResult:
    ours_rms_m: float
    ours_max_m: float
    px4_rms_m: float
    px4_max_m: float
    type_mask: int

    @property
    def ratio(self) -> float:
        """Ours over PX4's RMS error (< 0.5: at most half)."""
        return self.ours_rms_m / self.px4_rms_m


def _one_vehicle(m: Mission, name: str, instance: int) -> Mission:
    """The mission's vehicle ``name`` alone, starting below its path start, on the clock."""
    v = next(v for v in m.vehicles if v.name == name)
    plan = build_plan(m)
    start = plan.paths.start_points()[m.names.index(name)]
    v = dataclasses.replace(v, instance=instance, initial_position_m=(start[0], start[1], 0.0))
    return dataclasses.replace(
        m,
        vehicles=(v,),
        coordination=dataclasses.replace(m.coordination, mode="clock"),
        network=dataclasses.replace(m.network, links=(), dropouts=(), session_outages=()),
        disturbances=(),
    )


async def _wait_ready(link: VehicleLink, seconds: float = 60.0) -> None:
    """Until the PX4 instance streams ODOMETRY and passes its pre-arm checks."""
    end = time.monotonic() + seconds
    while link.odometry is None or not link.ready_to_arm:
        if time.monotonic() > end:
            raise RuntimeError("PX4 instance for the peer run did not become ready")
        link.send_heartbeat()
        await asyncio.sleep(0.1)


Send = Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]], None]
"""A position setpoint with its velocity and acceleration (NED)."""


async def _hold_at(
    send: Send, p_of_t: Callable[[float], NDArray[np.float64]], seconds: float
) -> None:
    """Position setpoints p_of_t(s) at rest for ``seconds`` (s from now)."""
    t0 = time.monotonic()
    while (s := time.monotonic() - t0) < seconds:
        send(p_of_t(s), np.zeros(3), np.zeros(3))
        await asyncio.sleep(1.0 / SETPOINT_HZ)


async def _follow(
    link: VehicleLink, plan: FlightPlan, origin: NDArray[np.float64], send: Send
) -> list[float]:
    """x_d(t) and its first two derivatives as setpoints, in PX4's frame; |x - x_d| at each."""
    errors = []
    t0 = time.monotonic()
    while (t := time.monotonic() - t0) < plan.paths.duration_s:
        ref = plan.paths.evaluate(np.array([t]))
        x_d = enu_to_ned(ref.x_d[0]) - origin
        send(x_d, enu_to_ned(ref.x_d1[0]), enu_to_ned(ref.x_d2[0]))
        odo = link.odometry
        assert odo is not None
        errors.append(float(np.linalg.norm(x_d - odo.pos_ned)))
        await asyncio.sleep(1.0 / SETPOINT_HZ)
    return errors


async def _land(link: VehicleLink, seconds: float = 20.0) -> None:
    await link.command(
        mavlink2.MAV_CMD_DO_SET_MODE, 1.0, float(MainMode.AUTO), float(AutoSubMode.LAND)
    )
    end = time.monotonic() + seconds
    while not link.landed and time.monotonic() < end:
        link.send_heartbeat()
        await asyncio.sleep(0.2)


async def _fly_px4_controller(
    build: Path, m: Mission, out: Path, type_mask: int
) -> tuple[float, float]:
    """PX4's position controller along the mission's only vehicle's x_d(t)."""
    v = m.vehicles[0]
    plan = build_plan(m)
    procs, _ = await spawn_px4(build, [v], out)
    link = VehicleLink(v.name, v.instance + 1, Ports().endpoint(v.instance))
    hub = LinkHub([link])
    await hub.open()
    try:
        await _wait_ready(link)
        await link.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 331.0, 1e4)
        assert link.odometry is not None
        origin = enu_to_ned(np.array(v.initial_position_m)) - link.odometry.pos_ned
        yaw = float(yaw_enu_to_ned(math.radians(m.mission.heading_deg)))
        start = enu_to_ned(plan.paths.start_points()[0]) - origin
        ground = link.odometry.pos_ned.copy()

        def send(p: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:
            link.send_position_target(p, vel, acc, yaw, type_mask)

        await _hold_at(send, lambda s: ground, 1.0)
        await link.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        await link.command(mavlink2.MAV_CMD_DO_SET_MODE, 1.0, float(MainMode.OFFBOARD), 0.0)
        await _hold_at(send, lambda s: ground + (start - ground) * min(1.0, s / CLIMB_S), CLIMB_S)
        await _hold_at(send, lambda s: start, SETTLE_S)
        e = np.array(await _follow(link, plan, origin, send))
        await _hold_at(send, lambda s: enu_to_ned(plan.paths.end_points()[0]) - origin, 2.0)
        await _land(link)
        return float(np.sqrt(np.mean(e**2))), float(e.max())
    finally:
        hub.close()
        for p in procs:
            if p.returncode is None:
                p.terminate()
        for p in procs:
            await p.wait()


async def _both(build: Path, m: Mission, vehicle: str, out: Path, type_mask: int) -> PeerResult:
    ours_m = _one_vehicle(m, vehicle, 0)
    peer_m = _one_vehicle(m, vehicle, 1)
    opt = RunOptions(out_dir=out / "ours", px4_dir=build, progress=None)
    summary, (px4_rms, px4_max) = await asyncio.gather(
        run_mission(ours_m, opt), _fly_px4_controller(build, peer_m, out / "peer", type_mask)
    )
    if summary["status"] not in ("completed", "degraded"):  # degraded: flown, a limit crossed
        raise RuntimeError(f"the law's flight on PX4 did not complete: {summary.get('reason')}")
    log = read_log(out / "ours" / "log.csv")
    c = (log.phase[:, 0] == "coordinated") & (log.t <= m.mission.duration_s)
    ex = np.linalg.norm(log.vec("ex")[c, 0], axis=1)
    return PeerResult(float(np.sqrt(np.mean(ex**2))), float(ex.max()), px4_rms, px4_max, type_mask)


def run_px4_peer(
    build: Path, mission_path: Path, vehicle: str = "A", position_only: bool = False
) -> PeerResult:
    m = load_mission(mission_path)
    mask = POSITION_ONLY if position_only else FULL_FEEDFORWARD
    with tempfile.TemporaryDirectory() as d:
        return asyncio.run(_both(build, m, vehicle, Path(d), mask))
