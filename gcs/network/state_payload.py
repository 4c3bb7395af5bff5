"""What a flying process tells the ground monitor (``gcs monitor``): its vehicles' steps, in
batches, and at the end its summary.

Both travel beside gamma on the same zenoh network (``tcpf/<mission>/state/<vehicle>``,
``tcpf/<mission>/summary/<vehicle>``), authenticated like gamma when the mission has a key,
with a key of their own derived from the mission's (:func:`monitor_key`): a forged state
could show the monitor a fleet that is not there.

State, layout (little endian): magic b"TS", version u8 (1 plain, 2 with a 16-byte
HMAC-SHA256 MAC at the end), name length u8, sequence u32, rows u16, columns u16, fleet u16,
then the sender's name in UTF-8, then per row its tick's index (i32), its mission time (f64),
its phase (u8), its
numbers (``columns`` of :data:`gcs.flightlog.NUMERIC`, then the attitude quaternion w, x, y,
z, as f32) and its two link masks (``links_up``, ``linked``, ``fleet`` bits each, packed).
At 100 Hz a vehicle's steps are about 20 kB/s; the numbers as f32 keep 7 digits, micrometres
on a path of 100 m.

Summary: magic b"TJ", version u8, name length u8, then the name and the summary as JSON in
UTF-8, then the MAC (version 2).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import Array, quat_to_rot, rot_to_quat
from gcs.network.payload import MAC_LEN, PayloadError

__all__ = [
    "StateBatch",
    "encode_states",
    "decode_states",
    "encode_summary",
    "decode_summary",
    "monitor_key",
]

VERSION = 1
VERSION_AUTH = 2
_STATE = struct.Struct("<2sBBIHHH")
_SUMMARY = struct.Struct("<2sBB")


def monitor_key(mission_key: bytes) -> bytes:
    """The key that authenticates states and summaries, derived from the mission's key."""
    return hmac.new(mission_key, b"tcpf-monitor", hashlib.sha256).digest()


