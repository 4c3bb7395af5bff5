"""gcs.run.vehicle_agent: each vehicle's start-up steps in a task of its own, on fake links and
a virtual clock (tests/inprocess.VirtualTimeLoop): a slow link costs its own vehicle's time,
and one vehicle's failure is said, with its name, while the others' steps go on."""

from __future__ import annotations

import asyncio
from typing import Any, cast

import numpy as np
import pytest

from gcs.run.errors import StartupError
from gcs.run.link import LinkError, VehicleLink
from gcs.run.startup import FleetSteps
from gcs.run.vehicle_agent import VehicleAgent
from tests.inprocess import VirtualTimeLoop


class FakeLink:
    """What a VehicleAgent asks of its link, each request taking ``slow[step]`` seconds."""

    def __init__(self, name: str, slow: dict[str, float], fail: str | None = None) -> None:
        self.name, self.slow, self.fail = name, slow, fail
        self.odometry_hz: float | None = None
        self.ready_to_arm: bool | None = True
        self.done: list[tuple[str, float]] = []
        self.rates_sent = 0

    async def _step(self, step: str) -> None:
        await asyncio.sleep(self.slow.get(step, 0.0))
        if step == self.fail:
            raise LinkError(f"{self.name}: {step} not answered (10 tries, 0.5 s each)")
        self.done.append((step, asyncio.get_running_loop().time()))

    async def check_firmware(self) -> None:
        await self._step("firmware")

    async def configure_streams(self, odometry_hz: float) -> None:
        await self._step("streams")

    async def ask_for_truth(self) -> None:
        await self._step("truth")

    async def read_param(self, name: str) -> float:
        await self._step(name)
        return {"MPC_THR_HOVER": 0.5, "COM_OF_LOSS_T": 1.0}[name]

    def send_rates(self, rates: Any, thrust: float) -> None:
        self.rates_sent += 1


def prepare(links: list[FakeLink]) -> tuple[Any, float, list[FakeLink]]:
    """FleetSteps.prepare of these links' agents on a virtual clock: (what it returned or the
    error it raised, the virtual time it took, the links)."""
    loop = VirtualTimeLoop()
    agents = [VehicleAgent(cast(VehicleLink, lk), loop.time) for lk in links]
    steps = FleetSteps(agents, [], cast(Any, None), loop.time)

    async def run() -> Any:
        try:
            return await steps.prepare(100.0, True, 30.0)
        except StartupError as exc:
            return exc
        finally:
            await steps.idle.stop()

    try:
        got = loop.run_until_complete(run())
    finally:
        loop.close()
    return got, loop.now, links


def test_a_slow_link_costs_its_own_vehicles_time_not_the_others():
    """A's firmware check and B's parameter reads each take 2 s (a lossy radio's retries):
    each vehicle's steps run on in order, so the fleet is prepared in 2 s, not 2 + 2 as with a
    barrier after every step; C, on a good link, is through at once."""
    a = FakeLink("A", {"firmware": 2.0})
    b = FakeLink("B", {"MPC_THR_HOVER": 1.0, "COM_OF_LOSS_T": 1.0})
    c = FakeLink("C", {})
    got, took, _ = prepare([a, b, c])
    assert [(p.hover_throttle, p.offboard_loss_s) for p in got] == [(0.5, 1.0)] * 3
    assert took == pytest.approx(2.0, abs=0.01)
    assert [s for s, _ in b.done] == [
        "firmware",
        "streams",
        "truth",
        "MPC_THR_HOVER",
        "COM_OF_LOSS_T",
    ]
    assert dict(c.done)["COM_OF_LOSS_T"] < 0.01  # C did not wait for A's firmware
    assert dict(b.done)["streams"] < 0.01  # nor B for it
    assert a.rates_sent > 50 and c.rates_sent == a.rates_sent  # zero-rate setpoints throughout


def test_one_vehicles_failure_is_one_line_with_its_name_and_the_others_finish():
    a = FakeLink("A", {})
    b = FakeLink("B", {"streams": 1.0}, fail="MPC_THR_HOVER")
    got, took, _ = prepare([a, b])
    assert isinstance(got, StartupError)
    assert str(got) == "B: MPC_THR_HOVER not answered (10 tries, 0.5 s each)"
    assert [s for s, _ in a.done][-1] == "COM_OF_LOSS_T"  # A went through all of its steps
    assert took == pytest.approx(1.0, abs=0.01)


def test_a_vehicle_whose_pre_arm_checks_never_pass_is_named_after_its_timeout():
    a, b = FakeLink("A", {}), FakeLink("B", {})
    b.ready_to_arm = False
    loop = VirtualTimeLoop()
    agent = VehicleAgent(cast(VehicleLink, b), loop.time)
    with pytest.raises(StartupError, match="^B: pre-arm checks not passed within 30 s$"):
        loop.run_until_complete(agent.prepare(100.0, False, 30.0))
    assert loop.now == pytest.approx(30.0, abs=0.2)
    loop.close()
    a.ready_to_arm = None  # reports none (no SYS_STATUS): ready once it has been silent 3 s
    got, took, _ = prepare([a])
    assert took == pytest.approx(3.0, abs=0.2) and np.isclose(got[0].hover_throttle, 0.5)
