"""A small ground-side MAVLink client for the tests (plain sockets, pymavlink codec), and a
helper that starts ``vehicle-sim`` as a real separate process on free loopback ports."""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.netutil import free_port_block


class GroundLink:
    """Binds the ground port; talks to one vehicle at 127.0.0.1:vehicle_port."""

    def __init__(self, ground_port: int, vehicle_port: int, sysid: int = 255) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", ground_port))
        self.sock.settimeout(0.05)
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.mav.robust_parsing = True
        self.parser = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.parser.robust_parsing = True
        self.last: dict[str, Any] = {}
        self.pending: list[Any] = []
        """Messages received and not yet consumed by wait_for (bounded)."""

    def close(self) -> None:
        self.sock.close()

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.vehicle)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.vehicle)

    def poll(self, duration: float) -> list[Any]:
        """Receive for ``duration`` seconds; keep the newest message of each type."""
        end = time.monotonic() + duration
        out = []
        while time.monotonic() < end:
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if isinstance(m, mavlink2.MAVLink_bad_data):
                    continue
                self.last[m.get_type()] = m
                out.append(m)
        self.pending = (self.pending + out)[-5000:]
        return out

    def wait_for(self, mtype: str, timeout: float = 5.0, cond: Any = None) -> Any:
        """The first message of that type (and condition) not yet consumed, waiting for it."""
        end = time.monotonic() + timeout
        while True:
            for k, m in enumerate(self.pending):
                if m.get_type() == mtype and (cond is None or cond(m)):
                    del self.pending[: k + 1]
                    return m
            self.pending.clear()
            if time.monotonic() >= end:
                raise AssertionError(f"no {mtype} within {timeout} s")
            self.poll(0.05)

    def command(self, command: int, *params: float, target: int = 1, timeout: float = 3.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.pending.clear()
        self.send(self.mav.command_long_encode(target, 1, command, 0, *p))
        ack = self.wait_for("COMMAND_ACK", timeout, lambda m: m.command == command)
        return int(ack.result)

    def wait_ready_to_arm(self, timeout: float = 10.0) -> None:
        """Until SYS_STATUS says the pre-arm checks pass (PX4's MAV_SYS_STATUS_PREARM_CHECK),
        as a client of PX4 waits for EKF2 to align before it arms."""
        bit = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
        self.wait_for("SYS_STATUS", timeout, lambda m: m.onboard_control_sensors_health & bit)

    def rates(self, roll: float, pitch: float, yaw: float, thrust: float, target: int = 1) -> None:
        self.send(
            self.mav.set_attitude_target_encode(
                0, target, 1, 128, [1.0, 0.0, 0.0, 0.0], roll, pitch, yaw, thrust
            )
        )


@contextlib.contextmanager
def vehicle_sim(
    *extra: str, count: int = 1
) -> Iterator[tuple[subprocess.Popen[str], list[int], list[int]]]:
    """Start ``vehicle-sim`` on free ports; yields (process, vehicle ports, ground ports)."""
    base = free_port_block(2 * count)  # --count needs consecutive ports
    vports = list(range(base, base + count))
    gports = list(range(base + count, base + 2 * count))
    cmd = [
        sys.executable,
        "-m",
        "vehicle_sim",
        "--bind-port",
        str(vports[0]),
        "--remote-port",
        str(gports[0]),
        "--count",
        str(count),
        *([] if "--gcs-bind-port" in extra else ["--no-gcs-link"]),  # no fixed port in tests
        *extra,
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield proc, vports, gports
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
