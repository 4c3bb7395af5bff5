"""The hot messages of a MAVLink 2 datagram, decoded without building pymavlink objects.

At 64 vehicles the ground receives thousands of ODOMETRY a second. pymavlink's parser builds a
message object for each: about 15 us here, a quarter of a core at 16,000 a second. This
decoder reads a datagram that holds exactly one MAVLink 2 frame of one of its message ids. It
checks the frame's length and its CRC (with the message's CRC_EXTRA from pymavlink's
dialect), and, with a key, the signature (:class:`gcs.mavlink.signing.Verifier`, the
same check as for pymavlink's messages). It then unpacks the payload with the dialect's own
struct layout, zero-padded because MAVLink 2 drops trailing zero bytes. Anything else returns
None and goes through pymavlink, which classifies and counts it: other messages, several frames
in one datagram, a bad CRC or a rejected signature. So the two paths cannot disagree about what
is accepted.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, NamedTuple

from pymavlink.generator import mavcrc

from gcs.mavlink.codec import mavlink2

__all__ = ["HotDecoder", "HotFrame", "crc16", "single_frame_msgid"]

HEADER = 10
"""MAVLink 2 header: STX, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)."""
SIGNATURE = 13
INCOMPAT_SIGNED = 0x01


def crc16(buf: bytes) -> int:
    """CRC-16/MCRF4XX as MAVLink computes it (pymavlink's implementation: fastcrc's when
    installed)."""
    if mavcrc.mcrf4xx is not None:
        return int(mavcrc.mcrf4xx(buf, 0xFFFF))
    return int(mavcrc.x25crc(buf).crc)


def single_frame_msgid(data: bytes) -> int | None:
    """The message id when ``data`` is exactly one MAVLink 2 frame (by its length field; the
    CRC is not checked), else None."""
    if len(data) < HEADER + 2 or data[0] != mavlink2.PROTOCOL_MARKER_V2:
        return None
    n = HEADER + data[1] + 2 + (SIGNATURE if data[2] & INCOMPAT_SIGNED else 0)
    return data[7] | data[8] << 8 | data[9] << 16 if len(data) == n and data[2] <= 1 else None


class HotFrame(NamedTuple):
    msgid: int
    sysid: int
    compid: int
    fields: tuple[Any, ...]
    """The payload's fields in wire order (pymavlink's ``unpacker``; arrays flattened)."""


class HotDecoder:
    def __init__(self, classes: Iterable[Any], verifier: Any = None) -> None:
        self._spec = {
            int(c.id): (c.unpacker, int(c.unpacker.size), bytes((c.crc_extra,)), str(c.msgname))
            for c in classes
        }
        self.verifier = verifier

    def decode(self, data: bytes) -> HotFrame | None:
        """The one hot frame of ``data``, or None (for pymavlink to parse)."""
        msgid = single_frame_msgid(data)
        spec = None if msgid is None else self._spec.get(msgid)
        if msgid is None or spec is None:
            return None
        unpacker, size, extra, name = spec
        n = data[1]
        if n > size:
            return None
        if crc16(data[1 : HEADER + n] + extra) != data[HEADER + n] | data[HEADER + n + 1] << 8:
            return None
        if self.verifier is not None:
            # pymavlink's path says why it is rejected (the check has no side effect then)
            if self.verifier.check_frame(data, name, data[5], data[6]) is not None:
                return None
        payload = data[HEADER : HEADER + n]
        if n < size:
            payload += bytes(size - n)
        return HotFrame(msgid, data[5], data[6], unpacker.unpack(payload))
