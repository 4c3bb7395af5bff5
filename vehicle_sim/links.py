"""A vehicle-sim process's MAVLink links: each instance's API link (PX4 SITL's UDP ports, or a
channel of any kind shared by the instances given the same endpoint: a serial port, TCP,
udpin/udp), the GCS links for QGroundControl, and the impairment of the API links.

Inbound datagrams and frames go to the host's handler (``deliver``: the physics is stepped up
to their arrival there); outbound ones come from the host's streams and replies.
"""

from __future__ import annotations

import asyncio
import functools
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from gcs.mavlink.budget import px4_datarate
from gcs.mavlink.channel import Channel, open_channel
from gcs.mavlink.endpoint import Endpoint
from gcs.mavlink.framing import frame_sysid
from vehicle_sim.impairment import Impairer
from vehicle_sim.instance import VehicleInstance

if TYPE_CHECKING:
    from vehicle_sim.host import HostStats, InstanceConfig

__all__ = ["HostLinks"]

log = logging.getLogger("vehicle_sim")

Deliver = Callable[[VehicleInstance, bytes, Any, str], None]


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, links: HostLinks, inst: VehicleInstance, link: str = "api") -> None:
        self.links, self.inst, self.link = links, inst, link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        links, inst, link = self.links, self.inst, self.link
        if link == "api":
            links.impaired(inst.row, "in", data, lambda: links.deliver(inst, data, addr, link))
        else:
            links.deliver(inst, data, addr, link)

    def error_received(self, exc: Exception) -> None:
        self.links.stats.send_errors += 1


