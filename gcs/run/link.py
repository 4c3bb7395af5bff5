"""One vehicle's MAVLink 2 connection from the ground: handlers by message type, over a channel
of any kind (gcs.mavlink.channel) that it may share with other vehicles (gcs.run.link_hub).

The link keeps the newest ODOMETRY (converted to NED velocity when it arrives in BODY_FRD, as
PX4 sends it) with the arrival time of its datagram, the newest HEARTBEAT and landed state, and
resolves COMMAND_ACK and PARAM_VALUE replies for the service's awaited requests.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.mavlink.channel import Channel
from gcs.mavlink.codec import DatagramParser, ErrorCounter, mavlink2, new_mav
from gcs.mavlink.conventions import firmware_text
from gcs.mavlink.endpoint import Endpoint
from gcs.mavlink.hot import HotDecoder, HotEncoder, hot_message, single_frame_msgid
from gcs.mavlink.px4_streams import PX4_ONBOARD_EXTRAS
from gcs.mavlink.signing import Verifier, keep_up_with_wall_clock, sign_outgoing
from gcs.run.bootwatch import BootWatch
from gcs.run.link_requests import LinkError, RequestLink
from gcs.run.odometry import Odometry, odometry_row
from gcs.run.truth import TruthFeed

__all__ = ["VehicleLink", "Odometry", "LinkError"]

GCS_SYSID = 255
GCS_COMPID = 190
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000
"""SYS_STATUS health bit: the autopilot's pre-arm checks pass (PX4 sets it)."""
SET_ATTITUDE_TARGET = mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
ODOMETRY = mavlink2.MAVLINK_MSG_ID_ODOMETRY
IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)
"""SET_ATTITUDE_TARGET's q where type_mask ignores the attitude (body rates only)."""
HOT_OUT = HotEncoder([mavlink2.MAVLink_set_attitude_target_message])
"""What the ground sends hundreds of times a second, framed without pymavlink's objects."""


