"""A fleet file's links against a mission's rates (gcs.mavlink.budget): the table ``gcs check
--fleet`` prints, and the refusal of ``gcs run --fleet`` where a link cannot carry its
vehicles' traffic (before anything starts: a link run over its capacity would fly on into the
autopilots' offboard failsafe as ODOMETRY and commands queue up and drop)."""

from __future__ import annotations

from typing import Any

from gcs.mavlink.budget import (
    USABLE,
    LinkLoad,
    fitting_rate_hz,
    link_load,
    odometry_rate_hz,
    px4_datarate,
)
from gcs.mission.errors import MissionError
from gcs.mission.fleet_file import FleetFile
from gcs.mission.schema import Mission

__all__ = ["fleet_loads", "budget_rows", "format_budget", "refuse_overloaded", "budget_table"]


def fleet_loads(
    m: Mission, fleet: FleetFile, flown: tuple[str, ...] | None = None
) -> list[LinkLoad]:
    """One load per endpoint of the vehicles flown, in the fleet file's order."""
    rate = m.mission.control_rate_hz
    signed = m.security.signing
    by_endpoint: dict[str, list[Any]] = {}
    for v in fleet.vehicles:
        if flown is None or v.name in flown:
            by_endpoint.setdefault(str(v.endpoint), []).append(v)
    return [
        link_load(
            ep,
            tuple(v.name for v in vs),
            rate,
            tuple(odometry_rate_hz(rate, v.odometry_hz) for v in vs),
            signed,
            vs[0].capacity_bytes_per_s,
            px4_datarate(vs[0].endpoint.baud) if vs[0].endpoint.kind == "serial" else None,
        )
        for ep, vs in by_endpoint.items()
    ]


def _fitting(m: Mission, fleet: FleetFile, load: LinkLoad) -> tuple[float | None, float | None]:
    """The control rate that fits as the fleet file asks for ODOMETRY, and the one that fits
    with ODOMETRY at the control rate (``odometry_hz`` set to it: a slow link's cure)."""
    cap, lim = load.capacity_bytes_per_s, load.vehicle_in_limit_bytes_per_s
    if cap is None and lim is None:
        return None, None
    asked = fleet.of(load.vehicles[0]).odometry_hz
    n, signed = len(load.vehicles), m.security.signing
    return (
        fitting_rate_hz(n, signed, cap, lim, asked),
        fitting_rate_hz(n, signed, cap, lim, None, 1.0),
    )


def budget_rows(m: Mission, fleet: FleetFile) -> list[dict[str, Any]]:
    """gcs check's ``links``: each endpoint's traffic at the mission's rates."""
    rows = []
    for load in fleet_loads(m, fleet):
        hz, one = (None, None) if load.fits else _fitting(m, fleet, load)
        rows.append(
            {
                "endpoint": load.endpoint,
                "vehicles": list(load.vehicles),
                "in_bytes_per_s": load.in_bytes_per_s,
                "out_bytes_per_s": load.out_bytes_per_s,
                "capacity_bytes_per_s": load.capacity_bytes_per_s,
                "use": load.use,
                "fits": load.fits,
                "fitting_control_rate_hz": hz,
                "fitting_with_odometry_at_control_rate_hz": one,
            }
        )
    return rows


def format_budget(rows: list[dict[str, Any]], control_hz: float) -> list[str]:
    lines = [f"links at control_rate_hz = {control_hz:g} (usable: {USABLE:.0%} of a capacity):"]
    for r in rows:
        cap = r["capacity_bytes_per_s"]
        use = "capacity not known" if cap is None else f"{r['use']:.0%} of {cap:,.0f} B/s"
        verdict = "fits" if r["fits"] else _cure(r)
        lines.append(
            f"  {r['endpoint']}: {', '.join(r['vehicles'])}: in {r['in_bytes_per_s']:,.0f} B/s, "
            f"out {r['out_bytes_per_s']:,.0f} B/s, {use}: {verdict}"
        )
    return lines


