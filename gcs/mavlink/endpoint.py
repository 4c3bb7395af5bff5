"""Where a MAVLink link is: an endpoint URL, parsed and checked. No I/O here.

Each URL says what *this* program does (the ground, a ``gcs agent``, vehicle-sim):

==================================  =========================================================
``udp://HOST:PORT``                 send to HOST:PORT (from a free local port, or from
                                    ``?bind=PORT``); take what comes back
``udpin://ADDR:PORT``               listen on ADDR:PORT; the other end sends first, and each
                                    system's replies go to the address it was last heard from
``tcp://HOST:PORT``                 connect to a TCP server (PX4 SITL's 5760, mavlink-router)
``tcpin://ADDR:PORT``               be the TCP server (vehicle-sim, for a ground that connects)
``serial:///dev/ttyUSB0?baud=N``    a serial port (a telemetry radio, a companion computer's
                                    UART, a pty in tests); N defaults to 57600
==================================  =========================================================

PX4 SITL's layout, instance i, is ``udp://127.0.0.1:(14580+i)?bind=(14540+i)`` from the
ground: PX4 listens on 14580+i and sends to 14540+i.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal
from urllib.parse import parse_qs, urlsplit

__all__ = [
    "Endpoint",
    "EndpointKind",
    "parse_endpoint",
    "EndpointError",
    "BAUD_RATES",
    "KINDS",
    "is_loopback",
]

EndpointKind = Literal["udp", "udpin", "tcp", "tcpin", "serial"]
KINDS: tuple[EndpointKind, ...] = ("udp", "udpin", "tcp", "tcpin", "serial")
DEFAULT_BAUD = 57_600
BAUD_RATES = (
    9_600,
    19_200,
    38_400,
    57_600,
    115_200,
    230_400,
    460_800,
    500_000,
    921_600,
    1_000_000,
    1_500_000,
    2_000_000,
    3_000_000,
)
"""The rates a serial port is opened at (termios' B constants; what telemetry radios and
companion-computer UARTs use)."""


def is_loopback(host: str) -> bool:
    """An address of this host only (127/8, localhost, ::1)."""
    return host.startswith("127.") or host in ("localhost", "::1")


class EndpointError(ValueError):
    """An endpoint URL that names no link: the message says why (one line)."""


@dataclass(frozen=True)
class Endpoint:
    kind: EndpointKind
    host: str = ""
    port: int = 0
    device: str = ""
    """The serial device's path."""
    baud: int = 0
    bind_port: int | None = None
    """udp: the local port to send from and listen on (None: a free one)."""

    @property
    def stream(self) -> bool:
        """Bytes, not datagrams: frames must be cut out of the stream (gcs.mavlink.framing)."""
        return self.kind in ("tcp", "tcpin", "serial")

    @property
    def remote(self) -> bool:
        """Leaves this host: the peer is not on loopback (a key should sign it, issue 25)."""
        return self.kind == "serial" or not is_loopback(self.host)

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial://{self.device}?baud={self.baud}"
        bind = f"?bind={self.bind_port}" if self.bind_port is not None else ""
        return f"{self.kind}://{self.host}:{self.port}{bind}"

    def bytes_per_s(self) -> float | None:
        """What a serial link carries: 10 bits a byte on the wire (8N1); None: not a serial
        link (a network's capacity is not in its URL)."""
        return self.baud / 10.0 if self.kind == "serial" else None


def _port(text: str | None, url: str, what: str = "port") -> int:
    if text is None or not text.isdigit() or not 0 < int(text) < 65536:
        raise EndpointError(f"{url!r}: {what} must be 1..65535")
    return int(text)


def parse_endpoint(url: str) -> Endpoint:
    """The endpoint a URL names, or an EndpointError saying what is wrong with it."""
    if "://" not in url:
        raise EndpointError(f"{url!r}: not KIND://..., KIND one of {', '.join(KINDS)}")
    parts = urlsplit(url)
    kind = parts.scheme
    if kind not in KINDS:
        raise EndpointError(f"{url!r}: unknown kind {kind!r} (one of {', '.join(KINDS)})")
    try:
        query = {
            k: v[-1] for k, v in parse_qs(parts.query, strict_parsing=bool(parts.query)).items()
        }
    except ValueError:
        raise EndpointError(f"{url!r}: cannot read its options {parts.query!r}") from None
    allowed = {"serial": {"baud"}, "udp": {"bind"}}.get(kind, set())
    unknown = sorted(set(query) - allowed)
    if unknown:
        raise EndpointError(f"{url!r}: unknown option {unknown[0]!r}")
    if kind == "serial":
        device = parts.path
        if not device.startswith("/"):
            raise EndpointError(f"{url!r}: serial needs a device path, serial:///dev/ttyUSB0")
        baud_text = query.get("baud", str(DEFAULT_BAUD))
        if not baud_text.isdigit() or int(baud_text) not in BAUD_RATES:
            raise EndpointError(
                f"{url!r}: baud must be one of {', '.join(str(b) for b in BAUD_RATES)}"
            )
        return Endpoint("serial", device=device, baud=int(baud_text))
    if parts.path not in ("", "/"):
        raise EndpointError(f"{url!r}: {kind} takes HOST:PORT, no path")
    host = parts.hostname
    try:
        port_text = str(parts.port) if parts.port is not None else None
    except ValueError:
        port_text = "x"
    if not host:
        raise EndpointError(f"{url!r}: {kind} needs a host, {kind}://HOST:PORT")
    port = _port(port_text, url)
    bind = _port(query["bind"], url, "bind") if "bind" in query else None
    return Endpoint(kind, host=host, port=port, bind_port=bind)
