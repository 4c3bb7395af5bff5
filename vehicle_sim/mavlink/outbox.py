"""What one simulated vehicle sends, framed per link as PX4 frames it.

PX4 keeps one MAVLink channel per link, each numbering its frames 0..255 and round again;
ground tools count a link's loss by the gaps (pymavlink's parser, QGroundControl, MAVProxy's
link statistics). Every frame of a vehicle goes through its :class:`Outbox`, whose links ("api"
and "gcs") number their frames apart.

Telemetry, nearly all of what a vehicle sends, is framed by gcs.mavlink.hot.HotEncoder (byte
for byte as pymavlink frames it, in a quarter of the time), and a message due on both links at
one instant is built and packed once. The payloads of the messages made of the state alone
come ready, made by the host for all its vehicles in one pass (telemetry.BATCHED). Replies,
and every frame of a signing vehicle (the signature needs pymavlink's signing state), go
through pymavlink.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from gcs.mavlink.codec import mavlink2
from gcs.mavlink.hot import HotEncoder
from vehicle_sim.mavlink import telemetry

__all__ = ["Outbox", "LINKS"]

LINKS = ("api", "gcs")


class Outbox:
    def __init__(self, mav: mavlink2.MAVLink) -> None:
        self.mav = mav
        self._seq = dict.fromkeys(LINKS, 0)
        self._hot = HotEncoder(mavlink2.mavlink_map[i] for i in telemetry.BUILDERS)

    def _next(self, link: str) -> int:
        seq = self._seq[link]
        self._seq[link] = (seq + 1) & 0xFF
        return seq

    def pack(self, msg: Any, link: str) -> bytes:
        """A pymavlink message framed for ``link`` (signed where the vehicle signs)."""
        self.mav.seq = self._next(link)
        return bytes(msg.pack(self.mav))

    @property
    def signs(self) -> bool:
        return bool(self.mav.signing.sign_outgoing)

    def streams(
        self,
        due: dict[str, list[int]],
        snapshot: Callable[[], telemetry.Snapshot],
        ready: Mapping[int, bytes],
    ) -> dict[str, list[bytes]]:
        """The frames of the stream messages due on each link, all of one instant: the
        payloads ``ready`` (made for many vehicles in one pass, telemetry.BATCHED), the other
        messages built from ``snapshot()`` (asked for once, if at all)."""
        payloads: dict[int, bytes] = {}
        built: dict[int, telemetry.Built] = {}
        snap: list[telemetry.Snapshot] = []
        signed = self.signs
        mav, hot = self.mav, self._hot

        def build(msg_id: int) -> telemetry.Built:
            b = built.get(msg_id)
            if b is None:
                if not snap:
                    snap.append(snapshot())
                b = built[msg_id] = telemetry.BUILDERS[msg_id](snap[0])
            return b

        out: dict[str, list[bytes]] = {}
        for link, msg_ids in due.items():
            frames = out[link] = []
            for msg_id in msg_ids:
                if signed:
                    frames.append(self.pack(telemetry.message(build(msg_id)), link))
                    continue
                p = ready.get(msg_id) or payloads.get(msg_id)
                if p is None:
                    p = payloads[msg_id] = hot.payload(msg_id, build(msg_id)[1])
                seq = self._next(link)
                frames.append(hot.frame(msg_id, p, seq, mav.srcSystem, mav.srcComponent))
        return out
