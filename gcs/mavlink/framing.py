"""MAVLink frames out of a byte stream (a serial port, a TCP connection), and each frame's
sender.

A UDP datagram carries whole frames; a serial link or a TCP connection carries bytes, in
pieces of any size, and a radio loses and corrupts some of them. :class:`FrameSplitter` keeps
what it was fed and cuts it into frames: it looks for a start byte (MAVLink 2's 0xFD, or 1's
0xFE), reads the frame's length from its header, and checks the CRC with the message's
CRC_EXTRA from pymavlink's dialect. A message the dialect does not know cannot be checked, and
on a noisy stream taking it by its length alone would let noise swallow the good frames after
it: it is skipped (the service could not parse it anyway). A frame that fails the check was no
frame: the
splitter moves on by one byte and looks again, so one corrupt byte costs the frame it hit and
never those after it. Each frame it gives is one "datagram" for the parsers of
:mod:`gcs.mavlink.codec` and :mod:`gcs.mavlink.hot`, which check it again (with the
signature) as for UDP. No I/O here.
"""

from __future__ import annotations

from gcs.mavlink.codec import mavlink2
from gcs.mavlink.hot import HEADER, INCOMPAT_SIGNED, SIGNATURE, crc16

__all__ = ["FrameSplitter", "frame_sysid", "MAX_BUFFER"]

STX_V2 = mavlink2.PROTOCOL_MARKER_V2
STX_V1 = mavlink2.PROTOCOL_MARKER_V1
HEADER_V1 = 6
MAX_BUFFER = 1 << 16
"""Bytes kept while no frame completes (a stream of garbage): the oldest are dropped."""

_CRC_EXTRA = {int(msgid): int(cls.crc_extra) for msgid, cls in mavlink2.mavlink_map.items()}


def frame_sysid(data: bytes) -> int | None:
    """The sender's system id of the frame ``data`` starts with (MAVLink 2 or 1); None where
    it starts with no frame header (raw bytes: the parsers judge the rest)."""
    if len(data) > 5 and data[0] == STX_V2:
        return data[5]
    if len(data) > 3 and data[0] == STX_V1:
        return data[3]
    return None


def _frame_length(buf: bytearray, i: int) -> int | None:
    """Length of the frame that starts at buf[i] (None: not enough bytes to say)."""
    if buf[i] == STX_V2:
        if len(buf) - i < 3:
            return None
        return HEADER + buf[i + 1] + 2 + (SIGNATURE if buf[i + 2] & INCOMPAT_SIGNED else 0)
    if len(buf) - i < 2:
        return None
    return HEADER_V1 + buf[i + 1] + 2


def _plausible(buf: bytearray, i: int) -> bool:
    """What of the header at buf[i] has arrived could start a frame: v2's incompat flags at
    most the signing bit, a message id the dialect knows. A stray start byte in noise is
    told at once, not after a whole frame's length of bytes has come in behind it."""
    left = len(buf) - i
    if buf[i] == STX_V2:
        if left >= 3 and buf[i + 2] & ~INCOMPAT_SIGNED:
            return False
        return left < HEADER or (buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16) in _CRC_EXTRA
    return left < HEADER_V1 or buf[i + 5] in _CRC_EXTRA


def _valid(frame: bytes) -> bool:
    """A message the dialect knows, whose CRC holds; v2's incompat flags hold nothing but the
    signing bit."""
    if frame[0] == STX_V2:
        if frame[2] & ~INCOMPAT_SIGNED:
            return False
        n, header, msgid = frame[1], HEADER, frame[7] | frame[8] << 8 | frame[9] << 16
    else:
        n, header, msgid = frame[1], HEADER_V1, frame[5]
    extra = _CRC_EXTRA.get(msgid)
    if extra is None:
        return False
    crc = frame[header + n] | frame[header + n + 1] << 8
    return crc16(frame[1 : header + n] + bytes((extra,))) == crc


class FrameSplitter:
    """Bytes in, whole frames out; counts what it had to skip."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped_bytes = 0
        """Bytes that were in no valid frame (noise, a torn frame, a corrupted one)."""
        self.frames = 0

    def feed(self, data: bytes) -> list[bytes]:
        """The frames completed by ``data``, in order."""
        buf = self._buf
        buf += data
        out: list[bytes] = []
        i = 0
        while True:
            start = _next_start(buf, i)
            self.skipped_bytes += start - i
            i = start
            if i >= len(buf):
                break
            if not _plausible(buf, i):
                self.skipped_bytes += 1
                i += 1
                continue
            n = _frame_length(buf, i)
            if n is None or len(buf) - i < n:
                break  # the rest of this frame is still on its way
            frame = bytes(buf[i : i + n])
            if _valid(frame):
                out.append(frame)
                i += n
            else:
                self.skipped_bytes += 1
                i += 1
        del buf[:i]
        if len(buf) > MAX_BUFFER:
            drop = len(buf) - MAX_BUFFER
            self.skipped_bytes += drop
            del buf[:drop]
        self.frames += len(out)
        return out


def _next_start(buf: bytearray, i: int) -> int:
    """Index of the next start byte at or after i (len(buf): none)."""
    a = buf.find(STX_V2, i)
    b = buf.find(STX_V1, i)
    if a < 0:
        return len(buf) if b < 0 else b
    return a if b < 0 else min(a, b)
