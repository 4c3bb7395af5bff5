"""The hot messages of a MAVLink 2 datagram, decoded and encoded without pymavlink's objects.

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

The encoder is the other way: a simulator's telemetry, about 200 frames a second a vehicle.
pymavlink builds a message object for each and frames it in about 11 us; :class:`HotEncoder`
packs the payload with the dialect's own struct from the ``*_encode`` arguments and frames it,
byte for byte as pymavlink does (tests/unit/test_mavlink_hot.py compares them), unsigned only.
"""

from __future__ import annotations

import functools
import inspect
import math
import re
from collections.abc import Iterable, Sequence
from operator import itemgetter
from typing import Any, NamedTuple

import numpy as np
from pymavlink.generator import mavcrc

from gcs.mavlink.codec import mavlink2

__all__ = [
    "HotDecoder",
    "HotEncoder",
    "HotFrame",
    "complete",
    "crc16",
    "encode_defaults",
    "hot_message",
    "record_args",
    "record_dtype",
    "single_frame_msgid",
    "finite_fields",
]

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


def finite_fields(*fields: float) -> bool:
    """Whether a message's float fields are all finite, by one sum: a NaN or an infinity makes
    it so, and float32 fields (the wire's) cannot overflow it. For the checks made on every
    sample and every command, where an ``isfinite`` call per field cost more than the rest."""
    return math.isfinite(sum(fields))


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


@functools.cache
def encode_defaults(cls: Any) -> tuple[Any, ...]:
    """The arguments of the dialect's ``<name>_encode`` for message class ``cls``, each its
    default (``inspect.Parameter.empty`` where it has none): MAVLink 2 extensions and
    HEARTBEAT's mavlink_version may be left out of a call. Read once per class."""
    fn = getattr(mavlink2.MAVLink, f"{str(cls.msgname).lower()}_encode")
    return tuple(q.default for q in list(inspect.signature(fn).parameters.values())[1:])


def complete(cls: Any, args: Sequence[Any]) -> tuple[Any, ...]:
    """``args`` of ``<name>_encode`` with the left-out trailing ones at their defaults."""
    return (*args, *encode_defaults(cls)[len(args) :])


def hot_message(msgid: int, args: Sequence[Any]) -> Any:
    """The pymavlink message of id ``msgid`` whose fields are ``args`` (as for
    :meth:`HotEncoder.payload`): for pymavlink's packing where the encoder does not serve
    (signed frames)."""
    cls = mavlink2.mavlink_map[msgid]
    return cls(*complete(cls, args))


_NUMPY_TYPES = {
    "Q": "<u8",
    "q": "<i8",
    "I": "<u4",
    "i": "<i4",
    "H": "<u2",
    "h": "<i2",
    "B": "u1",
    "b": "i1",
    "f": "<f4",
    "d": "<f8",
}


@functools.cache
def record_dtype(cls: Any) -> np.dtype[np.void]:
    """The payload of message class ``cls`` as a numpy record, field by field in wire order
    as the dialect's struct lays it out (named as pymavlink names them, arrays as
    subarrays): a record's bytes are the packed payload, so the payloads of many vehicles are
    made in one pass (vehicle_sim's streams)."""
    tokens = re.findall(r"(\d*)([a-zA-Z])", str(cls.unpacker.format).lstrip("<"))
    fields: list[Any] = []
    for name, (count, code) in zip(cls.ordered_fieldnames, tokens, strict=True):
        n = int(count) if count else 1
        if code in ("s", "c"):
            fields.append((name, f"S{n}"))
        else:
            fields.append((name, _NUMPY_TYPES[code], (n,)) if n > 1 else (name, _NUMPY_TYPES[code]))
    dt = np.dtype(fields)
    if dt.itemsize != cls.unpacker.size:
        raise ValueError(
            f"{cls.msgname}: the record is {dt.itemsize} bytes, the struct {cls.unpacker.size}"
        )
    return dt


def record_args(cls: Any, rec: Any) -> tuple[Any, ...]:
    """The ``<name>_encode`` arguments of one record of :func:`record_dtype` (arrays as lists),
    for pymavlink's packing or :meth:`HotEncoder.payload`."""
    return tuple(rec[name].tolist() for name in cls.fieldnames)


class HotEncoder:
    def __init__(self, classes: Iterable[Any]) -> None:
        self._spec: dict[int, tuple[Any, bytes, bytes, tuple[tuple[int, int], ...]]] = {}
        self._scalars: dict[int, Any] = {}
        """For a message without arrays: its arguments in wire order, in one C call."""
        for c in classes:
            # argument j of *_encode goes to the wire at orders[j]; wire field k is an array of
            # array_lengths[k] (0: a scalar)
            wire_arg = {int(k): j for j, k in enumerate(c.orders)}
            plan = tuple((wire_arg[k], int(n)) for k, n in enumerate(c.array_lengths))
            self._spec[int(c.id)] = (
                c.unpacker.pack,
                bytes((c.crc_extra,)),
                int(c.id).to_bytes(3, "little"),
                plan,
            )
            if not any(n for _, n in plan) and len(plan) > 1:
                self._scalars[int(c.id)] = itemgetter(*(i for i, _ in plan))

    def payload(self, msgid: int, args: Sequence[Any]) -> bytes:
        """The payload of message ``msgid`` whose fields are ``args``, in the order of the
        dialect's ``<name>_encode`` (arrays as sequences); not yet trimmed."""
        pack, _, _, plan = self._spec[msgid]
        if len(args) < len(plan):
            args = complete(mavlink2.mavlink_map[msgid], args)
        scalars = self._scalars.get(msgid)
        if scalars is not None:
            return bytes(pack(*scalars(args)))
        wire: list[Any] = []
        for i, n in plan:
            if n:
                wire.extend(args[i])
            else:
                wire.append(args[i])
        return bytes(pack(*wire))

    def frame(self, msgid: int, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
        """One unsigned MAVLink 2 frame: the payload's trailing zeros dropped (one byte kept, as
        pymavlink keeps it), the header, the CRC with the message's CRC_EXTRA."""
        _, extra, msgid_bytes, _ = self._spec[msgid]
        body = payload.rstrip(b"\0") or payload[:1]
        head = bytes((len(body), 0, 0, seq & 0xFF, sysid, compid)) + msgid_bytes
        crc = crc16(head + body + extra)
        return bytes((mavlink2.PROTOCOL_MARKER_V2,)) + head + body + crc.to_bytes(2, "little")
