"""The link budget: the bytes a second that a MAVLink link must carry for the vehicles on it
at a mission's rates, against what the link can carry. No I/O here.

Per vehicle, what ``gcs run`` asks for and sends:

- in (vehicle to ground): ODOMETRY at ``ODOMETRY_PER_CONTROL`` times the control rate, as
  PX4 sends it at most at EKF2's 100 Hz; HEARTBEAT at 1 Hz; SYS_STATUS and EXTENDED_SYS_STATE
  at 5 Hz and HOME_POSITION at 0.5 Hz (PX4's onboard link, once the service has switched off
  the streams it does not use, gcs.mavlink.px4_streams);
- out: SET_ATTITUDE_TARGET at the control rate, HEARTBEAT at 1 Hz.

Two limits hold. The link as a whole: a telemetry radio shares its air time between the two
directions and loses some of it to framing and error correction, so both directions are added
and ``USABLE`` of the capacity counts as usable. And each vehicle's own sending: PX4 sends at
most its MAVLink data rate on a serial port, by default baud / 20 (half of it), and slows all
its streams but HEARTBEAT down together beyond that (Mavlink::update_rate_mult): ODOMETRY then
comes slower than asked, and the real-time gate refuses the flight.

A frame is MAVLink 2's 12 bytes of header and CRC around the message's whole payload (MAVLink
2 drops trailing zero bytes, so real frames are at most this long), and 13 bytes of signature
with a key. A serial link carries its baud rate over 10 bits a byte (8N1); a fleet file states
the capacity of a link whose baud rate is not its air rate.
Other streams an autopilot is configured to send on that link (a PX4 TELEM port in "normal"
mode sends many) come on top: switch them off on the vehicle (MAV_x_MODE, MAV_x_RATE).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.mavlink.codec import mavlink2

__all__ = [
    "ODOMETRY_PER_CONTROL",
    "EKF2_HZ",
    "USABLE",
    "LinkLoad",
    "frame_bytes",
    "odometry_rate_hz",
    "vehicle_bytes_per_s",
    "link_load",
    "fitting_rate_hz",
    "px4_datarate",
    "PX4_DATARATE_DIVISOR",
]

ODOMETRY_PER_CONTROL = 4
"""ODOMETRY is asked for at 4x the control rate, so that the newest sample is never much older
than a fraction of a period; PX4 (and vehicle-sim) send it at most at EKF2's 100 Hz."""
EKF2_HZ = 100.0
USABLE = 0.8
"""The share of a link's capacity a budget may fill: radios lose air time to framing, error
correction and retransmission, and a link run full queues up latency."""
PX4_DATARATE_DIVISOR = 20
"""PX4's MAVLink data rate on a serial port without MAV_x_RATE: baud / 20 bytes a second."""
SIGNATURE_BYTES = 13
FRAME_OVERHEAD = 12  # MAVLink 2: 10 bytes of header, 2 of CRC
MIN_CONTROL_HZ = 10.0
"""The lowest control rate a mission may ask for (gcs.mission.parse)."""

_IN_FIXED_HZ = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}
_OUT_FIXED_HZ = {mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0}


def frame_bytes(msg_id: int, signed: bool) -> int:
    """The longest frame of a message on the wire."""
    payload = int(mavlink2.mavlink_map[msg_id].unpacker.size)
    return FRAME_OVERHEAD + payload + (SIGNATURE_BYTES if signed else 0)


def odometry_rate_hz(
    control_hz: float,
    asked_hz: float | None = None,
    per_control: float = ODOMETRY_PER_CONTROL,
) -> float:
    """ODOMETRY's rate: as asked (a fleet file's ``odometry_hz``) or ``per_control`` times the
    control rate (4, as gcs run asks), at most EKF2's."""
    return min(asked_hz if asked_hz is not None else per_control * control_hz, EKF2_HZ)


