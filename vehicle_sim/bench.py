"""``python -m vehicle_sim.bench``: how many instances one vehicle-sim process sustains.

For K = 1, 2, 4, ... instances hosted in one process (batched physics at 250 Hz, the API
link's default telemetry, PX4 v1.16's: vehicle_sim.mavlink.telemetry.DEFAULT_RATES_HZ), run
for a few seconds of wall time and print the physics clock against the wall
clock, late and skipped steps, and the telemetry a separate sink process actually received.
An instance count is sustained when no step was skipped, the physics clock kept within 1 % of
the wall clock, the process used under 90 % of one core and the sink got at least 90 % of the
expected telemetry (a stall of the machine itself loses the messages that fell due during it).
The largest stall of a bare asyncio loop on the same machine is printed first, as the baseline.
Figures, not a test.
"""

from __future__ import annotations

import argparse
import asyncio
import selectors
import socket
import subprocess
import sys
import time

from gcs.netutil import free_port_block
from vehicle_sim.host import PHYSICS_HZ, InstanceConfig, VehicleHost
from vehicle_sim.instance import Ports
from vehicle_sim.mavlink.telemetry import DEFAULT_RATES_HZ
from vehicle_sim.model import QuadParams

TELEMETRY_HZ_PER_VEHICLE = sum(DEFAULT_RATES_HZ.values())
"""The frames a second an instance sends on its API link when nobody asks for other rates
(its streams start at these rates: vehicle_sim.mavlink.streams.LinkStreams)."""


def sink(ports: list[int], w0: float, w1: float) -> None:
    """Drain UDP datagrams on the ports until monotonic time w1 (the clock is system-wide);
    print how many arrived in [w0, w1]."""
    sel = selectors.DefaultSelector()
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", p))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
    print("ready", flush=True)
    count = 0
    while time.monotonic() < w1 + 0.5:
        for key, _ in sel.select(timeout=0.05):
            sock: socket.socket = key.fileobj  # type: ignore[assignment]
            try:
                while True:
                    sock.recv(65535)
                    if w0 <= time.monotonic() <= w1:
                        count += 1
            except BlockingIOError:
                pass
    print(count, flush=True)


async def _run_host(host: VehicleHost, w0: float, w1: float) -> dict[str, float]:
    """Run the host; physics figures are taken over the window [w0, w1] (after warm-up)."""
    stop = asyncio.Event()
    task = asyncio.create_task(host.run(stop))
    await asyncio.sleep(max(0.0, w0 - time.monotonic()))
    st = host.stats
    host.stats.max_lag_s = 0.0
    start = (time.monotonic(), host.t, st.late_steps, st.skipped_steps, time.process_time())
    await asyncio.sleep(max(0.0, w1 - time.monotonic()))
    end = (time.monotonic(), host.t, st.late_steps, st.skipped_steps, time.process_time())
    stop.set()
    await task
    return {
        "physics_over_wall": (end[1] - start[1]) / (end[0] - start[0]),
        "late": end[2] - start[2],
        "skipped": end[3] - start[3],
        "max_lag_ms": st.max_lag_s * 1e3,
        "cpu": (end[4] - start[4]) / (end[0] - start[0]),
    }


def measure(k: int, seconds: float) -> dict[str, float]:
    base = free_port_block(2 * k)
    ground = list(range(base + k, base + 2 * k))
    configs = [
        InstanceConfig(
            i,
            i + 1,
            Ports("127.0.0.1", base + i, "127.0.0.1", ground[i]),
            QuadParams(autopilot="rate_loop"),
            (float(i), 0.0, 0.0),
        )
        for i in range(k)
    ]
    w0 = time.monotonic() + 2.0  # start-up and one second of warm-up are not measured
    w1 = w0 + seconds
    proc = subprocess.Popen(
        [sys.executable, "-m", "vehicle_sim.bench", "--sink", str(w0), str(w1), *map(str, ground)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    proc.stdout.readline()  # "ready"
    host = VehicleHost(configs)
    r = asyncio.run(_run_host(host, w0, w1))
    received = int(proc.stdout.readline().strip() or 0)
    proc.wait(timeout=10)
    expected = k * TELEMETRY_HZ_PER_VEHICLE * seconds
    return {"k": k, **r, "telemetry_ratio": received / expected}


def bare_loop_stall_ms(seconds: float) -> float:
    """Largest gap between 1 ms sleeps of an otherwise idle asyncio loop."""

    async def run() -> float:
        worst, last = 0.0, time.monotonic()
        end = last + seconds
        while last < end:
            await asyncio.sleep(0.001)
            now = time.monotonic()
            worst, last = max(worst, now - last), now
        return worst

    return asyncio.run(run()) * 1e3


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vehicle_sim.bench")
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--max", type=int, default=64)
    p.add_argument("--sink", type=float, nargs=2, help=argparse.SUPPRESS)
    p.add_argument("ports", nargs="*", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.sink is not None:
        sink(args.ports, args.sink[0], args.sink[1])
        return 0
    print(f"baseline: a bare asyncio loop stalls up to {bare_loop_stall_ms(args.seconds):.1f} ms")
    print(
        f"{'K':>4} {'physics/wall':>13} {'late':>6} {'skipped':>8} {'max lag ms':>11} "
        f"{'telemetry rx':>13} {'cpu':>6}  sustained"
    )
    best = 0
    k = 1
    while k <= args.max:
        r = measure(k, args.seconds)
        ok = (
            r["skipped"] == 0
            and r["physics_over_wall"] > 0.99
            and r["telemetry_ratio"] > 0.90
            and r["cpu"] < 0.90
        )
        best = k if ok else best
        print(
            f"{k:>4} {r['physics_over_wall']:>13.3f} {r['late']:>6.0f} {r['skipped']:>8.0f} "
            f"{r['max_lag_ms']:>11.1f} {r['telemetry_ratio']:>12.1%} {r['cpu']:>6.0%}  "
            f"{'yes' if ok else 'no'}",
            flush=True,
        )
        if not ok and k > 1:
            break
        k *= 2
    print(
        f"one process sustains {best} instances at {PHYSICS_HZ:g} Hz physics and default telemetry"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