def _mac(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()[:MAC_LEN]


def _seal(body: bytes, key: bytes | None) -> bytes:
    return body if key is None else body + _mac(key, body)


def _open(data: bytes, version: int, key: bytes | None) -> bytes:
    """The body of a checked message (its MAC removed)."""
    if version not in (VERSION, VERSION_AUTH):
        raise PayloadError("malformed")
    if key is not None and version != VERSION_AUTH:
        raise PayloadError("unauthenticated")
    if version == VERSION_AUTH:
        if len(data) < MAC_LEN:
            raise PayloadError("malformed")
        body, mac = data[:-MAC_LEN], data[-MAC_LEN:]
        if key is not None and not hmac.compare_digest(_mac(key, body), mac):
            raise PayloadError("bad MAC")
        return body
    return data


@dataclass(frozen=True)
class StateBatch:
    """Consecutive steps of one vehicle."""

    sender: str
    seq: int
    """Per-sender batch number, increasing."""
    tick: NDArray[np.int64]
    """(rows,) the control ticks' indices from the take-off (k = 0 at t = -T_pre, the same k at
    the same instant in every agent: the start barrier's)."""
    t: Array
    """(rows,) mission times at the ticks (their lateness included), s."""
    phase: NDArray[np.int64]
    """(rows,) phase values (gcs.fleet.phase.Phase)."""
    table: Array
    """(rows, columns) numbers in :data:`gcs.flightlog.NUMERIC` order."""
    R: Array
    """(rows, 3, 3) attitudes, body FLU in ENU."""
    links_up: NDArray[np.bool_]
    """(rows, fleet)."""
    linked: NDArray[np.bool_]
    """(rows, fleet)."""


def _name(data: bytes, start: int, n: int) -> str:
    try:
        return data[start : start + n].decode("utf-8")
    except UnicodeDecodeError:
        raise PayloadError("malformed") from None


def encode_states(b: StateBatch, key: bytes | None = None) -> bytes:
    name = b.sender.encode("utf-8")
    rows, cols = b.table.shape
    fleet = b.links_up.shape[1]
    if len(name) > 255 or rows > 0xFFFF or fleet > 0xFFFF:
        raise PayloadError("too large")
    version = VERSION if key is None else VERSION_AUTH
    head = _STATE.pack(b"TS", version, len(name), b.seq & 0xFFFFFFFF, rows, cols, fleet)
    numbers = np.hstack([b.table, rot_to_quat(b.R).reshape(rows, 4)]).astype("<f4")
    masks = np.packbits(np.stack([b.links_up, b.linked], axis=1), axis=-1, bitorder="little")
    body = b"".join(
        [
            head,
            name,
            np.asarray(b.tick, dtype="<i4").tobytes(),
            np.asarray(b.t, dtype="<f8").tobytes(),
            np.asarray(b.phase, dtype=np.uint8).tobytes(),
            numbers.tobytes(),
            masks.tobytes(),
        ]
    )
    return _seal(body, key)


def decode_states(data: bytes, key: bytes | None = None) -> StateBatch:
    """A batch, or :class:`PayloadError` (its ``kind`` says why)."""
    if len(data) < _STATE.size:
        raise PayloadError("malformed")
    magic, version, n, seq, rows, cols, fleet = _STATE.unpack_from(data)
    if magic != b"TS":
        raise PayloadError("malformed")
    body = _open(data, version, key)
    mask_bytes = (fleet + 7) // 8
    sizes = [n, 4 * rows, 8 * rows, rows, 4 * rows * (cols + 4), 2 * rows * mask_bytes]
    if len(body) != _STATE.size + sum(sizes):
        raise PayloadError("malformed")
    at = _STATE.size
    sender = _name(body, at, n)
    at += n
    tick = np.frombuffer(body, "<i4", rows, at).astype(np.int64)
    at += 4 * rows
    t = np.frombuffer(body, "<f8", rows, at).astype(float)
    at += 8 * rows
    phase = np.frombuffer(body, np.uint8, rows, at).astype(np.int64)
    at += rows
    numbers = np.frombuffer(body, "<f4", rows * (cols + 4), at).reshape(rows, cols + 4)
    at += 4 * rows * (cols + 4)
    packed = np.frombuffer(body, np.uint8, 2 * rows * mask_bytes, at).reshape(rows, 2, -1)
    masks = np.unpackbits(packed, axis=-1, count=fleet, bitorder="little").astype(bool)
    if not np.isfinite(t).all():
        raise PayloadError("malformed")
    table = numbers[:, :cols].astype(float)
    R = quat_to_rot(numbers[:, cols:].astype(float)).reshape(rows, 3, 3)
    return StateBatch(sender, seq, tick, t, phase, table, R, masks[:, 0], masks[:, 1])


def encode_summary(sender: str, summary: dict[str, Any], key: bytes | None = None) -> bytes:
    name = sender.encode("utf-8")
    if len(name) > 255:
        raise PayloadError("too large")
    version = VERSION if key is None else VERSION_AUTH
    text = json.dumps(summary, allow_nan=True).encode("utf-8")
    return _seal(_SUMMARY.pack(b"TJ", version, len(name)) + name + text, key)


def decode_summary(data: bytes, key: bytes | None = None) -> tuple[str, dict[str, Any]]:
    """(sender, summary), or :class:`PayloadError`."""
    if len(data) < _SUMMARY.size:
        raise PayloadError("malformed")
    magic, version, n = _SUMMARY.unpack_from(data)
    if magic != b"TJ":
        raise PayloadError("malformed")
    body = _open(data, version, key)
    sender = _name(body, _SUMMARY.size, n)
    try:
        summary = json.loads(body[_SUMMARY.size + n :].decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise PayloadError("malformed") from None
    if not isinstance(summary, dict):
        raise PayloadError("malformed")
    return sender, summary
