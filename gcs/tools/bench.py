"""``gcs bench``: figures, not assertions (these machines are shared and noisy).

1. Real-time factor of ``gcs sim`` on a mission (default ``configs/square_swap.toml``): the
   summary's (the flight loop) and the whole process's (``python -m gcs sim`` as a child:
   start-up, loop, summary and files), with its peak memory, for the mission and for a
   64-vehicle ring (``gcs generate ring --count 64``).
2. Cost per vehicle of one batched TCPF control step (path evaluation + eqs 27-29) for
   N = 1, 4, 16, 64, 256, side by side with rotorpy's ``SE3Control.update`` (a per-vehicle
   geometric controller) called on the same states, as a ratio. rotorpy is a benchmark-only
   extra: ``pip install .[bench]``.
3. What recording a step costs: ``flight.mcap`` (gcs.viewer's recorder) against ``log.csv``'s
   writer on the same steps of gcs run's tick, for 4 and 64 vehicles.
4. ``gcs sweep``'s batch: B runs of the mission side by side in one process against one alone.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gcs.control.coordination import TCParams
from gcs.control.paths import PathSet, waypoints_curve
from gcs.control.so3 import Array, expm_so3, rot_to_quat
from gcs.control.tcpf import FleetParams, tcpf_step
from gcs.mission import load_mission
from gcs.sim.runner import run_sim

__all__ = ["run_benchmarks"]

SIZES = (1, 4, 16, 64, 256)


def _best_of(fn: Callable[[], None], repeats: int, inner: int) -> float:
    """Best per-call wall time over ``repeats`` batches of ``inner`` calls, seconds."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
    return float(best)


def _fleet(n: int, rng: np.random.Generator) -> tuple[PathSet, FleetParams, dict[str, Array]]:
    curves = []
    for _ in range(n):
        pts = rng.uniform(-3, 3, size=(5, 3))
        pts[:, 2] = rng.uniform(1, 2, size=5)
        curves.append(waypoints_curve(pts))
    paths = PathSet(curves, 12.0)
    one = np.ones(n)
    params = FleetParams(
        mass=one,
        f_max=20 * one,
        k_x=6 * one,
        k_v=4.5 * one,
        k_R=4 * one,
        psi_d=0 * one,
        reference="chain_rule",
        tc=TCParams(a=20, b=2, d=4, c1=0.5, alpha_scale=3),
    )
    gamma = rng.uniform(1, 11, size=n)
    ref = paths.evaluate(gamma)
    state = {
        "gamma": gamma,
        "x": ref.x_d + rng.normal(scale=0.1, size=(n, 3)),
        "v": ref.x_d1 + rng.normal(scale=0.1, size=(n, 3)),
        "R": expm_so3(rng.normal(scale=0.1, size=(n, 3))),
        "w": rng.normal(scale=0.1, size=(n, 3)),
    }
    return paths, params, state


