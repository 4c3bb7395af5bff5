"""The gamma message on the wire: small, versioned, with sender, sequence and send time.

Layout (little endian): magic b"TG", version u8, name length u8, sequence u32, t_sent f64,
gamma f64, gamma_dot f64, then the sender's name in UTF-8; version 2 (authenticated, when the
mission has a key) appends a 16-byte MAC: HMAC-SHA256 over everything before it, keyed with
HMAC-SHA256(mission key, "tcpf-gamma") so that the MAVLink signing key itself never signs
gamma. Anything that does not parse, has another version, lacks a valid MAC when a key is set,
or carries non-finite numbers is rejected with :class:`PayloadError` (its ``kind`` says why).
Replays are caught by the receivers' per-sender sequence numbers, stale messages by send time.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
from dataclasses import dataclass

__all__ = ["GammaMessage", "PayloadError", "encode", "decode", "gamma_key", "VERSION"]

VERSION = 1
VERSION_AUTH = 2
MAC_LEN = 16
_MAGIC = b"TG"
_HEAD = struct.Struct("<2sBBIddd")


class PayloadError(ValueError):
    """A gamma payload that must not reach the coordination law."""

    def __init__(self, kind: str) -> None:
        super().__init__(kind)
        self.kind = kind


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


def gamma_key(mission_key: bytes) -> bytes:
    """The key that authenticates gamma, derived from the mission's key."""
    return hmac.new(mission_key, b"tcpf-gamma", hashlib.sha256).digest()


def _mac(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()[:MAC_LEN]


def encode(msg: GammaMessage, key: bytes | None = None) -> bytes:
    """The payload; with ``key`` (from :func:`gamma_key`) authenticated (version 2)."""
    name = msg.sender.encode("utf-8")
    if len(name) > 255:
        raise PayloadError("sender name too long")
    version = VERSION if key is None else VERSION_AUTH
    head = _HEAD.pack(
        _MAGIC, version, len(name), msg.seq & 0xFFFFFFFF, msg.t_sent, msg.gamma, msg.gamma_dot
    )
    body = head + name
    return body if key is None else body + _mac(key, body)


def decode(data: bytes, key: bytes | None = None) -> GammaMessage:
    """Parse a payload; with ``key`` only authenticated payloads with a valid MAC pass."""
    if len(data) < _HEAD.size:
        raise PayloadError("malformed")
    magic, version, n, seq, t_sent, gamma, gamma_dot = _HEAD.unpack_from(data)
    if magic != _MAGIC or version not in (VERSION, VERSION_AUTH):
        raise PayloadError("malformed")
    mac_len = MAC_LEN if version == VERSION_AUTH else 0
    if len(data) != _HEAD.size + n + mac_len:
        raise PayloadError("malformed")
    if key is not None:
        if version != VERSION_AUTH:
            raise PayloadError("unauthenticated")
        if not hmac.compare_digest(_mac(key, data[:-MAC_LEN]), data[-MAC_LEN:]):
            raise PayloadError("bad MAC")
    if not all(math.isfinite(x) for x in (t_sent, gamma, gamma_dot)):
        raise PayloadError("malformed")
    try:
        sender = data[_HEAD.size : _HEAD.size + n].decode("utf-8")
    except UnicodeDecodeError:
        raise PayloadError("malformed") from None
    return GammaMessage(sender, seq, t_sent, gamma, gamma_dot)