def vehicle_bytes_per_s(control_hz: float, odometry_hz: float, signed: bool) -> tuple[float, float]:
    """(in, out) bytes a second of one vehicle's link."""
    odo = mavlink2.MAVLINK_MSG_ID_ODOMETRY
    sat = mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
    down = frame_bytes(odo, signed) * odometry_hz
    down += sum(frame_bytes(m, signed) * hz for m, hz in _IN_FIXED_HZ.items())
    up = frame_bytes(sat, signed) * control_hz
    up += sum(frame_bytes(m, signed) * hz for m, hz in _OUT_FIXED_HZ.items())
    return down, up


@dataclass(frozen=True)
class LinkLoad:
    endpoint: str
    vehicles: tuple[str, ...]
    in_bytes_per_s: float
    out_bytes_per_s: float
    capacity_bytes_per_s: float | None
    """What the link carries (None: a network link, whose capacity its URL does not say)."""
    vehicle_in_bytes_per_s: float = 0.0
    """The most that one vehicle on it sends."""
    vehicle_in_limit_bytes_per_s: float | None = None
    """What one autopilot sends at most (PX4 on a serial port: baud / 20; None: no limit)."""

    @property
    def total_bytes_per_s(self) -> float:
        return self.in_bytes_per_s + self.out_bytes_per_s

    @property
    def use(self) -> float | None:
        """The share of the capacity the traffic takes (None: no capacity known)."""
        cap = self.capacity_bytes_per_s
        return None if cap is None else self.total_bytes_per_s / cap

    @property
    def vehicle_fits(self) -> bool:
        lim = self.vehicle_in_limit_bytes_per_s
        return lim is None or self.vehicle_in_bytes_per_s <= lim

    @property
    def fits(self) -> bool:
        return (self.use is None or self.use <= USABLE) and self.vehicle_fits


def link_load(
    endpoint: str,
    vehicles: tuple[str, ...],
    control_hz: float,
    odometry_hz: tuple[float, ...],
    signed: bool,
    capacity_bytes_per_s: float | None,
    vehicle_in_limit_bytes_per_s: float | None = None,
) -> LinkLoad:
    """The traffic of the vehicles on one link (``odometry_hz``: each one's ODOMETRY rate)."""
    each = [vehicle_bytes_per_s(control_hz, hz, signed) for hz in odometry_hz]
    return LinkLoad(
        endpoint,
        vehicles,
        sum(d for d, _ in each),
        sum(u for _, u in each),
        capacity_bytes_per_s,
        max((d for d, _ in each), default=0.0),
        vehicle_in_limit_bytes_per_s,
    )


def fitting_rate_hz(
    n_vehicles: int,
    signed: bool,
    capacity_bytes_per_s: float | None,
    vehicle_in_limit_bytes_per_s: float | None,
    asked_odometry_hz: float | None,
    odometry_per_control: float = ODOMETRY_PER_CONTROL,
) -> float | None:
    """The highest whole control rate, at least MIN_CONTROL_HZ, at which n vehicles' traffic
    fits both limits (ODOMETRY as asked, or ``odometry_per_control`` times the rate); None:
    not even MIN_CONTROL_HZ does."""

    def fits(hz: float) -> bool:
        odo = odometry_rate_hz(hz, asked_odometry_hz, odometry_per_control)
        d, u = vehicle_bytes_per_s(hz, odo, signed)
        cap, lim = capacity_bytes_per_s, vehicle_in_limit_bytes_per_s
        return (cap is None or n_vehicles * (d + u) <= USABLE * cap) and (lim is None or d <= lim)

    if not fits(MIN_CONTROL_HZ):
        return None
    lo, hi = MIN_CONTROL_HZ, 1000.0
    if fits(hi):
        return hi
    for _ in range(60):  # the traffic grows with the rate: bisect for the edge
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return float(math.floor(lo))


def px4_datarate(baud: int) -> float:
    """PX4's default MAVLink data rate on a serial port of this baud rate, bytes a second."""
    return baud / PX4_DATARATE_DIVISOR
