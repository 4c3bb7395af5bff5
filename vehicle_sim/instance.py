"""One simulated vehicle on the wire: inbound MAVLink by a dict of handlers, PX4's answers.

No sockets here: :meth:`VehicleInstance.handle_datagram` takes bytes and returns what to send
back; the host owns the UDP endpoints, the clock and the physics.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.codec import DatagramParser, ErrorCounter, mavlink2, new_mav
from gcs.mavlink.conventions import MISSION_START_COMMAND
from gcs.mavlink.hot import HotDecoder, finite_fields
from gcs.mavlink.px4_modes import BASE_CUSTOM_ENABLED, LAND, TAKEOFF, FlightMode
from gcs.mavlink.signing import Verifier, keep_up_with_wall_clock, sign_outgoing
from vehicle_sim.mavlink import telemetry
from vehicle_sim.mavlink.outbox import Outbox
from vehicle_sim.mavlink.streams import LinkStreams
from vehicle_sim.px4.commander import FORCE_DISARM, Commander, Result, Setpoint
from vehicle_sim.px4.params import INT32, ParamTable

__all__ = ["VehicleInstance", "Ports"]

log = logging.getLogger("vehicle_sim")

ATTITUDE_IGNORE = 128
THROTTLE_IGNORE = 64
ROLL_RATE_IGNORE, PITCH_RATE_IGNORE, YAW_RATE_IGNORE = 1, 2, 4
MAX_RATE = 20.0  # rad/s: larger body-rate setpoints are clamped (and counted)


@dataclass(frozen=True)
class Ports:
    """PX4 multi-vehicle SITL scheme: instance i binds 14580+i and sends to 14540+i."""

    bind_host: str
    bind_port: int
    remote_host: str
    remote_port: int

    @staticmethod
    def for_instance(i: int, host: str = "127.0.0.1") -> Ports:
        return Ports(host, 14580 + i, host, 14540 + i)


@dataclass
class VehicleInstance:
    row: int
    """Row of this vehicle in the host's batched model."""
    instance: int
    sysid: int
    params: ParamTable
    commander: Commander
    compid: int = 1
    peer: tuple[str, int] | None = None
    """The ground program's address, learned from its first valid packet."""
    signing_key: bytes | None = field(default=None, repr=False)
    """MAVLink 2 signing key: sign everything, accept unsigned HEARTBEAT/RADIO_STATUS only."""
    shared_link: bool = False
    """The API link carries other systems too (a radio): what is for them is not an error."""
    on_heard: Callable[[Any], None] | None = None
    """Told the sender's address of each message that passed the checks (the host's shared
    link learns where its ground is)."""

    def __post_init__(self) -> None:
        self.mav = new_mav(self.sysid, self.compid)
        self.errors = ErrorCounter(f"vehicle-sim[{self.instance}] sysid {self.sysid}")
        verifier = None
        if self.signing_key is not None:
            sign_outgoing(self.mav, self.signing_key, link_id=self.instance)
            verifier = Verifier(self.signing_key)
        self.out = Outbox(self.mav)
        """Every frame this vehicle sends, numbered per link."""
        self.parser = DatagramParser(new_mav(self.sysid, self.compid), self.errors, verifier)
        self.hot = HotDecoder([mavlink2.MAVLink_set_attitude_target_message], verifier)
        """SET_ATTITUDE_TARGET, 100 times a second a vehicle, without pymavlink's objects."""
        self.received = 0
        signed, first = self.signing_key is not None, (False, self.commander.mode)
        self.link_streams = {
            "api": LinkStreams(telemetry.DEFAULT_RATES_HZ, signed, True, first),
            "gcs": LinkStreams(telemetry.GCS_RATES_HZ, signed, False, first),
        }
        """The streams of the API link and of the GCS link (PX4 SITL: udp 18570+i -> 14550,
        for QGroundControl)."""
        self._link = "api"
        """The link the datagram being handled came in by ("api" or "gcs")."""
        self._handlers: dict[str, Callable[[Any, float], list[bytes]]] = {
            "HEARTBEAT": self._ignore,
            "COMMAND_LONG": self._command_long,
            "SET_ATTITUDE_TARGET": self._set_attitude_target,
            "PARAM_REQUEST_LIST": self._param_request_list,
            "PARAM_REQUEST_READ": self._param_request_read,
            "PARAM_SET": self._param_set,
            "TIMESYNC": self._timesync,
            "SYSTEM_TIME": self._ignore,
            "RADIO_STATUS": self._ignore,
            "PING": self._ignore,
        }
        self._unhandled_logged: set[str] = set()
        # set by the host before each datagram: its clock
        self.now = 0.0
        self.mission_t0: float | None = None
        """Simulator time of mission t = 0, once the ground service has said it."""
        self.boot_us = 0
        self.view: Callable[[], telemetry.Snapshot] | None = None
        """The vehicle's state now, built by the host when a handler or a stream needs it."""

    # --------------------------------------------------------------- inbound
    def handle_datagram(self, data: bytes, addr: tuple[str, int], link: str = "api") -> list[bytes]:
        """The replies to one datagram, for its sender; ``link`` says which endpoint it came
        in by (the API link learns its ground program's address, the GCS link answers each)."""
        out: list[bytes] = []
        self._link = link
        hot = self.hot.decode(data)
        if hot is not None:  # wire order: time, q (4), rates (3), thrust, target, type_mask
            self._heard(addr, link)
            f = hot.fields
            self._setpoint(f[9], f[10], f[11], f[5:8], f[8], f[1:5], self.now)
            return out
        for msg in self.parser.parse(data):
            self._heard(addr, link)
            name = msg.get_type()
            handler = self._handlers.get(name)
            if handler is None:
                if name not in self._unhandled_logged:
                    self._unhandled_logged.add(name)
                    log.info("vehicle-sim[%d]: ignoring %s messages", self.instance, name)
                self.errors.counts["ignored message"] += 1
                continue
            out.extend(handler(msg, self.now))
        return out

    def _heard(self, addr: tuple[str, int], link: str) -> None:
        """One valid message received: counted; the API link learns its ground's address."""
        self.received += 1
        if link == "api":
            if self.peer is None:
                self.peer = addr
            if self.on_heard is not None:
                self.on_heard(addr)

    def _ignore(self, msg: Any, t: float) -> list[bytes]:
        return []

    def _for_me(self, target_system: int, target_component: int | None = None) -> bool:
        ok = target_system in (0, self.sysid) and (
            target_component is None or target_component in (0, self.compid)
        )
        if not ok and not self.shared_link:
            self.errors("message for another system", f"target {target_system}")
        return ok

    def _ack(self, msg: Any, command: int, result: int) -> list[bytes]:
        ack = self.mav.command_ack_encode(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        return [self.out.pack(ack, self._link)]

    def _command_long(self, msg: Any, t: float) -> list[bytes]:
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        c = msg.command
        # unused parameters may be NaN (MAVSDK sends them so); the ones a command needs must not
        needed = {
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: (msg.param1,),
            mavlink2.MAV_CMD_DO_SET_MODE: (msg.param1, msg.param2),
            mavlink2.MAV_CMD_REQUEST_MESSAGE: (msg.param1,),
            mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL: (msg.param1, msg.param2),
            MISSION_START_COMMAND: (msg.param1,),
        }.get(c, ())
        if not all(math.isfinite(p) for p in needed):
            self.errors("non-finite command parameter", f"command {c}")
            return self._ack(msg, c, Result.DENIED)

        def finite(v: float) -> float:
            return v if math.isfinite(v) else 0.0

        cm = self.commander
        extra: list[telemetry.Built] = []  # sent after the ACK, packed after it (signed in order)
        if c == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            landed = self.snapshot().landed
            result = cm.arm(msg.param1 >= 0.5, finite(msg.param2) == FORCE_DISARM, landed, t)
        elif c == mavlink2.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & BASE_CUSTOM_ENABLED:
                result = Result.UNSUPPORTED
            else:
                result = self._set_mode(FlightMode(int(msg.param2), int(finite(msg.param3))), t)
        elif c == mavlink2.MAV_CMD_NAV_TAKEOFF:
            result = self._set_mode(TAKEOFF, t)
        elif c == mavlink2.MAV_CMD_NAV_LAND:
            result = self._set_mode(LAND, t)
        elif c == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            msg_id = int(msg.param1)
            if msg_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                extra = [telemetry.autopilot_version(self.sysid)]
                result = Result.ACCEPTED
            elif msg_id in telemetry.BUILDERS:
                extra = [telemetry.BUILDERS[msg_id](self.snapshot())]
                result = Result.ACCEPTED
            else:
                result = Result.UNSUPPORTED
        elif c == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            extra = [telemetry.autopilot_version(self.sysid)]
            result = Result.ACCEPTED
        elif c == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self.link_streams[self._link].set_interval(int(msg.param1), msg.param2, t)
        elif c == MISSION_START_COMMAND:
            # this simulator's extension: mission time t = 0 falls param1 seconds from now;
            # the disturbance windows are in mission time
            self.mission_t0 = t + msg.param1
            result = Result.ACCEPTED
        else:
            result = Result.UNSUPPORTED
        acks = self._ack(msg, c, result)
        return acks + [self.out.pack(telemetry.message(b), self._link) for b in extra]

    def _set_mode(self, mode: FlightMode, t: float) -> int:
        s = self.snapshot()
        return self.commander.set_mode(mode, t, s.pos_ned, s.yaw_rad)

    def limit_datarate(self, bytes_per_s: float | None) -> None:
        """The API link's data rate, bytes a second (PX4: a serial port's baud / 20; None: no
        limit, as on SITL's UDP): beyond it the streams are slowed down together, as PX4's rate
        multiplier does."""
        self.link_streams["api"].limit_datarate(bytes_per_s)

    def _set_attitude_target(self, msg: Any, t: float) -> list[bytes]:
        self._setpoint(
            msg.target_system,
            msg.target_component,
            msg.type_mask,
            (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
            msg.thrust,
            tuple(msg.q),
            t,
        )
        return []

    def _setpoint(
        self,
        target_system: int,
        target_component: int,
        mask: int,
        rates_frd: tuple[float, ...],
        thrust: float,
        q: tuple[float, ...],
        t: float,
    ) -> None:
        """A SET_ATTITUDE_TARGET's fields, however it was decoded (plain floats: this runs
        for every command of every vehicle)."""
        if not self._for_me(target_system, target_component):
            return
        if not finite_fields(*rates_frd, thrust, *q):
            self.errors("non-finite setpoint", "NaN or inf in SET_ATTITUDE_TARGET")
            return
        if not mask & ATTITUDE_IGNORE:
            n = math.sqrt(sum(c * c for c in q))
            if n < 1e-6:
                self.errors("invalid attitude setpoint", "zero quaternion")
                return
            attitude_q: NDArray[np.float64] | None = np.array(q, dtype=float) / n
        else:
            attitude_q = None
            if mask & (ROLL_RATE_IGNORE | PITCH_RATE_IGNORE):
                # PX4 needs both roll and pitch rates when the attitude is ignored
                self.errors("unsupported type_mask", f"{mask}")
                return
        rates = [float(r) for r in rates_frd]
        if mask & YAW_RATE_IGNORE:
            rates[2] = 0.0
        if any(abs(r) > MAX_RATE for r in rates):
            self.errors("body rate clamped", f"|rate| > {MAX_RATE} rad/s")
            rates = [min(max(r, -MAX_RATE), MAX_RATE) for r in rates]
        prev = self.commander.setpoint
        if mask & THROTTLE_IGNORE:
            thrust = prev.thrust if prev else 0.0
        else:
            thrust = float(thrust)
            if not 0.0 <= thrust <= 1.0:
                self.errors("thrust clamped", f"{thrust:g} outside 0..1")
                thrust = min(max(thrust, 0.0), 1.0)
        self.commander.on_setpoint(Setpoint(t, np.array(rates), thrust, attitude_q))

    # ------------------------------------------------------------ parameters
    def _param_value(self, name: str) -> bytes:
        spec = self.params.specs[name]
        value = self.params[name]
        if spec.type == INT32:
            # MAVLink's bytewise encoding of an int32 inside the float field (PARAM_ENCODE_BYTEWISE)
            value = float(np.frombuffer(np.int32(int(value)).tobytes(), dtype=np.float32)[0])
        m = self.mav.param_value_encode(
            name.encode(), value, spec.type, len(self.params.names), self.params.index(name)
        )
        return self.out.pack(m, self._link)

    def _param_request_list(self, msg: Any, t: float) -> list[bytes]:
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        return [self._param_value(n) for n in self.params.names]

    def _param_id(self, raw: Any) -> str:
        return raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)

    def _param_request_read(self, msg: Any, t: float) -> list[bytes]:
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        name = self._param_id(msg.param_id).rstrip("\x00")
        if msg.param_index >= 0:
            if msg.param_index >= len(self.params.names):
                self.errors("unknown parameter", f"index {msg.param_index}")
                return []
            name = self.params.names[msg.param_index]
        if name not in self.params.specs:
            self.errors("unknown parameter", name)
            return []
        return [self._param_value(name)]

    def _param_set(self, msg: Any, t: float) -> list[bytes]:
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        name = self._param_id(msg.param_id).rstrip("\x00")
        spec = self.params.specs.get(name)
        if spec is None:
            self.errors("unknown parameter", name)
            return []
        value = float(msg.param_value)
        if spec.type == INT32:
            value = float(np.frombuffer(np.float32(msg.param_value).tobytes(), dtype=np.int32)[0])
        if not math.isfinite(value) or not self.params.set(name, value):
            self.errors("parameter set refused", f"{name} = {value!r}")
        return [self._param_value(name)]

    def _timesync(self, msg: Any, t: float) -> list[bytes]:
        if msg.tc1 != 0:
            return []  # a reply to someone else's request
        now_ns = self.boot_us * 1000
        return [self.out.pack(self.mav.timesync_encode(now_ns, msg.ts1), self._link)]

    # --------------------------------------------------------------- outbound
    def snapshot(self) -> telemetry.Snapshot:
        """The state now, from the host (see ``view``)."""
        if self.view is None:
            raise RuntimeError(f"vehicle-sim[{self.instance}]: no host gives this vehicle a view")
        return self.view()

    def due_streams(
        self, t: float, links: tuple[str, ...] = ("api",)
    ) -> dict[str, list[int]] | None:
        """The stream messages due now on each of ``links`` (each stream moved on), or None."""
        state = (self.commander.armed, self.commander.mode)
        due = {link: self.link_streams[link].due(t, state) for link in links}
        return due if any(due.values()) else None

    def stream_frames(
        self, due: dict[str, list[int]], ready: Mapping[int, bytes] | None = None
    ) -> dict[str, list[bytes]]:
        """The frames of ``due`` (:meth:`due_streams`), with the payloads ``ready`` made for
        many vehicles at once (telemetry.BATCHED)."""
        keep_up_with_wall_clock(self.mav)
        return self.out.streams(due, self.snapshot, ready or {})

    def next_due(self, link: str = "api") -> float:
        """When the next message of a link's streams falls due, s."""
        return self.link_streams[link].next_due()
