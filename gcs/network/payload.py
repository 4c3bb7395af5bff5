"""The gamma message on the wire: small, versioned, with sender, sequence and send time.

Layout (little endian): magic b"TG", version u8, name length u8, sequence u32, t_sent f64,
gamma f64, gamma_dot f64, then the sender's name in UTF-8. Anything that does not parse, has
another version or carries non-finite numbers is rejected with :class:`PayloadError`.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

__all__ = ["GammaMessage", "PayloadError", "encode", "decode", "VERSION"]

VERSION = 1
_MAGIC = b"TG"
_HEAD = struct.Struct("<2sBBIddd")


class PayloadError(ValueError):
    """A gamma payload that must not reach the coordination law."""


@dataclass(frozen=True)
class GammaMessage:
    sender: str
    """Vehicle name of the publisher."""
    seq: int
    """Per-sender sequence number, increasing."""
    t_sent: float
    """Mission time at publication, s."""
    gamma: float
    """Virtual time gamma of the sender, s."""
    gamma_dot: float
    """Its rate d gamma / dt."""


def encode(msg: GammaMessage) -> bytes:
    name = msg.sender.encode("utf-8")
    if len(name) > 255:
        raise PayloadError("sender name too long")
    head = _HEAD.pack(
        _MAGIC, VERSION, len(name), msg.seq & 0xFFFFFFFF, msg.t_sent, msg.gamma, msg.gamma_dot
    )
    return head + name


def decode(data: bytes) -> GammaMessage:
    if len(data) < _HEAD.size:
        raise PayloadError("too short")
    magic, version, n, seq, t_sent, gamma, gamma_dot = _HEAD.unpack_from(data)
    if magic != _MAGIC:
        raise PayloadError("bad magic")
    if version != VERSION:
        raise PayloadError(f"unsupported version {version}")
    if len(data) != _HEAD.size + n:
        raise PayloadError("bad length")
    if not all(math.isfinite(x) for x in (t_sent, gamma, gamma_dot)):
        raise PayloadError("non-finite value")
    try:
        sender = data[_HEAD.size :].decode("utf-8")
    except UnicodeDecodeError:
        raise PayloadError("sender is not UTF-8") from None
    return GammaMessage(sender, seq, t_sent, gamma, gamma_dot)
