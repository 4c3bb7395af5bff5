"""The ground's UDP and TCP port layout of a run, and the checks made before anything binds.

Instance i: the vehicle binds ``vehicle_base + i`` and sends to the ground's ``ground_base + i``
(PX4 SITL's multi-vehicle layout: 14580+i and 14540+i); vehicle-sim's GCS link, as PX4's,
binds 18570+i and streams to QGroundControl's 14550; each vehicle's zenoh session listens on
``zenoh_base + i`` (gcs.run.gamma_zenoh). PX4 fixes these from its instance number, so this is
the one place that says them (gcs.mavlink.conventions holds the constants).
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

from gcs.mavlink.conventions import GCS_LINK_BASE, PX4_GROUND_BASE, PX4_VEHICLE_BASE, QGC_PORT
from gcs.mavlink.endpoint import Endpoint
from gcs.mission.schema import VehicleConfig
from gcs.netutil import free_port_block

__all__ = [
    "Ports",
    "PX4_LAYOUT",
    "WIDE_LAYOUT",
    "port_clashes",
    "free_layout",
    "free_port_args",
    "busy_simulator_ports",
    "busy_tcp_ports",
]


@dataclass(frozen=True)
class Ports:
    """UDP ports: vehicle instance i binds vehicle_base + i, the ground binds ground_base + i."""

    ground_base: int = PX4_GROUND_BASE
    vehicle_base: int = PX4_VEHICLE_BASE
    host: str = "127.0.0.1"
    sim_gcs_base: int = GCS_LINK_BASE
    """vehicle-sim's GCS link for instance i (QGroundControl's, as PX4 SITL's; 0: none)."""

    def ground(self, instance: int) -> int:
        return self.ground_base + instance

    def vehicle(self, instance: int) -> int:
        return self.vehicle_base + instance

    def endpoint(self, instance: int) -> Endpoint:
        """The ground's link to instance i: udp to the vehicle's port, from the ground's."""
        return Endpoint("udp", self.host, self.vehicle(instance), bind_port=self.ground(instance))

    def sim_gcs(self, instance: int) -> int | None:
        """vehicle-sim's GCS link port for the instance, None without one."""
        return self.sim_gcs_base + instance if self.sim_gcs_base else None


PX4_LAYOUT = Ports()
WIDE_LAYOUT = Ports(15000, 16000)
"""For fleets that PX4's layout does not hold, started here: ground 15000+i, vehicle 16000+i
(up to 1,000 vehicles, below the ephemeral ports)."""


def free_layout(n: int, gcs_links: bool = True) -> Ports:
    """A layout with every UDP port of n instances free on loopback now (tests, benchmarks,
    runs side by side); without ``gcs_links`` the simulators get no GCS link. The ports are
    one free block cut in three, so that they cannot overlap (three blocks drawn one after
    another, none of them bound yet, once made a GCS link port a ground port)."""
    base = free_port_block(3 * n)
    return Ports(base, base + n, sim_gcs_base=base + 2 * n if gcs_links else 0)


def free_port_args(n: int, gcs_links: bool = True) -> list[str]:
    """gcs run's port options for :func:`free_layout`, and a free block of zenoh ports."""
    ports = free_layout(n, gcs_links)
    return [
        "--ground-port-base",
        str(ports.ground_base),
        "--vehicle-port-base",
        str(ports.vehicle_base),
        "--zenoh-base-port",
        str(free_port_block(n, socket.SOCK_STREAM)),
        "--sim-gcs-port-base",
        str(ports.sim_gcs_base),
    ]


def port_clashes(ports: Ports, instances: list[int]) -> list[str]:
    """Ports that two uses of one layout would share, one line each: PX4's layout puts the
    ground of instance 40 on the vehicle port of instance 0, and the ground of instance 10 on
    QGroundControl's 14550, which every GCS link streams to."""
    uses: dict[int, str] = {}
    if ports.sim_gcs_base:
        uses[QGC_PORT] = "QGroundControl's port, which the simulators' GCS links stream to"
    clashes = []
    for i in sorted(instances):
        for what, port in (
            ("the ground port", ports.ground(i)),
            ("the vehicle port", ports.vehicle(i)),
            ("the GCS link port", ports.sim_gcs(i)),
        ):
            if port is None:
                continue
            mine = f"{what} of instance {i}"
            if port in uses:
                clashes.append(f"udp {port} is both {uses[port]} and {mine}")
            else:
                uses[port] = mine
    return clashes


def busy_simulator_ports(vehicles: list[VehicleConfig], ports: Ports) -> list[str]:
    """The UDP ports that the simulators to be started would bind but another program holds
    (often a vehicle-sim left over from a run that was killed: it would answer in place of
    the new one, which exits), one line each naming the vehicle, its instance and the port."""
    busy = []
    for v in vehicles:
        wanted = [
            ("its MAVLink", ports.vehicle(v.instance)),
            ("its GCS link", ports.sim_gcs(v.instance)),
        ]
        for what, port in wanted:
            if port is None:
                continue
            exc = _bind_error(socket.SOCK_DGRAM, ports.host, port)
            if exc is not None:
                busy.append(
                    f"{v.name} (instance {v.instance}): udp {ports.host}:{port} for {what} "
                    f"is held by another program ({exc.strerror or exc})"
                )
    return busy


def busy_tcp_ports(wanted: list[tuple[str, str, int]]) -> list[str]:
    """Of (who, host, port) the TCP ports that cannot be listened on now, one line each."""
    busy = []
    for who, host, port in wanted:
        exc = _bind_error(socket.SOCK_STREAM, host, port)
        if exc is not None:
            busy.append(
                f"{who}: tcp {host}:{port} is held by another program ({exc.strerror or exc})"
            )
    return busy


def _bind_error(kind: int, host: str, port: int) -> OSError | None:
    """Why a socket of this kind cannot bind host:port now (None: it can). A TCP probe sets
    SO_REUSEADDR, as listeners do, so a port in TIME_WAIT counts as free."""
    with socket.socket(socket.AF_INET, kind) as probe:
        if kind == socket.SOCK_STREAM:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            return exc
    return None
