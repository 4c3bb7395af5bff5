"""Starting PX4 SITL instances with PX4's built-in SIH quadrotor for a mission's vehicles.

``gcs run MISSION --px4 DIR`` flies real PX4 instead of ``vehicle-sim``. DIR is a PX4 SITL
build folder of PX4's own sources (its ``px4_sitl_default`` target): it holds ``bin/px4`` and
``etc/`` (the ROMFS with ``init.d-posix/rcS``). No PX4 code is part of this project; the path
comes from the user (``--px4 DIR`` or the environment variable ``TCPF_PX4_SITL``).

Each vehicle is one ``px4 -d -i <instance> -w <workdir> <DIR>/etc`` process with
``PX4_SIM_MODEL=sihsim_quadx`` (airframe 10040). PX4 fixes its ports from the instance
(API link: binds 14580+i, sends to 14540+i), so the mission's instances must be 0..9 (above 9
PX4 sends every instance to 14549) and the ground ports must be the default ones. Parameters
reach PX4 as ``PX4_PARAM_<NAME>=<value>`` in its environment:

* from the mission, where PX4 has them: SIH_MASS (mass_kg), SIH_T_MAX (max_thrust_n / 4),
  SIH_KDV (drag_n_s_per_m);
* EKF2's noise model matched to SIH's simulated sensors (EKF2_SIH_MATCHED below): PX4's
  defaults are tuned for real IMUs and a drifting barometer, not for SIH's accelerometer
  noise (0.5 / 1.7 / 1.4 m/s^2 per axis when armed) and its drift-free barometer (1 Pa), and
  with them EKF2's position and velocity disagree by 0.1-0.3 m/s and its height wanders by up
  to a metre over a flight (docs/results.md, "Flying PX4");
* no ulog file (SDLOG_MODE -1) unless asked for;
* whatever the user adds with ``--px4-param NAME=VALUE``, last.

SIH has no wind and boots facing north; the mission's disturbances are not applied (the
service says so on stderr), and the take-off turns every vehicle to the mission's heading.
"""

from __future__ import annotations

import asyncio
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from gcs.mission.schema import Mission, VehicleConfig

__all__ = [
    "PX4_ENV",
    "EKF2_SIH_MATCHED",
    "Px4Error",
    "px4_dir",
    "px4_params",
    "check_px4_mission",
    "spawn_px4",
    "MAX_PX4_INSTANCE",
]

PX4_ENV = "TCPF_PX4_SITL"
MAX_PX4_INSTANCE = 9
SIH_MODEL = "sihsim_quadx"
EKF2_SIH_MATCHED: dict[str, float] = {
    "EKF2_ACC_NOISE": 1.0,  # SIH accelerometer: 0.5 / 1.7 / 1.4 m/s^2 at 250 Hz, ~1 at 100 Hz
    "EKF2_GYR_NOISE": 0.06,  # SIH gyroscope: 0.14 / 0.07 / 0.03 rad/s at 250 Hz
    "EKF2_BARO_NOISE": 0.1,  # SIH barometer: 1 Pa of white noise, ~0.085 m, no drift
    "EKF2_HGT_REF": 0,  # height from the (drift-free) barometer rather than GNSS (0.5 m noise)
}


class Px4Error(ValueError):
    """A --px4 request that cannot be honoured (bad folder, instance, ports or parameter)."""


def px4_dir(value: str | None) -> Path:
    """The PX4 SITL build folder from ``--px4`` (or TCPF_PX4_SITL), checked."""
    raw = value if value else os.environ.get(PX4_ENV, "")
    if not raw:
        raise Px4Error(f"--px4: no folder given and {PX4_ENV} is not set")
    d = Path(raw).expanduser()
    px4 = d / "bin" / "px4"
    if not px4.is_file() or not os.access(px4, os.X_OK):
        raise Px4Error(f"--px4: {d}: no executable bin/px4 (a PX4 SITL build folder holds it)")
    if not (d / "etc" / "init.d-posix" / "rcS").is_file():
        raise Px4Error(f"--px4: {d}: no etc/init.d-posix/rcS (the SITL ROMFS)")
    return d