class HostLinks:
    def __init__(
        self,
        configs: list[InstanceConfig],
        instances: list[VehicleInstance],
        stats: HostStats,
        deliver: Deliver,
    ) -> None:
        self.configs, self.instances, self.stats, self.deliver = configs, instances, stats, deliver
        self.transports: dict[int, asyncio.DatagramTransport] = {}
        self.gcs_transports: dict[int, asyncio.DatagramTransport] = {}
        self.gcs_peer: dict[int, tuple[str, int]] = {
            row: (c.gcs.remote_host, c.gcs.remote_port)
            for row, c in enumerate(configs)
            if c.gcs is not None
        }
        """Where each GCS link streams: its configured remote, then whoever spoke to it last."""
        self.channels: dict[Endpoint, Channel] = {}
        """The shared API links (InstanceConfig.link), one per endpoint."""
        self._channel_of: dict[int, Channel] = {}
        self._ground_of: dict[int, int] = {}
        """Each instance's ground program's system id, once a message of it passed."""
        self._sender: int | None = None
        self._impairers: dict[tuple[Any, str], Impairer] = {}
        """Each impaired wire's two directions (InstanceConfig.impairment), by link key."""
        for row, c in enumerate(configs):
            if c.impairment.on:
                key = c.link if c.link is not None else row
                for k, direction in enumerate(("in", "out")):
                    salt = 2 * c.instance + k
                    self._impairers.setdefault((key, direction), Impairer(c.impairment, salt))

    # ------------------------------------------------------------------ open
    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        await self._open_channels()
        for inst in self.instances:
            if inst.row not in self._channel_of:
                p = self.configs[inst.row].ports
                try:
                    transport, _ = await loop.create_datagram_endpoint(
                        lambda inst=inst: _Protocol(self, inst),  # type: ignore[misc]
                        local_addr=(p.bind_host, p.bind_port),
                    )
                except OSError as exc:  # which port, for the one line the CLI says
                    raise OSError(
                        exc.errno,
                        f"udp {p.bind_host}:{p.bind_port} of instance {inst.instance}: "
                        f"{exc.strerror or exc}",
                    ) from exc
                self.transports[inst.row] = transport
                log.info(
                    "vehicle-sim[%d]: sysid %d on udp %s:%d -> %s:%d",
                    inst.instance,
                    inst.sysid,
                    p.bind_host,
                    p.bind_port,
                    p.remote_host,
                    p.remote_port,
                )
            await self._open_gcs_link(inst)

    async def _open_channels(self) -> None:
        """One channel per shared endpoint (a ChannelError names it: the CLI says it)."""
        groups: dict[Endpoint, list[VehicleInstance]] = {}
        for inst in self.instances:
            ep = self.configs[inst.row].link
            if ep is not None:
                groups.setdefault(ep, []).append(inst)
        for ep, insts in groups.items():
            ch = await open_channel(ep, functools.partial(self._on_channel, insts))
            self.channels[ep] = ch
            for inst in insts:
                self._channel_of[inst.row] = ch
                inst.shared_link = len(insts) > 1
                if ep.kind == "serial":  # PX4's data rate on a serial port: half of it
                    inst.limit_datarate(px4_datarate(ep.baud))
                inst.on_heard = functools.partial(self._learn, ch, inst.row)
            log.info("vehicle-sim: sysids %s on %s", ", ".join(str(i.sysid) for i in insts), ep)

    async def _open_gcs_link(self, inst: VehicleInstance) -> None:
        """The GCS link is a convenience beside the API link: a port that is taken (another
        simulator, a PX4 instance) costs a warning, not the vehicle."""
        g = self.configs[inst.row].gcs
        if g is None:
            return
        loop = asyncio.get_running_loop()
        try:
            tr, _ = await loop.create_datagram_endpoint(
                lambda inst=inst: _Protocol(self, inst, "gcs"),  # type: ignore[misc]
                local_addr=(g.bind_host, g.bind_port),
            )
        except OSError as exc:
            log.warning(
                "vehicle-sim[%d]: no GCS link on udp %s:%d (%s)",
                inst.instance,
                g.bind_host,
                g.bind_port,
                exc.strerror or exc,
            )
            return
        self.gcs_transports[inst.row] = tr

    def close(self) -> None:
        for tr in [*self.transports.values(), *self.gcs_transports.values()]:
            tr.close()
        for ch in self.channels.values():
            ch.close()

    # --------------------------------------------------------------- inbound
    def _on_channel(self, insts: list[VehicleInstance], data: bytes, src: Any) -> None:
        """A frame on a shared link: for every instance on it (each keeps what is for it, as
        PX4 on a radio link ignores what is for another system)."""

        def deliver() -> None:
            self._sender = frame_sysid(data)
            for inst in insts:
                self.deliver(inst, data, src, "api")

        self.impaired(self._link_key(insts[0]), "in", data, deliver)

    def _learn(self, ch: Channel, row: int, addr: Any) -> None:
        """An instance accepted a message from ``addr``: its ground is there (set before the
        replies go out, never from unchecked bytes)."""
        if self._sender is not None:
            ch.learn(self._sender, addr)
            self._ground_of[row] = self._sender

    # -------------------------------------------------------------- impaired
    def _link_key(self, inst: VehicleInstance) -> Any:
        """What one impaired wire serves: a shared endpoint, or one instance's own link."""
        ep = self.configs[inst.row].link
        return ep if ep is not None else inst.row

    def impaired(self, key: Any, direction: str, data: bytes, deliver: Callable[[], None]) -> None:
        """``deliver`` when the impaired link delivers ``data`` (at once on a clean link,
        later, or never: vehicle_sim.impairment)."""
        imp = self._impairers.get((key, direction))
        if imp is None:
            deliver()
            return
        loop = asyncio.get_running_loop()  # its clock: call_at keeps the order it is given
        at = imp.arrival(loop.time(), len(data))
        if at is not None:
            loop.call_at(at, deliver)

    # -------------------------------------------------------------- outbound
    def send(self, inst: VehicleInstance, data: bytes) -> None:
        """Out on the instance's API link."""
        if self._impairers:
            self.impaired(self._link_key(inst), "out", data, lambda: self._put(inst, data))
        else:
            self._put(inst, data)  # a clean link: no impairment to look up

    def _put(self, inst: VehicleInstance, data: bytes) -> None:
        ch = self._channel_of.get(inst.row)
        if ch is not None:
            if ch.send(data, self._ground_of.get(inst.row)):
                self.stats.datagrams_out += 1
            else:
                self.stats.send_errors += 1
            return
        cfg = self.configs[inst.row]
        addr = inst.peer or (cfg.ports.remote_host, cfg.ports.remote_port)
        try:
            self.transports[inst.row].sendto(data, addr)
            self.stats.datagrams_out += 1
        except OSError:
            self.stats.send_errors += 1

    def has_gcs(self, row: int) -> bool:
        return row in self.gcs_transports

    def send_gcs(self, inst: VehicleInstance, data: bytes) -> None:
        tr = self.gcs_transports.get(inst.row)
        if tr is None:
            return
        try:
            tr.sendto(data, self.gcs_peer[inst.row])
            self.stats.datagrams_out += 1
        except OSError:
            self.stats.send_errors += 1

    def report_lines(self) -> list[str]:
        return [
            f"impaired link {key} {direction}: passed {imp.stats.passed}, lost "
            f"{imp.stats.lost}, overflowed {imp.stats.overflowed}"
            for (key, direction), imp in self._impairers.items()
        ]
