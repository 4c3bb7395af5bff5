"""``gcs bench batch``: vehicle-steps per second of the physics, ours against rotorpy's.

The vehicle model that ``gcs sim`` and ``vehicle-sim`` step (``vehicle_sim.model``,
``QuadrotorFleet``: RK4 at 500 Hz with PX4's rate controller, motor lag and drag, numpy,
batched over vehicles) against rotorpy's batched simulator, ``BatchedMultirotor`` (PyTorch, on
this machine's CPU), which aims at thousands of vehicles for Monte Carlo studies. Both are
stepped side by side in this process, B vehicles at once, with the same kind of command:
collective thrust and body rates (rotorpy's ``cmd_ctbr``, its own body-rate loop, RK4, fixed
step), each vehicle hovering on a slow rate command so that neither takes a shortcut.

rotorpy's batched simulation is in its 2.1 releases (``pip install "rotorpy[batched]>=2.1,<3"``
with torch; it is not in 3.0): a benchmark-only extra, never a dependency of the main install or
of CI. Without it the command prints our figures alone and says so.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gcs.vehicle_spec import GRAVITY
from vehicle_sim.model import BOOT_YAW_NED_RAD, QuadParams, QuadrotorFleet

__all__ = ["SIZES", "batch_rows", "format_batch"]

SIZES = (4, 64, 1024)
DT_S = 0.002
"""500 Hz, gcs sim's physics rate."""


def _rate(step: Callable[[int], None], steps: int, repeats: int) -> float:
    """Steps per second, best of ``repeats`` runs of ``steps`` steps."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            step(k)
        best = min(best, (time.perf_counter() - t0) / steps)
    return float(1.0 / best)


def ours(n: int, steps: int, repeats: int) -> float:
    """Our fleet's steps per second for n vehicles hovering on a slow roll-rate wave."""
    p = QuadParams(autopilot="rate_loop")
    pos = np.column_stack([np.arange(n) * 2.0, np.zeros(n), np.full(n, -1.5)])
    fleet = QuadrotorFleet([p] * n, pos, np.full(n, BOOT_YAW_NED_RAD), integrator="rk4")
    fleet.set_armed(True)
    hover = np.full(n, p.mass_kg * GRAVITY / p.max_thrust_n)
    rates = np.zeros((n, 3))

    def step(k: int) -> None:
        t = k * DT_S
        rates[:, 0] = 0.1 * np.sin(t)
        fleet.command(t, rates, hover)
        fleet.step(t, DT_S)

    return _rate(step, steps, repeats)


def rotorpy_batched(n: int, steps: int, repeats: int) -> float | None:
    """rotorpy's BatchedMultirotor steps per second (None when it is not installed)."""
    try:
        import torch
        from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams
        from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params
    except ImportError:
        return None
    torch.set_num_threads(1)  # as ours: one thread (the other core is the machine's)
    dev = torch.device("cpu")
    params = BatchedMultirotorParams([quad_params] * n, n, dev)

    def tensor(rows: Any) -> Any:
        return torch.tensor(np.asarray(rows, dtype=float), dtype=torch.double, device=dev)

    hover_speed = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    state = {
        "x": tensor(np.column_stack([np.arange(n) * 2.0, np.zeros(n), np.full(n, 1.5)])),
        "v": tensor(np.zeros((n, 3))),
        "q": tensor(np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))),
        "w": tensor(np.zeros((n, 3))),
        "wind": tensor(np.zeros((n, 3))),
        "rotor_speeds": tensor(np.full((n, 4), hover_speed)),
    }
    vehicles = BatchedMultirotor(
        params, n, state, dev, control_abstraction="cmd_ctbr", integrator="rk4"
    )
    thrust = tensor(np.full((n, 1), quad_params["mass"] * 9.81))
    cmd_w = tensor(np.zeros((n, 3)))
    idxs = list(range(n))
    current = [state]

    def step(k: int) -> None:
        cmd_w[:, 0] = 0.1 * np.sin(k * DT_S)
        control = {"cmd_thrust": thrust, "cmd_w": cmd_w}
        current[0] = vehicles.step(current[0], control, DT_S, idxs)

    return _rate(step, steps, repeats)


def batch_rows(
    sizes: tuple[int, ...] = SIZES, quick: bool = False
) -> list[tuple[int, float, float | None]]:
    """(vehicles, ours vehicle-steps/s, rotorpy's vehicle-steps/s or None)."""
    rows = []
    for n in sizes:
        steps = max(20, (100 if quick else 400) // max(1, n // 64))
        repeats = 2 if quick else 3
        a = ours(n, steps, repeats) * n
        b = rotorpy_batched(n, steps, repeats)
        rows.append((n, a, None if b is None else b * n))
    return rows


def format_batch(rows: list[tuple[int, float, float | None]]) -> str:
    lines = [
        "physics, vehicle-steps per second (500 Hz RK4, thrust and body rates; best of repeats):",
        f"{'B':>6}  {'ours (numpy)':>14}  {'rotorpy batched (torch)':>24}  {'ratio':>7}",
    ]
    for n, a, b in rows:
        if b is None:
            lines.append(f"{n:>6}  {a:>14,.0f}  {'(rotorpy[batched] not installed)':>24}")
        else:
            lines.append(f"{n:>6}  {a:>14,.0f}  {b:>24,.0f}  {a / b:>6.1f}x")
    if rows and rows[0][2] is not None:
        lines.append("ratio = ours / rotorpy's (> 1: ours steps more vehicles a second)")
    return "\n".join(lines)
