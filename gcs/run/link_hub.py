"""The ground's MAVLink links to its vehicles: one channel per endpoint, however many vehicles
share it, and every frame routed to its vehicle by the sender's system id.

A telemetry radio or one WiFi port carries several vehicles; PX4 SITL's layout gives each its
own. Either way each :class:`gcs.run.link.VehicleLink` sees only its vehicle's frames. What
the hub cannot route it counts by endpoint and system id (``heard``): a vehicle that is not
in the fleet, or one that answers on another endpoint than the fleet file says. A channel that
serves one vehicle hands it everything, junk included, for its parsers to judge and count, as
when each vehicle had its own socket.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

from gcs.mavlink.channel import Channel, ChannelError, open_channel
from gcs.mavlink.endpoint import Endpoint
from gcs.mavlink.framing import frame_sysid
from gcs.run.link import LinkError, VehicleLink

__all__ = ["LinkHub"]


class LinkHub:
    def __init__(self, links: list[VehicleLink]) -> None:
        self.links = links
        self.endpoints: list[Endpoint] = []
        self._routes: list[dict[int, VehicleLink]] = []
        for link in links:
            if link.endpoint not in self.endpoints:
                self.endpoints.append(link.endpoint)
                self._routes.append({})
            route = self._routes[self.endpoints.index(link.endpoint)]
            if link.sysid in route:
                raise LinkError(
                    f"{route[link.sysid].name} and {link.name}: both system id {link.sysid} "
                    f"on {link.endpoint}"
                )
            # a signed stream of its own on a shared link: every receiver there checks every
            # frame, and two links' timestamps interleaved in one stream read as replays
            link.mav.signing.link_id = len(route)
            route[link.sysid] = link
        self.channels: list[Channel] = []
        self.heard: Counter[tuple[str, int]] = Counter()
        """Frames of a system id that is no vehicle of their endpoint, by (endpoint, system
        id): a vehicle of another endpoint answering here, or one not in the fleet (raw bytes:
        a hint for the one-line error of a vehicle never heard, not a proof)."""
        self.unrouted = 0

    async def open(self) -> None:
        """Open every endpoint; one that cannot be opened is a LinkError naming its vehicles,
        and the ones already open are closed again (nothing half-started)."""
        try:
            for k, ep in enumerate(self.endpoints):
                route = self._routes[k]
                names = ", ".join(link.name for link in route.values())
                try:
                    ch = await open_channel(ep, self._router(k))
                except ChannelError as exc:
                    raise LinkError(f"{names}: {exc} (the ground end of its link)") from exc
                self.channels.append(ch)
                for link in route.values():
                    link.channel = ch
        except BaseException:
            self.close()
            raise

    def _router(self, k: int) -> Any:
        route = self._routes[k]
        only = next(iter(route.values())) if len(route) == 1 else None
        where = str(self.endpoints[k])

        def deliver(data: bytes, source: Any) -> None:
            sysid = frame_sysid(data)
            link = route.get(sysid) if sysid is not None else None
            if link is None:
                if sysid is not None:
                    self.heard[(where, sysid)] += 1
                link = only
            if link is None:
                self.unrouted += 1
                return
            link.on_datagram(data, source)

        return deliver

    def close(self) -> None:
        for link in self.links:
            link.close()
        for ch in self.channels:
            ch.close()  # kept, with their counters, for the summary

    def stats(self) -> list[dict[str, Any]]:
        """Each endpoint's traffic, for the summary (gcs.mavlink.channel.ChannelStats)."""
        return [
            {
                "endpoint": str(self.endpoints[k]),
                "vehicles": [link.name for link in self._routes[k].values()],
                **dataclasses.asdict(ch.stats),
            }
            for k, ch in enumerate(self.channels)
        ]