def control_step_costs(repeats: int) -> list[tuple[int, float, float | None]]:
    """(N, our us per vehicle, rotorpy us per vehicle or None)."""
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params
    except ImportError:
        SE3Control = None
    rng = np.random.default_rng(0)
    rows = []
    for n in SIZES:
        paths, params, st = _fleet(n, rng)
        ones, zeros = np.ones(n), np.zeros(n)
        coord = np.ones(n, dtype=bool)

        def ours(
            paths: PathSet = paths,
            params: FleetParams = params,
            st: dict[str, Array] = st,
            ones: Array = ones,
            zeros: Array = zeros,
            coord: Array = coord,
        ) -> None:
            ref = paths.evaluate(st["gamma"])
            tcpf_step(ref, params, st["x"], st["v"], st["R"], ones, zeros, zeros, coord)

        inner = max(1, 2000 // n)
        t_ours = _best_of(ours, repeats, inner) / n * 1e6
        t_peer = None
        if SE3Control is not None:
            ctrl = SE3Control(quad_params)
            ref = paths.evaluate(st["gamma"])
            q_xyzw = rot_to_quat(st["R"])[:, [1, 2, 3, 0]]
            states = [
                {"x": st["x"][i], "v": st["v"][i], "q": q_xyzw[i], "w": st["w"][i]}
                for i in range(n)
            ]
            flats = [
                {
                    "x": ref.x_d[i],
                    "x_dot": ref.x_d1[i],
                    "x_ddot": ref.x_d2[i],
                    "x_dddot": ref.x_d3[i],
                    "x_ddddot": np.zeros(3),
                    "yaw": 0.0,
                    "yaw_dot": 0.0,
                }
                for i in range(n)
            ]

            def peer(states: list = states, flats: list = flats, ctrl: object = ctrl) -> None:
                for s, f in zip(states, flats, strict=True):
                    ctrl.update(0.0, s, f)  # type: ignore[attr-defined]

            t_peer = _best_of(peer, repeats, max(1, inner // 4)) / n * 1e6
        rows.append((n, t_ours, t_peer))
    return rows


def recording_costs(steps: int = 300) -> list[tuple[int, float, float]]:
    """(vehicles, log.csv writer us/step, flight.mcap recorder us/step), best of 3 each."""
    import tomllib

    from gcs.fleet.plan import build_plan
    from gcs.fleet.tick import FleetTick, TickIn, standing_odometry
    from gcs.flightlog import FlightLogWriter, StepRecord, step_frame
    from gcs.mission import parse_mission
    from gcs.mission.generate import RingSpec, ring_mission
    from gcs.network.schedule import LinkSchedule
    from gcs.viewer.recorder import FoxgloveRecorder

    out = []
    for n in (4, 64):
        text = ring_mission(RingSpec(count=n, hold_vehicle=None))
        m = parse_mission(tomllib.loads(text), f"ring{n}.toml")
        names = [v.name for v in m.vehicles]
        plan = build_plan(m)
        tick = FleetTick(m, plan, names, np.zeros((n, 3)))
        odo = standing_odometry(m)
        flags = np.zeros(n, dtype=bool)
        links = LinkSchedule(names, m.network).base  # the ring's links, all up
        dt = 1.0 / m.mission.control_rate_hz
        recs = []
        for k in range(steps):
            o = tick(k, TickIn(-plan.pre_s + k * dt, odo, flags, ~flags, []))
            record = StepRecord(o.step, o.x, o.v, o.R, o.rates_frd, o.thrust, links)
            recs.append(step_frame(record))
        best_csv = best_mcap = np.inf
        with tempfile.TemporaryDirectory() as d:
            for r in range(3):
                log = FlightLogWriter(Path(d) / f"log{r}.csv", names)
                t0 = time.perf_counter()
                for rec in recs:
                    log.write(rec)
                log.close()
                best_csv = min(best_csv, (time.perf_counter() - t0) / steps)
                fox = FoxgloveRecorder(names, plan.paths, mcap_path=Path(d) / f"f{r}.mcap")
                t0 = time.perf_counter()
                for k, rec in enumerate(recs):
                    fox.write(rec, k * 10_000_000)
                fox.close()
                best_mcap = min(best_mcap, (time.perf_counter() - t0) / steps)
        out.append((n, best_csv * 1e6, best_mcap * 1e6))
    return out


def real_time_factor(mission_path: Path, runs: int) -> list[float]:
    m = load_mission(mission_path)
    out = []
    with tempfile.TemporaryDirectory() as d:
        for k in range(runs):
            s = run_sim(m, Path(d) / f"r{k}").summary
            out.append(float(s["real_time_factor"]))
    return out


def sweep_batch_costs(mission_path: Path, sizes: tuple[int, ...]) -> list[tuple[int, float, float]]:
    """gcs sweep's batch (:func:`gcs.sim.lockstep.fly`, closed loop: controller, network and
    physics, no files): B runs of seeds 0..B-1 side by side -> (B, wall s per run, vehicle
    physics steps per s)."""
    from gcs.sim.lockstep import fly
    from gcs.summary import LOG_COLUMNS

    out = []
    for b in sizes:
        missions = [load_mission(mission_path, {"network.seed": s}) for s in range(b)]
        t0 = time.perf_counter()
        flown = fly(missions, columns=LOG_COLUMNS)
        wall = time.perf_counter() - t0
        vehicle_steps = sum(
            len(r.plan.names) * r.steps * r.physics_hz / r.plan.mission.mission.control_rate_hz
            for r in flown
        )
        out.append((b, wall / b, vehicle_steps / wall))
    return out


def _tree_rss_kb(pid: int) -> int:
    """Resident memory of a process and its descendants now, kB (Linux /proc; 0 if gone)."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            status = Path(f"/proc/{p}/status").read_text()
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        total += next((int(x.split()[1]) for x in status.splitlines() if x.startswith("VmRSS")), 0)
        todo += [int(k) for k in kids]
    return total


def whole_process(mission_path: Path) -> tuple[float, float, float, float]:
    """``python -m gcs sim MISSION`` as a child process -> (flight s, wall s, peak RSS of the
    flight's process MB, peak RSS of it and its export process together MB, sampled every
    20 ms)."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        child = subprocess.Popen(
            [sys.executable, "-m", "gcs", "sim", str(mission_path), "--out", d],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        tree = 0
        while True:
            pid, _, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            tree = max(tree, _tree_rss_kb(child.pid))
            time.sleep(0.02)
        wall = time.perf_counter() - t0
        child.returncode = 0  # reaped above
        flight = float(json.loads((Path(d) / "summary.json").read_text())["sim_time_s"])
    return flight, wall, usage.ru_maxrss / 1024.0, tree / 1024.0


def _ring_file(folder: Path, count: int) -> Path:
    from gcs.mission.generate import RingSpec, ring_mission

    path = folder / f"ring{count}.toml"
    path.write_text(ring_mission(RingSpec(count=count)))
    return path


def run_benchmarks(mission_path: Path, quick: bool = False) -> int:
    runs = 1 if quick else 3
    rtf = real_time_factor(mission_path, runs)
    each = ", ".join(f"{r:.1f}" for r in rtf)
    print(
        f"gcs sim {mission_path}: real-time factor of the flight loop "
        f"{statistics.median(rtf):.1f}x (median of {runs}; runs: {each})"
    )
    with tempfile.TemporaryDirectory() as d:
        cases = [(str(mission_path), mission_path, 50.0)]
        if not quick:
            cases.append(("64-vehicle ring", _ring_file(Path(d), 64), 10.0))
        print("whole process, python -m gcs sim (start-up, loop, summary, log.csv, flight.mcap):")
        for label, path, target in cases:
            flight, wall, rss, tree = whole_process(path)
            print(
                f"  {label}: {flight:.1f} s of flight in {wall:.2f} s, {flight / wall:.1f}x "
                f"real time (target >= {target:.0f}x), peak memory {rss:.0f} MB "
                f"({tree:.0f} MB with the export process, sampled)"
            )
    rows = control_step_costs(repeats=3 if quick else 7)
    print("\none control step, cost per vehicle (best of repeats):")
    print(f"{'N':>5}  {'tcpf_step [us]':>15}  {'rotorpy SE3Control [us]':>24}  {'ratio':>7}")
    for n, ours, peer in rows:
        if peer is None:
            print(f"{n:>5}  {ours:>15.1f}  {'(rotorpy not installed)':>24}  {'':>7}")
        else:
            print(f"{n:>5}  {ours:>15.1f}  {peer:>24.1f}  {peer / ours:>6.1f}x")
    if rows and rows[0][2] is not None:
        print("ratio = rotorpy time / ours (> 1: the batched step is cheaper per vehicle)")
    print("\nrecording one control step (best of 3 over 300 steps of gcs run's tick):")
    print(f"{'N':>5}  {'log.csv [us]':>13}  {'flight.mcap [us]':>17}  {'ratio':>7}")
    for n, csv_us, mcap_us in recording_costs():
        print(f"{n:>5}  {csv_us:>13.0f}  {mcap_us:>17.0f}  {mcap_us / csv_us:>6.2f}x")
    print("ratio = flight.mcap / log.csv (the recorder against the CSV writer)")
    rows_b = sweep_batch_costs(mission_path, (1, 8) if quick else (1, 16, 64))
    print(f"\ngcs sweep's batch on {mission_path} (B runs side by side, one process):")
    print(f"{'B':>5}  {'wall per run [s]':>17}  {'vehicle-steps/s':>16}  {'ratio':>7}")
    for b, per_run, rate in rows_b:
        print(f"{b:>5}  {per_run:>17.2f}  {rate:>16.0f}  {rows_b[0][1] / per_run:>6.1f}x")
    print("ratio = one run alone / a run of the batch (vehicle-steps: physics steps at 500 Hz)")
    return 0
