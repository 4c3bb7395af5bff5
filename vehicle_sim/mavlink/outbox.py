"""What one simulated vehicle sends, framed per link as PX4 frames it.

PX4 keeps one MAVLink channel per link, each numbering its frames 0..255 and round again;
ground tools count a link's loss by the gaps (pymavlink's parser, QGroundControl, MAVProxy's
link statistics). Every frame of a vehicle goes through its :class:`Outbox`, whose links ("api"
and "gcs") number their frames apart.

Telemetry, nearly all of what a vehicle sends, is framed by gcs.mavlink.hot.HotEncoder (byte
for byte as pymavlink frames it, in a quarter of the time), and a message due on both links at
one instant is built and packed once. Replies, and every frame of a signing vehicle (the
signature needs pymavlink's signing state), go through pymavlink.
"""

from __future__ import annotations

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

    def streams(
        self, snap: telemetry.Snapshot, due: dict[str, list[int]]
    ) -> dict[str, list[bytes]]:
        """The frames of the stream messages due on each link, all of one snapshot."""
        payloads: dict[int, bytes] = {}
        built: dict[int, telemetry.Built] = {}
        signed = self.mav.signing.sign_outgoing
        mav, hot = self.mav, self._hot
        out: dict[str, list[bytes]] = {}
        for link, msg_ids in due.items():
            frames = out[link] = []
            for msg_id in msg_ids:
                b = built.get(msg_id)
                if b is None:
                    b = built[msg_id] = telemetry.BUILDERS[msg_id](snap)
                if signed:
                    frames.append(self.pack(telemetry.message(b), link))
                    continue
                p = payloads.get(msg_id)
                if p is None:
                    p = payloads[msg_id] = hot.payload(msg_id, b[1])
                seq = self._next(link)
                frames.append(hot.frame(msg_id, p, seq, mav.srcSystem, mav.srcComponent))
        return out