def _cure(r: dict[str, Any]) -> str:
    hz, one = r["fitting_control_rate_hz"], r["fitting_with_odometry_at_control_rate_hz"]
    if hz is not None:
        return f"does not fit; {hz:g} Hz would (mission.control_rate_hz), or a faster link"
    if one is not None:
        return (
            f"does not fit; {one:g} Hz would with ODOMETRY at that rate too (mission."
            f"control_rate_hz = {one:g} and odometry_hz = {one:g} in the fleet file), or a "
            "faster link"
        )
    return (
        "does not fit even at 10 Hz: fly the law onboard (gcs agent beside each autopilot: "
        "only gamma crosses the radio), fewer vehicles on this link, or a faster one"
    )


def refuse_overloaded(m: Mission, fleet: FleetFile, flown: tuple[str, ...] | None) -> None:
    """A MissionError (one line: the fleet file, the link, its figures and the cure) for the
    first link that cannot carry its vehicles' traffic."""
    for load in fleet_loads(m, fleet, flown):
        if load.fits:
            continue
        k = next(i for i, v in enumerate(fleet.vehicles) if v.name == load.vehicles[0])
        hz, one = _fitting(m, fleet, load)
        row = {"fitting_control_rate_hz": hz, "fitting_with_odometry_at_control_rate_hz": one}
        cap = load.capacity_bytes_per_s or 0.0
        raise MissionError(
            fleet.file,
            f"vehicles[{k}].endpoint",
            f"{load.endpoint} carries {cap:,.0f} B/s ({USABLE:.0%} usable), and "
            f"{', '.join(load.vehicles)} need {load.total_bytes_per_s:,.0f} B/s at "
            f"control_rate_hz = {m.mission.control_rate_hz:g}: {_cure(row)}",
        )


BUDGET_BAUDS = (57_600, 115_200, 921_600)


def budget_table(missions: list[Mission], signed: bool) -> list[str]:
    """``gcs fleet budget``: for each mission, its vehicles on serial radios of each baud rate
    (one radio a vehicle, and all on one) and on a network link: the traffic at the mission's
    rate, whether it fits, and the highest control rate that does (ODOMETRY at 4x the rate as
    gcs run asks, or at the rate itself with ``odometry_hz`` in the fleet file)."""
    rows = [
        "| missions | link | vehicles on it | in B/s | out B/s | of the link | fits at the "
        "mission's rate | highest rate that fits | with ODOMETRY at that rate |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    alike: dict[tuple[int, float], list[str]] = {}  # missions of one size and rate: one row set
    for m in missions:
        alike.setdefault((len(m.vehicles), m.mission.control_rate_hz), []).append(m.mission.name)
    for (n, rate), names in alike.items():
        odo = odometry_rate_hz(rate)
        cases: list[tuple[str, int, float | None, float | None]] = [
            (f"serial {b:,}", k, b / 10.0, px4_datarate(b)) for b in BUDGET_BAUDS for k in (1, n)
        ]
        cases.append(("UDP", n, None, None))
        label = f"{n} vehicles at {rate:g} Hz ({', '.join(names)})"
        for link, k, cap, lim in cases:
            load = link_load(link, ("",) * k, rate, (odo,) * k, signed, cap, lim)
            use = "–" if load.use is None else f"{load.use:.0%}"
            known = cap is not None and not load.fits  # (a rate that fits: the mission's)
            best = fitting_rate_hz(k, signed, cap, lim, None) if known else None
            one = fitting_rate_hz(k, signed, cap, lim, None, 1.0) if known else None

            def hz(x: float | None, known: bool = known) -> str:
                return "–" if not known else ("none ≥ 10 Hz" if x is None else f"{x:g} Hz")

            rows.append(
                f"| {label} | {link} | {k} | "
                f"{load.in_bytes_per_s:,.0f} | {load.out_bytes_per_s:,.0f} | {use} | "
                f"{'yes' if load.fits else 'no'} | {hz(best)} | {hz(one)} |"
            )
            label = ""  # said once a group
    return rows