def parse_param(text: str) -> tuple[str, float]:
    """NAME=VALUE from ``--px4-param``."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name or not all(c.isalnum() or c == "_" for c in name):
        raise Px4Error(f"--px4-param: must be NAME=VALUE (got {text!r})")
    try:
        v = float(value)
    except ValueError:
        raise Px4Error(f"--px4-param: {name}: not a number (got {value!r})") from None
    return name.upper(), v


def check_px4_mission(m: Mission, vehicles: list[VehicleConfig], default_ports: bool) -> None:
    """Refuse what PX4 SITL cannot do: instances above 9, other ground ports, signing."""
    if m.security.signing:
        raise Px4Error(
            "--px4: the mission signs its MAVLink ([security]), and PX4 v1.16 has no MAVLink "
            "signing (no SETUP_SIGNING, no signed messages): fly it without [security] on "
            "loopback, where gcs run needs no key"
        )
    for v in vehicles:
        if not 0 <= v.instance <= MAX_PX4_INSTANCE:
            raise Px4Error(
                f"--px4: vehicle {v.name}: instance {v.instance} is outside 0..{MAX_PX4_INSTANCE}"
                " (PX4 SITL sends every instance above 9 to the same port)"
            )
    if not default_ports:
        raise Px4Error(
            "--px4: PX4 SITL fixes its ports from the instance (14580+i / 14540+i); "
            "--ground-port-base and --vehicle-port-base cannot be changed"
        )


def _value(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def px4_params(
    v: VehicleConfig, extra: tuple[tuple[str, float], ...] = (), ulog: bool = False
) -> dict[str, float]:
    """The PX4 parameters one vehicle's instance starts with (see the module docstring)."""
    p = v.params
    out: dict[str, float] = {
        "SIH_MASS": p.mass_kg,
        "SIH_T_MAX": p.max_thrust_n / 4.0,
        "SIH_KDV": p.drag_n_s_per_m,
        **EKF2_SIH_MATCHED,
    }
    if not ulog:
        out["SDLOG_MODE"] = -1
    out.update(dict(extra))
    return out


@dataclass(frozen=True)
class Px4Instance:
    vehicle: str
    instance: int
    workdir: Path
    params: dict[str, float]


async def spawn_px4(
    build: Path,
    vehicles: list[VehicleConfig],
    out_dir: Path,
    extra: tuple[tuple[str, float], ...] = (),
    ulog: bool = False,
) -> tuple[list[asyncio.subprocess.Process], list[Px4Instance]]:
    """One PX4 SITL SIH process per vehicle; its console goes to out_dir/px4/<i>/console.log.

    Every working folder is made fresh: PX4 keeps its parameters there (parameters.bson), and
    a previous run's would otherwise override the ones given here.
    """
    base = out_dir.resolve() / "px4"  # PX4 runs in its working folder: -w must not be relative
    procs: list[asyncio.subprocess.Process] = []
    started: list[Px4Instance] = []
    for v in sorted(vehicles, key=lambda v: v.instance):
        wd = base / str(v.instance)
        if wd.exists():
            shutil.rmtree(wd)
        wd.mkdir(parents=True)
        params = px4_params(v, extra, ulog)
        env = dict(os.environ)
        env["PX4_SIM_MODEL"] = SIH_MODEL
        for name, value in params.items():
            env[f"PX4_PARAM_{name}"] = _value(value)
        console = open(wd / "console.log", "wb")  # noqa: SIM115 (owned by the process)
        try:
            procs.append(
                await asyncio.create_subprocess_exec(
                    str(build / "bin" / "px4"),
                    "-d",
                    "-i",
                    str(v.instance),
                    "-w",
                    str(wd),
                    str(build / "etc"),
                    stdin=asyncio.subprocess.DEVNULL,
                    stdout=console,
                    stderr=asyncio.subprocess.STDOUT,
                    env=env,
                    cwd=str(wd),
                )
            )
        finally:
            console.close()
        started.append(Px4Instance(v.name, v.instance, wd, params))
    return procs, started
