"""The awaited requests of a vehicle's MAVLink link: a COMMAND_LONG until its COMMAND_ACK, a
PARAM_REQUEST_READ until its PARAM_VALUE, each sent again TRY_S later while no reply comes,
RETRIES tries in all; and the streams the service asks for with them. The base of
gcs.run.link.VehicleLink, which sends and dispatches."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Sequence
from typing import Any

from gcs.mavlink.codec import mavlink2
from gcs.mavlink.px4_streams import UNUSED_STREAMS
from gcs.run.truth import ORIGIN_ID, TRUTH_ID, TRUTH_RATE_HZ

__all__ = ["RequestLink", "LinkError", "RETRIES", "TRY_S"]

TRY_S = 0.5
"""How long a try waits for its reply (MAVSDK's default). A reply that comes later still
answers: it resolves the next try, which waits for the same reply."""
RETRIES = 10
"""Tries of a command or a parameter read. Over a radio that loses 10 % each way a round trip
fails one time in five, and a start asks about 30 of them: five tries failed one start in about
70 (the CI radio test, twice; 30 x 0.2^5 = 1 %), ten fail one in 10^5 (30 x 0.2^10). A vehicle
that is not there is still known 5 s later."""


class LinkError(RuntimeError):
    pass


class RequestLink:
    """Requests to the vehicle ``sysid`` and the replies that resolve them; the subclass says
    how a message goes out (``_send``) and hands the replies to ``_command_ack`` and
    ``_param_value``."""

    name: str
    sysid: int
    mav: Any

    def __init__(self) -> None:
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._params: dict[str, asyncio.Future[float]] = {}

    def _send(self, msg: Any) -> None:
        raise NotImplementedError

    def cancel_requests(self) -> None:
        """Cancel what waits for a reply (the link is closing)."""
        futures: list[asyncio.Future[Any]] = [*self._acks.values(), *self._params.values()]
        for f in futures:
            if not f.done():
                f.cancel()

    def _command_ack(self, m: Any, now: float) -> None:
        f = self._acks.get(m.command)
        if f is not None and not f.done():
            f.set_result(int(m.result))

    def _param_value(self, m: Any, now: float) -> None:
        name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
        f = self._params.get(name.rstrip("\x00"))
        if f is not None and not f.done():
            f.set_result(float(m.param_value))

    async def _request(
        self,
        pending: dict[Any, asyncio.Future[Any]],
        key: Any,
        send: Callable[[int], Any],
        timeout: float,
        retries: int,
        what: str,
    ) -> Any:
        """Send ``send(attempt)`` until the reply registered under ``key`` arrives."""
        mark = self.traffic_mark()
        for attempt in range(retries):
            fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
            pending[key] = fut
            self._send(send(attempt))
            try:
                return await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                continue
            finally:
                pending.pop(key, None)
        meanwhile = self.traffic_since(mark)
        raise LinkError(
            f"{self.name}: {what} not answered ({retries} tries, {timeout:g} s each"
            + (f"; meanwhile {meanwhile})" if meanwhile else ")")
        )

    def traffic_mark(self) -> Any:
        """What has come in from the vehicle so far (for :meth:`traffic_since`)."""
        return None

    def traffic_since(self, mark: Any) -> str:
        """What came in from the vehicle since ``mark``, said in a few words: a vehicle that
        is silent, one whose replies are lost, and one whose frames are rejected differ."""
        return ""

    def _command_long(self, command: int, confirmation: int, *params: float) -> Any:
        """COMMAND_LONG to the vehicle, its unused parameters 0."""
        p = [*params] + [0.0] * (7 - len(params))
        return self.mav.command_long_encode(self.sysid, 1, command, confirmation, *p)

    async def command(
        self, command: int, *params: float, timeout: float = TRY_S, retries: int = RETRIES
    ) -> int:
        """COMMAND_LONG to the vehicle; the MAV_RESULT of its COMMAND_ACK."""
        return await self.command_with(command, lambda: params, timeout, retries)

    async def command_with(
        self,
        command: int,
        params: Callable[[], Sequence[float]],
        timeout: float = TRY_S,
        retries: int = RETRIES,
    ) -> int:
        """:meth:`command` with its parameters made anew for each try (a time "from now")."""
        return int(
            await self._request(
                self._acks,
                command,
                lambda attempt: self._command_long(command, attempt, *params()),
                timeout,
                retries,
                f"command {command}",
            )
        )

    async def read_param(self, name: str, timeout: float = TRY_S, retries: int = RETRIES) -> float:
        """PARAM_REQUEST_READ by name; the value of the PARAM_VALUE reply."""
        return float(
            await self._request(
                self._params,
                name,
                lambda _: self.mav.param_request_read_encode(self.sysid, 1, name.encode(), -1),
                timeout,
                retries,
                f"parameter {name}",
            )
        )

    def ask_for_odometry(self, hz: float = 30.0) -> None:
        """SET_MESSAGE_INTERVAL for ODOMETRY, not waited for: a link that does not stream it by
        itself (PX4's GCS or "normal" telemetry link, where the onboard link does), before
        configure_streams sets the rate the loop needs."""
        odometry = float(mavlink2.MAVLINK_MSG_ID_ODOMETRY)
        self._send(self._command_long(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, odometry, 1e6 / hz))

    async def configure_streams(self, odometry_hz: float) -> None:
        """ODOMETRY at ``odometry_hz``, and the streams of UNUSED_STREAMS off (on PX4 and
        vehicle-sim alike, SET_MESSAGE_INTERVAL -1 on this link only; a refusal is no error:
        such messages are dropped unparsed anyway)."""
        await self.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 331.0, 1e6 / odometry_hz)
        for msg_id in UNUSED_STREAMS:
            with contextlib.suppress(LinkError):
                await self.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), -1.0)

    async def ask_for_truth(self) -> None:
        """The simulated truth (HIL_STATE_QUATERNION) at TRUTH_RATE_HZ and the frame's origin
        it is placed by; a vehicle without either (a real one) refuses, which is no error."""
        for cmd, p1, p2 in (
            (mavlink2.MAV_CMD_REQUEST_MESSAGE, ORIGIN_ID, 0.0),
            (mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, TRUTH_ID, 1e6 / TRUTH_RATE_HZ),
        ):
            with contextlib.suppress(LinkError):
                await self.command(cmd, float(p1), p2)
