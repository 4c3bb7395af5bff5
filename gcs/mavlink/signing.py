"""MAVLink 2 message signing: a 32-byte key, a 13-byte signature (link id, 48-bit timestamp in
10 us since 2015-01-01, first 6 bytes of SHA-256(key + packet)), per-stream increasing
timestamps.

Incoming packets are verified here rather than by pymavlink, which records a stream's timestamp
before checking the signature (so a forged packet with a timestamp far ahead would lock the
genuine sender out); here the timestamp counts only once the signature is good. As PX4 does
with a key set, unsigned packets are accepted only for HEARTBEAT and RADIO_STATUS.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import time
from pathlib import Path
from typing import Any

from gcs.mavlink.codec import mavlink2

__all__ = [
    "load_key",
    "SigningKeyError",
    "Verifier",
    "sign_outgoing",
    "signing_timestamp",
    "keep_up_with_wall_clock",
]

EPOCH_2015 = 1420070400.0
NEW_STREAM_WINDOW = 60 * 100_000  # a new stream may start at most 60 s in the past
ALLOW_UNSIGNED = frozenset({"HEARTBEAT", "RADIO_STATUS"})
KEY_ENV = "TCPF_MAVLINK_KEY"


class SigningKeyError(ValueError):
    """A signing key that cannot be used; the message never contains the key."""


def _parse_key(text: str, where: str) -> bytes:
    t = text.strip()
    try:
        key = bytes.fromhex(t)
    except ValueError:
        raise SigningKeyError(f"{where}: not a 64-digit hexadecimal key") from None
    if len(key) != 32:
        raise SigningKeyError(
            f"{where}: a signing key has 32 bytes (64 hex digits), this has {len(key)}"
        )
    return key


def load_key(path: str | Path | None = None, env: str | None = None) -> bytes:
    """The 32-byte key from a file holding 64 hex digits, or from an environment variable."""
    if path is not None:
        p = Path(path)
        try:
            return _parse_key(p.read_text(encoding="utf-8"), str(p))
        except FileNotFoundError:
            raise SigningKeyError(f"{p}: no such key file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SigningKeyError(f"{p}: cannot read the key file ({type(exc).__name__})") from None
    name = env or KEY_ENV
    value = os.environ.get(name)
    if value is None:
        raise SigningKeyError(f"environment variable {name} is not set")
    return _parse_key(value, f"environment variable {name}")


def signing_timestamp(now: float | None = None) -> int:
    """MAVLink signing time: 10 us units since 2015-01-01 (wall clock)."""
    return int(((time.time() if now is None else now) - EPOCH_2015) * 100_000)


def keep_up_with_wall_clock(mav: mavlink2.MAVLink) -> None:
    """pymavlink adds 1 (10 us) per packet; MAVLink wants max(last + 1, now)."""
    if mav.signing.sign_outgoing:
        mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp())


def sign_outgoing(mav: mavlink2.MAVLink, key: bytes, link_id: int) -> None:
    """Make ``mav`` sign every packet it packs, starting from the current wall-clock time."""
    mav.signing.secret_key = key
    mav.signing.link_id = link_id & 0xFF
    mav.signing.timestamp = signing_timestamp()
    mav.signing.sign_outgoing = True


class Verifier:
    """Checks one decoded message (with its raw bytes) against the key and the stream clock."""

    def __init__(self, key: bytes, allow_unsigned: frozenset[str] = ALLOW_UNSIGNED) -> None:
        self._key = key
        self.allow_unsigned = allow_unsigned
        self._streams: dict[tuple[int, int, int], int] = {}
        self.signed = 0
        """Messages whose signature passed: the far end signs."""

    def __repr__(self) -> str:  # never show the key
        return f"Verifier(streams={len(self._streams)})"

    def check(self, msg: Any) -> str | None:
        """None if acceptable, else the kind of rejection."""
        return self.check_frame(
            bytes(msg.get_msgbuf()), msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent()
        )

    def check_frame(self, buf: bytes, msg_type: str, sysid: int, compid: int) -> str | None:
        """The same check on one frame's bytes (for decoders that build no pymavlink object)."""
        signed = len(buf) > 13 and buf[0] == mavlink2.PROTOCOL_MARKER_V2 and buf[2] & 0x01
        if not signed:
            return None if msg_type in self.allow_unsigned else "unsigned message"
        expected = hashlib.sha256(self._key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, buf[-6:]):
            return "bad signature"
        link_id = buf[-13]
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (link_id, sysid, compid)
        last = self._streams.get(stream)
        if last is not None and ts <= last:
            return "replayed or old signature timestamp"
        if last is None and ts + NEW_STREAM_WINDOW < signing_timestamp():
            return "stale signature timestamp"
        self._streams[stream] = ts
        self.signed += 1
        return None
