"""Starting ``vehicle-sim`` processes for a mission's vehicles (one per vehicle, or groups of
``count`` consecutive instances per process), with the mission's vehicle parameters, initial
positions and disturbances converted to the simulator's NED frame by gcs.frames."""

from __future__ import annotations

import asyncio
import os
import sys
from pathlib import Path

import numpy as np

from gcs.frames import enu_to_ned
from gcs.mavlink.signing import KEY_ENV
from gcs.mission.schema import Mission, VehicleConfig
from gcs.run.ports import Ports
from gcs.vehicle_file import DisturbanceEntry, InstanceEntry, VehicleFile
from gcs.vehicle_spec import FACTS

__all__ = [
    "group_vehicles",
    "vehicles_per_process",
    "vehicle_sim_argv",
    "config_toml",
    "spawn_vehicles",
    "group_args",
]


PROCESS_CORE = 0.13
"""What one vehicle-sim process costs in flight whatever it holds (its 500 Hz physics step is
batched over its vehicles), in cores, as measured on a 2-core VM where PX4 v1.16 SIH took 0.10
a core per instance beside it: one vehicle a process 0.167, four in one process 0.284."""
VEHICLE_CORE = 0.04
"""What each vehicle adds to its process in flight (its commands in, telemetry out), cores."""
PROCESS_BUDGET_CORE = 0.5
"""The share of a core one vehicle-sim process is planned to take, leaving the rest of the
machine to the ground service and the other processes."""


def vehicles_per_process(vehicles: int, cores: int) -> int:
    """``gcs run --count`` when it is not given: as many vehicles in one vehicle-sim process as
    fit in PROCESS_BUDGET_CORE by the measured costs above (9), and never more processes than
    cores. Four vehicles fly in one process at 0.28 of a core, where four processes of one took
    0.67 (and, on a machine 4-5 times slower, saturated 2 cores and starved the service)."""
    cores = max(1, cores)
    fits = max(1, int((PROCESS_BUDGET_CORE - PROCESS_CORE) / VEHICLE_CORE))
    return max(min(vehicles, fits), -(-vehicles // cores))


def group_vehicles(vehicles: list[VehicleConfig], count: int) -> list[list[VehicleConfig]]:
    """Consecutive instances in groups of at most ``count`` (one process per group)."""
    groups: list[list[VehicleConfig]] = []
    for v in sorted(vehicles, key=lambda v: v.instance):
        g = groups[-1] if groups else None
        if g and len(g) < count and v.instance == g[-1].instance + 1 and v.params == g[0].params:
            g.append(v)
        else:
            groups.append([v])
    return groups


def config_file(m: Mission, group: list[VehicleConfig]) -> VehicleFile:
    """vehicle-sim's config for a group of vehicles that share their parameters: [vehicle] is
    their mission keys (the QuadParams gcs sim flies for them, gcs.vehicle_spec), positions and
    disturbances in the simulator's NED frame."""
    vehicle = {f.key: getattr(group[0].params, f.key) for f in FACTS}
    instances = tuple(
        InstanceEntry(v.instance, _vec3(enu_to_ned(np.array(v.initial_position_m)))) for v in group
    )
    names = {v.name: v.instance for v in group}
    disturbances = tuple(
        DisturbanceEntry(
            d.kind,
            d.start_s,
            d.end_s,
            _vec3(enu_to_ned(np.array(d.force_n))),
            names[d.vehicle],
        )
        for d in m.disturbances
        if d.vehicle in names
    )
    return VehicleFile(vehicle, instances, disturbances)


def config_toml(m: Mission, group: list[VehicleConfig]) -> str:
    """:func:`config_file` as the TOML that vehicle-sim reads."""
    note = "written by gcs run: this process's vehicles, in the simulator's NED frame"
    return config_file(m, group).to_toml(note)


def _vec3(a: np.ndarray) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in a)
    return (x, y, z)


def vehicle_sim_argv(first: int, count: int, ports: Ports) -> list[str]:
    """The command line of one vehicle-sim process for instances first..first+count-1 on a
    port layout (its GCS links too, where the layout has them)."""
    gcs_port = ports.sim_gcs(first)
    return [
        sys.executable,
        "-m",
        "vehicle_sim",
        "--instance",
        str(first),
        "--count",
        str(count),
        "--sysid",
        str(first + 1),
        "--bind-host",
        ports.host,
        "--remote-host",
        ports.host,
        "--bind-port",
        str(ports.vehicle(first)),
        "--remote-port",
        str(ports.ground(first)),
        *(["--gcs-bind-port", str(gcs_port)] if gcs_port is not None else ["--no-gcs-link"]),
    ]


def group_args(m: Mission, group: list[VehicleConfig], ports: Ports, vdir: Path) -> list[str]:
    """vehicle-sim's arguments for one group of vehicles (after ``python -m vehicle_sim``):
    its instances, ports, config file (written here, in ``vdir``) and estimator seed. The
    processes gcs run starts and the hosts that in-process tests run take these same ones."""
    from gcs.vehicles import estimator_seed  # (as in config_toml)

    first = group[0].instance
    cfg = vdir / f"instance{first}.toml"
    cfg.write_text(config_toml(m, group), encoding="utf-8")
    return [
        *vehicle_sim_argv(first, len(group), ports)[3:],
        "--config",
        str(cfg),
        "--seed",
        str(estimator_seed(m, first)),
    ]


async def spawn_vehicles(
    m: Mission,
    vehicles: list[VehicleConfig],
    out_dir: Path,
    ports: Ports,
    count: int,
    signing_key: bytes | None = None,
) -> list[asyncio.subprocess.Process]:
    """One ``vehicle-sim`` per group; stderr goes to out_dir/vehicles/<first instance>.log.

    A signing key goes to the simulators through their environment, never on a command line
    (which any local user can read) or into a file of the run folder.
    """
    env = dict(os.environ)
    key_args: list[str] = []
    if signing_key is not None:
        env[KEY_ENV] = signing_key.hex()
        key_args = ["--signing-key-env", KEY_ENV]
    vdir = out_dir / "vehicles"
    vdir.mkdir(parents=True, exist_ok=True)
    procs = []
    for group in group_vehicles(vehicles, max(1, count)):
        first = group[0].instance
        log = open(vdir / f"instance{first}.log", "wb")  # noqa: SIM115 (owned by the process)
        procs.append(
            await asyncio.create_subprocess_exec(
                sys.executable,
                "-m",
                "vehicle_sim",
                *group_args(m, group, ports, vdir),
                "--log-level",
                "WARNING",
                # killed without landing them, the service leaves vehicles to PX4's failsafe:
                # they land, and then their simulator ends
                "--exit-when-orphaned",
                str(os.getpid()),
                *key_args,
                stdin=asyncio.subprocess.DEVNULL,
                stdout=asyncio.subprocess.DEVNULL,
                stderr=log,
                env=env,
            )
        )
        log.close()
    return procs
