"""``gcs fleet discover``: the vehicles heard on MAVLink endpoints, and a fleet file for them.

It listens on each endpoint (a ground's ``udpin://0.0.0.0:14550``, where PX4 on WiFi and every
SITL's GCS link send; a radio's serial port; a TCP server) for a while. For each system whose
HEARTBEAT is a vehicle's (not a ground station's), it asks for AUTOPILOT_VERSION
(MAV_CMD_REQUEST_MESSAGE) and keeps what else it says: its mode, its local position, its
battery. It only listens and asks; it changes nothing on a vehicle.
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass, field
from typing import Any

from gcs.mavlink.channel import Channel, open_channel
from gcs.mavlink.codec import DatagramParser, ErrorCounter, mavlink2, new_mav
from gcs.mavlink.conventions import AUTOPILOT_IDS, autopilot_name, firmware_text
from gcs.mavlink.endpoint import Endpoint
from gcs.mavlink.px4_modes import decode_custom_mode

__all__ = ["Heard", "discover", "format_heard", "fleet_toml"]

GROUND_TYPES = {mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER}
ASK_EVERY_S = 1.0


@dataclass
class Heard:
    sysid: int
    endpoint: Endpoint
    source: Any
    autopilot: int = 0
    vehicle_type: int = 0
    base_mode: int = 0
    custom_mode: int = 0
    firmware: str | None = None
    position_ned: tuple[float, float, float] | None = None
    battery_pct: int | None = None
    messages: int = 0
    asked_at: float = field(default=-1e9, repr=False)

    @property
    def autopilot_name(self) -> str:
        return autopilot_name(self.autopilot) or f"MAV_AUTOPILOT {self.autopilot}"

    @property
    def mode(self) -> str:
        if self.autopilot != AUTOPILOT_IDS["px4"]:
            return f"custom {self.custom_mode}"
        armed = "armed" if self.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
        return f"{decode_custom_mode(self.custom_mode).name}, {armed}"


class _Listener:
    def __init__(self, clock: Any) -> None:
        self.clock = clock
        self.heard: dict[tuple[str, int], Heard] = {}
        self.mav = new_mav(255, 190)
        self.errors = ErrorCounter("gcs fleet discover", quiet=frozenset({"unknown message"}))

    def receiver(self, endpoint: Endpoint, holder: list[Channel]) -> Any:
        parser = DatagramParser(new_mav(255, 190), self.errors)

        def on_frame(data: bytes, source: Any) -> None:
            for msg in parser.parse(data):
                self._message(endpoint, holder[0] if holder else None, msg, source)

        return on_frame

    def _message(self, ep: Endpoint, ch: Channel | None, msg: Any, source: Any) -> None:
        sysid = msg.get_srcSystem()
        key = (str(ep), sysid)
        h = self.heard.get(key)
        kind = msg.get_type()
        if h is None:
            if kind != "HEARTBEAT" or msg.type in GROUND_TYPES or msg.get_srcComponent() != 1:
                return
            h = self.heard[key] = Heard(sysid, ep, source)
        h.messages += 1
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            h.autopilot, h.vehicle_type = msg.autopilot, msg.type
            h.base_mode, h.custom_mode = msg.base_mode, msg.custom_mode
            if ch is not None:
                ch.learn(sysid, source)
                if h.firmware is None and self.clock() - h.asked_at > ASK_EVERY_S:
                    h.asked_at = self.clock()
                    ask = self.mav.command_long_encode(
                        sysid,
                        1,
                        mavlink2.MAV_CMD_REQUEST_MESSAGE,
                        0,
                        mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                        0,
                        0,
                        0,
                        0,
                        0,
                        0,
                    )
                    ch.send(ask.pack(self.mav), sysid)
        elif kind == "AUTOPILOT_VERSION":
            h.firmware = firmware_text(msg.flight_sw_version)
        elif kind in ("LOCAL_POSITION_NED", "ODOMETRY"):
            h.position_ned = (float(msg.x), float(msg.y), float(msg.z))
        elif kind == "SYS_STATUS" and msg.battery_remaining >= 0:
            h.battery_pct = int(msg.battery_remaining)


async def discover(endpoints: list[Endpoint], seconds: float) -> list[Heard]:
    """Listen on every endpoint for ``seconds``; the vehicles heard, by endpoint and sysid
    (a ChannelError, one line, where an endpoint cannot be opened)."""
    loop = asyncio.get_running_loop()
    listener = _Listener(loop.time)
    channels: list[Channel] = []
    try:
        for ep in endpoints:
            holder: list[Channel] = []
            ch = await open_channel(ep, listener.receiver(ep, holder))
            holder.append(ch)
            channels.append(ch)
        await asyncio.sleep(seconds)
    finally:
        for ch in channels:
            with contextlib.suppress(Exception):
                ch.close()
    return sorted(listener.heard.values(), key=lambda h: (str(h.endpoint), h.sysid))


def format_heard(heard: list[Heard]) -> list[str]:
    rows = [
        "| sysid | endpoint | heard from | autopilot | firmware | mode | position NED, m | "
        "battery |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for h in heard:
        pos = "–" if h.position_ned is None else ", ".join(f"{c:.2f}" for c in h.position_ned)
        bat = "–" if h.battery_pct is None else f"{h.battery_pct} %"
        src = h.source if isinstance(h.source, str) else f"{h.source[0]}:{h.source[1]}"
        rows.append(
            f"| {h.sysid} | {h.endpoint} | {src} | {h.autopilot_name} | {h.firmware or '–'} | "
            f"{h.mode} | {pos} | {bat} |"
        )
    return rows


def fleet_toml(heard: list[Heard], names: list[str]) -> str:
    """A fleet file for the vehicles heard, named ``names`` in order."""
    out = ["# written by gcs fleet discover: where each vehicle was heard\n"]
    for h, name in zip(heard, names, strict=False):
        ap = h.autopilot_name if h.autopilot_name in AUTOPILOT_IDS else None
        out.append(
            f'\n[[vehicles]]\nname = "{name}"\nendpoint = "{h.endpoint}"\nsysid = {h.sysid}\n'
            + (f'autopilot = "{ap}"\n' if ap else "")
        )
    return "".join(out)