class VehicleLink(RequestLink):
    def __init__(
        self,
        name: str,
        sysid: int,
        endpoint: Endpoint,
        clock: Callable[[], float] = time.perf_counter,
        signing_key: bytes | None = None,
        autopilot: int | None = None,
        expected_firmware: str | None = None,
        odometry_hz: float | None = None,
    ) -> None:
        super().__init__()
        self.name = name
        self.sysid = sysid
        self.endpoint = endpoint
        """Where the vehicle is (PX4 SITL's layout: udp to its port, bound to the ground's)."""
        self.autopilot = autopilot
        """The MAV_AUTOPILOT its heartbeat must carry (a fleet file's ``autopilot``)."""
        self.firmware: str | None = None
        """major.minor.patch of its AUTOPILOT_VERSION, once asked for (check_firmware)."""
        self.expected_firmware = expected_firmware
        """The version the fleet file says it runs (None: any)."""
        self.odometry_hz = odometry_hz
        """ODOMETRY's rate asked on this link (a fleet file's; None: from the control rate)."""
        self.channel: Channel | None = None
        """The open link to it, set by the hub (gcs.run.link_hub), maybe shared with others."""
        self.clock = clock
        self._codec(signing_key)
        self.odometry_row: tuple[float, ...] | None = None
        """The newest valid ODOMETRY as the control loop takes it, 13 plain floats: position
        NED (3), velocity NED (3), unit quaternion NED->FRD (4), body rates FRD (3). At 100s of
        samples a second per vehicle, numpy arrays are made only for those that are used."""
        self.odometry_usec = 0
        self.odometry_at = -math.inf
        """Local clock when the newest valid ODOMETRY's datagram arrived, s."""
        self.odometry_count = 0
        """ODOMETRY samples received (the real-time gate's rate)."""
        self._odometry_arrays: Odometry | None = None
        self.truth = TruthFeed()
        """The vehicle's simulated truth, where it sends one (ask_for_truth)."""
        self.heartbeat: Any = None
        self.heartbeat_at = -math.inf
        self.heartbeat_count = 0
        self.first_heartbeat_at: float | None = None
        self.landed_state = 0
        self.ready_to_arm: bool | None = None
        """The pre-arm bit of the newest SYS_STATUS (None: the vehicle reports none)."""
        self.boot = BootWatch()
        self.restarted_at: float | None = None
        """Local time of the newest confirmed restart of the vehicle's autopilot."""
        self.round_trips_s: list[float] = []
        """MAVLink round trips measured by TIMESYNC (request_timesync), s."""
        self._timesync_sent: dict[int, float] = {}
        self.commands_sent = 0
        self.datagrams_in = 0
        self.accepted = 0
        """Messages from the vehicle that passed the checks (CRC, signature, system id)."""
        self._handlers, self._known_ignored, self._ignored_ids = self._message_tables()
        self.ignored = 0
        """Datagrams of one message that the service does not use, dropped unparsed."""

    def _codec(self, signing_key: bytes | None) -> None:
        """The link's encoder, parsers and error counts; with a key, every frame out signed
        and every frame in checked."""
        self.mav = new_mav(GCS_SYSID, GCS_COMPID)
        # PX4 streams messages of its own dialect (EVENT, 410, and others) that pymavlink's
        # common dialect does not know: counted, not worth a warning
        self.errors = ErrorCounter(
            f"gcs link {self.name}", quiet=frozenset({"unknown message", "unhandled message"})
        )
        self.verifier: Verifier | None = None
        if signing_key is not None:
            sign_outgoing(self.mav, signing_key, link_id=0)
            self.verifier = Verifier(signing_key)
        self.parser = DatagramParser(new_mav(GCS_SYSID, GCS_COMPID), self.errors, self.verifier)
        self.hot = HotDecoder(
            [mavlink2.MAVLink_odometry_message, mavlink2.MAVLink_hil_state_quaternion_message],
            self.verifier,
        )

    def _message_tables(
        self,
    ) -> tuple[dict[str, Callable[[Any, float], None]], set[str], frozenset[int]]:
        """The handler of each message the service uses; the messages it knows and ignores,
        by name and (those pymavlink's dialect has) by id, dropped before parsing."""
        handlers: dict[str, Callable[[Any, float], None]] = {
            "ODOMETRY": self._odometry,
            "HEARTBEAT": self._heartbeat,
            "EXTENDED_SYS_STATE": self._extended_sys_state,
            "SYS_STATUS": self._sys_status,
            "COMMAND_ACK": self._command_ack,
            "PARAM_VALUE": self._param_value,
            "TIMESYNC": self._timesync,
            "AUTOPILOT_VERSION": self._autopilot_version,
            "HIL_STATE_QUATERNION": self.truth.on_state,
            "GPS_GLOBAL_ORIGIN": self.truth.on_origin,
        }
        ignored = {
            "ATTITUDE_QUATERNION",
            "LOCAL_POSITION_NED",
            "HOME_POSITION",
            "ATTITUDE",
            "STATUSTEXT",
            *PX4_ONBOARD_EXTRAS,
        } - handlers.keys()
        ids = frozenset(
            getattr(mavlink2, f"MAVLINK_MSG_ID_{n}")
            for n in ignored
            if hasattr(mavlink2, f"MAVLINK_MSG_ID_{n}")
        )
        return handlers, ignored, ids

    def close(self) -> None:
        """Cancel what waits for a reply (the hub closes the channel)."""
        self.channel = None
        self.cancel_requests()

    def traffic_mark(self) -> Any:
        return self.datagrams_in, self.accepted, self.ignored, Counter(self.errors.counts)

    def traffic_since(self, mark: Any) -> str:
        frames, accepted, ignored, errors = mark
        said = (
            f"{self.datagrams_in - frames} frames from it, {self.accepted - accepted} accepted, "
            f"{self.ignored - ignored} of unused messages"
        )
        rejected = self.errors.counts - errors
        return said + "".join(f", {n} {kind}" for kind, n in sorted(rejected.items()))

    # ---------------------------------------------------------------- inbound
    def on_datagram(self, data: bytes, addr: Any) -> None:
        """One datagram (or one frame of a stream) from ``addr``, the channel's source."""
        now = self.clock()
        self.datagrams_in += 1
        if single_frame_msgid(data) in self._ignored_ids:
            self.ignored += 1  # not parsed: at 64 vehicles they cost more than ODOMETRY did
            return
        hot = self.hot.decode(data)
        if hot is not None:  # ODOMETRY and the truth, the streams that count (gcs.mavlink.hot)
            if hot.sysid != self.sysid:
                self.errors("message from another system", f"sysid {hot.sysid}")
                return
            f = hot.fields
            self._heard(addr)
            if hot.msgid == ODOMETRY:
                # wire order: time, x y z, q, v, rates, covariances, frames
                self._odometry_sample(f[0], f[1:8], f[8:11], f[11:14], f[57], now)
            else:  # HIL_STATE_QUATERNION: time, q, rates, lat lon alt, vx vy vz, ...
                self.truth.on_fields(f[8], f[9], f[10], f[11], f[12], f[13], now)
            return
        for msg in self.parser.parse(data):
            if msg.get_srcSystem() != self.sysid:
                self.errors("message from another system", f"sysid {msg.get_srcSystem()}")
                continue
            self._heard(addr)
            h = self._handlers.get(msg.get_type())
            if h is not None:
                h(msg, now)
            elif msg.get_type() not in self._known_ignored:
                self.errors("unhandled message", msg.get_type())

    def _heard(self, addr: Any) -> None:
        """A checked message of this vehicle came from ``addr``: its replies go there."""
        self.accepted += 1
        ch = self.channel
        if ch is not None and ch.peers.get(self.sysid) != addr:
            ch.learn(self.sysid, addr)

    def _odometry(self, m: Any, now: float) -> None:
        pose = (m.x, m.y, m.z, *m.q)
        vel = (m.vx, m.vy, m.vz)
        rates = (m.rollspeed, m.pitchspeed, m.yawspeed)
        self._odometry_sample(m.time_usec, pose, vel, rates, m.child_frame_id, now)

    def _odometry_sample(
        self,
        time_usec: int,
        pose: tuple[float, ...],
        vel: tuple[float, ...],
        rates: tuple[float, ...],
        child_frame: int,
        now: float,
    ) -> None:
        """pose: x y z (NED) and q (NED -> FRD); vel in NED, or in FRD when ``child_frame`` is
        BODY_FRD (PX4); plain floats, checked without numpy (this runs for every sample)."""
        row = odometry_row(pose, vel, rates, child_frame)
        if row is None:
            self.errors("invalid odometry", "non-finite or zero quaternion")
            return
        self.odometry_row = row
        self.odometry_usec = time_usec
        self.odometry_at = now
        self.odometry_count += 1
        self._odometry_arrays = None
        if self.boot.feed(time_usec * 1e-6, now):
            self.restarted_at = now

    @property
    def odometry(self) -> Odometry | None:
        """The newest valid ODOMETRY as arrays (made once per sample, when asked for)."""
        if self._odometry_arrays is None and self.odometry_row is not None:
            self._odometry_arrays = Odometry.from_row(
                self.odometry_row, self.odometry_usec, self.odometry_at
            )
        return self._odometry_arrays

    def _heartbeat(self, m: Any, now: float) -> None:
        self.heartbeat = m
        self.heartbeat_at = now
        self.heartbeat_count += 1
        if self.first_heartbeat_at is None:
            self.first_heartbeat_at = now

    def _extended_sys_state(self, m: Any, now: float) -> None:
        self.landed_state = m.landed_state

    def _sys_status(self, m: Any, now: float) -> None:
        # PX4 sets the pre-arm bit in the health field only (not in present or enabled)
        bit = MAV_SYS_STATUS_PREARM_CHECK
        declared = (m.onboard_control_sensors_present | m.onboard_control_sensors_enabled) & bit
        px4 = self.heartbeat is not None and self.heartbeat.autopilot == mavlink2.MAV_AUTOPILOT_PX4
        if declared or px4 or m.onboard_control_sensors_health & bit:
            self.ready_to_arm = bool(m.onboard_control_sensors_health & bit)

    def request_timesync(self) -> None:
        """A TIMESYNC request (tc1 = 0, ts1 = our clock in ns); its reply echoes ts1, so the
        round trip is what passed since: the link's latency both ways, and the vehicle's."""
        ts1 = int(self.clock() * 1e9)
        if len(self._timesync_sent) > 64:  # unanswered ones (a lost reply) do not pile up
            self._timesync_sent.clear()
        self._timesync_sent[ts1] = self.clock()
        self._send(self.mav.timesync_encode(0, ts1))

    def _timesync(self, m: Any, now: float) -> None:
        sent = self._timesync_sent.pop(int(m.ts1), None) if m.tc1 != 0 else None
        if sent is not None:
            self.round_trips_s.append(now - sent)

    def _autopilot_version(self, m: Any, now: float) -> None:
        self.firmware = firmware_text(int(m.flight_sw_version))

    def unsigned_reason(self, evidence: int = 10) -> str | None:
        """With a key: why the vehicle cannot be flown, once ``evidence`` of its messages came
        unsigned and none signed (its heartbeat is allowed unsigned, the rest is not); else
        None."""
        v = self.verifier
        unsigned = self.errors.counts.get("unsigned message", 0)
        if v is None or v.signed or unsigned < evidence:
            return None
        return (
            f"{self.name}: its MAVLink comes unsigned ({unsigned} messages rejected) though "
            "the mission signs it: its autopilot does not have the key (PX4 v1.16 has no "
            "MAVLink signing at all); load the key on it, or fly unsigned on a link you trust "
            "(--insecure, no key)"
        )

    async def check_firmware(self) -> None:
        """Ask for AUTOPILOT_VERSION; a LinkError where it is not the one expected."""
        want = self.expected_firmware
        if want is None:
            return
        await self.command(
            mavlink2.MAV_CMD_REQUEST_MESSAGE, float(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        )
        for _ in range(20):  # the message follows its ACK
            if self.firmware is not None:
                break
            await asyncio.sleep(0.05)
        got = self.firmware
        if got is None or not (got == want or got.startswith(want + ".")):
            raise LinkError(
                f"{self.name}: its AUTOPILOT_VERSION says firmware {got or 'nothing'}, the "
                f"fleet file says {want}"
            )

    # --------------------------------------------------------------- outbound
    def _send(self, msg: Any) -> None:
        """Out on the channel to this vehicle (a frame the channel cannot send yet, or drops,
        is counted there: gcs.mavlink.channel.ChannelStats). Frames are numbered 0..255 and
        round again, as every MAVLink sender numbers them (the autopilot counts its received
        loss by the gaps; pymavlink's ``send`` numbers them so, ``pack`` does not)."""
        keep_up_with_wall_clock(self.mav)
        if self.channel is not None:
            self.channel.send(msg.pack(self.mav), self.sysid)
            self.mav.seq = (self.mav.seq + 1) & 0xFF

    def _send_hot(self, msg_id: int, args: tuple[Any, ...]) -> None:
        """A message of HOT_OUT by its ``<name>_encode`` arguments, framed without pymavlink's
        objects where the link does not sign (byte for byte pymavlink's frame: the command
        stream, hundreds a second a fleet), else as :meth:`_send`."""
        if self.mav.signing.sign_outgoing or self.channel is None:
            self._send(hot_message(msg_id, args))
            return
        mav = self.mav
        frame = HOT_OUT.frame(
            msg_id, HOT_OUT.payload(msg_id, args), mav.seq, mav.srcSystem, mav.srcComponent
        )
        self.channel.send(frame, self.sysid)
        mav.seq = (mav.seq + 1) & 0xFF

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat is not None and self.heartbeat.base_mode & 128)

    @property
    def main_mode(self) -> int:
        return 0 if self.heartbeat is None else (self.heartbeat.custom_mode >> 16) & 0xFF

    @property
    def landed(self) -> bool:
        return self.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND

    def send_heartbeat(self) -> None:
        self._send(
            self.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_GCS,
                mavlink2.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink2.MAV_STATE_ACTIVE,
            )
        )

    def send_rates(self, rates_frd: Sequence[float] | NDArray[np.float64], thrust: float) -> None:
        """SET_ATTITUDE_TARGET, type_mask ATTITUDE_IGNORE: body rates (FRD) and thrust 0..1."""
        ms = int(self.clock() * 1000) & 0xFFFFFFFF
        r = rates_frd.tolist() if isinstance(rates_frd, np.ndarray) else rates_frd
        self._send_hot(
            SET_ATTITUDE_TARGET,
            (ms, self.sysid, 1, 128, IDENTITY_Q, r[0], r[1], r[2], float(thrust)),
        )
        self.commands_sent += 1

    def send_position_target(
        self,
        pos_ned: NDArray[np.float64],
        vel_ned: NDArray[np.float64],
        acc_ned: NDArray[np.float64],
        yaw_ned: float,
        type_mask: int,
    ) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: PX4's own position controller's setpoint (for the
        peer benchmark, gcs.tools.px4_peer)."""
        ms = int(self.clock() * 1000) & 0xFFFFFFFF
        pva = [float(c) for x in (pos_ned, vel_ned, acc_ned) for c in np.asarray(x, dtype=float)]
        frame = mavlink2.MAV_FRAME_LOCAL_NED
        self._send(
            self.mav.set_position_target_local_ned_encode(
                ms, self.sysid, 1, frame, type_mask, *pva, float(yaw_ned), 0.0
            )
        )
        self.commands_sent += 1
