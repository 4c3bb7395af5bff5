"""MAVLink 2 over UDP datagrams with pymavlink, one datagram at a time.

Every datagram is parsed on its own (a torn or hostile datagram must not leave bytes that
corrupt the next one). What cannot be used is classified and counted, never raised.
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["new_mav", "DatagramParser", "ErrorCounter", "mavlink2"]

log = logging.getLogger("vehicle_sim")


def new_mav(sysid: int, compid: int) -> mavlink2.MAVLink:
    """A pymavlink MAVLink 2 encoder/decoder with no file attached."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


class ErrorCounter:
    """Counts problems by kind and logs one warning line the first time each kind is seen
    (kinds in ``quiet`` are only counted)."""

    def __init__(self, who: str, quiet: frozenset[str] = frozenset()) -> None:
        self.who = who
        self.quiet = quiet
        self.counts: Counter[str] = Counter()

    def __call__(self, kind: str, detail: str = "") -> None:
        self.counts[kind] += 1
        if self.counts[kind] == 1 and kind not in self.quiet:
            extra = f": {detail}" if detail else ""
            log.warning("%s: %s%s (counting further ones silently)", self.who, kind, extra)


def _classify(reason: str) -> str:
    r = reason.lower()
    if "crc" in r:
        return "bad CRC"
    if "unknown" in r and "message" in r:
        return "unknown message"
    if "signature" in r or "sign" in r:
        return "bad signature"
    return "malformed datagram"


class DatagramParser:
    """Turns one UDP payload into MAVLink messages; classifies and counts the rest."""

    def __init__(self, mav: mavlink2.MAVLink, errors: ErrorCounter, verifier: Any = None) -> None:
        self.mav = mav
        self.errors = errors
        self.verifier = verifier
        """With a signing key: an object whose ``check(msg)`` returns None or a rejection kind
        (:class:`gcs.mavlink.signing.Verifier`)."""

    def _reset(self) -> None:
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mavlink2.HEADER_LEN_V1 + 1
        m.have_prefix_error = False

    def parse(self, data: bytes) -> list[Any]:
        self._reset()
        out: list[Any] = []
        try:
            m = self.mav.parse_char(data)
            while m is not None:
                if isinstance(m, mavlink2.MAVLink_bad_data):
                    self.errors(_classify(str(getattr(m, "reason", ""))), str(m.reason)[:80])
                elif isinstance(m, mavlink2.MAVLink_unknown):
                    self.errors("unknown message", f"id {m.get_msgId()}")
                else:
                    bad = self.verifier.check(m) if self.verifier is not None else None
                    if bad is None:
                        out.append(m)
                    else:
                        self.errors(bad, m.get_type())
                m = self.mav.parse_char(b"")
            if self.mav.buf_len() > 0 and not out:
                self.errors("malformed datagram", f"{len(data)} bytes, incomplete frame")
        except Exception as exc:  # pymavlink raises a zoo of errors on hostile input
            self.errors("malformed datagram", type(exc).__name__)
        finally:
            self._reset()
        return out
