"""The fleet's summary sections from the summaries its flying processes sent (agents, shards).

The flight's figures (arrivals, spreads, separation, errors) the monitor computes itself from
the fleet's steps (gcs.summary.build_summary), since they need every vehicle at once. What only
a flying process knows it says here, put together as ``gcs run`` of the whole fleet would say
it: counters summed, percentiles as the worst process's (a fleet's p99 is at least that), lists
joined, per-vehicle sections as sent, and each process's own ``control`` beside (``by_shard``).
No I/O.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["merged_status", "merged_sections", "vehicle_sections"]

_ORDER = ("aborted", "refused", "completed")


def merged_status(names: list[str], reports: Mapping[str, dict[str, Any]]) -> tuple[str, str]:
    """(status, reason) of the fleet: aborted if a vehicle sent no summary or a process
    aborted, refused if one refused, completed if all did (build_summary then says degraded
    where the flight crossed a limit)."""
    covered = {n for s in reports.values() for n in s.get("shard", [])}
    missing = [n for n in names if n not in covered]
    reasons = [f"{k}: {s['reason']}" for k, s in reports.items() if s.get("reason")]
    if missing:
        reasons.insert(0, f"no summary from {', '.join(missing)}")
        return "aborted", "; ".join(reasons)
    statuses = {
        "completed" if s.get("status") == "degraded" else s.get("status", "aborted")
        for s in reports.values()
    }
    status = next((x for x in _ORDER if x in statuses), "aborted")
    return status, "; ".join(reasons)


def _worst(values: list[Any]) -> Any:
    nums = [v for v in values if isinstance(v, int | float)]
    return max(nums) if nums else None


def _summed(sections: list[dict[str, Any]]) -> dict[str, Any]:
    """Numbers summed key by key, nested dicts merged the same way, lists joined; a key's
    other values as the first process's."""
    out: dict[str, Any] = {}
    for sec in sections:
        for k, v in sec.items():
            if isinstance(v, bool):
                out[k] = out.get(k, True) and v  # true of every process
            elif v is None:
                out.setdefault(k, None)
            elif isinstance(v, int | float):
                out[k] = (out.get(k) or 0) + v
            elif isinstance(v, dict):
                out[k] = _summed([out.get(k, {}), v])
            elif isinstance(v, list):
                out[k] = out.get(k, []) + v
            else:
                out.setdefault(k, v)
    return out


def _control(controls: dict[str, dict[str, Any]]) -> dict[str, Any]:
    secs = list(controls.values())
    out: dict[str, Any] = {}
    for key in ("deadline_misses", "ticks_skipped", "commands_sent"):
        out[key] = sum(int(s.get(key) or 0) for s in secs)
    for key in ("latency_ms", "step_ms", "tick_lateness_ms"):
        out[key] = {
            q: _worst([(s.get(key) or {}).get(q) for s in secs]) for q in ("p50", "p99", "max")
        }
    out["steps"] = _worst([s.get("steps") for s in secs])
    out["rate_hz"] = next((s.get("rate_hz") for s in secs), None)
    out["priority"] = sorted({str(s.get("priority")) for s in secs})
    out["by_shard"] = controls
    return out


def _first(reports: Mapping[str, dict[str, Any]], key: str) -> Any:
    return next((s[key] for s in reports.values() if s.get(key) is not None), None)


def _union(reports: Mapping[str, dict[str, Any]], key: str) -> dict[str, Any] | None:
    parts = [s[key] for s in reports.values() if isinstance(s.get(key), dict)]
    if not parts:
        return None
    out: dict[str, Any] = {}
    for p in parts:
        out.update(p)
    return out


def merged_sections(reports: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """The sections of ``gcs run``'s summary that the flying processes alone know."""
    rt = [s.get("realtime") or {} for s in reports.values()]
    return {
        "control": _control({k: s.get("control") or {} for k, s in reports.items()}),
        "network": _summed([s.get("network") or {} for s in reports.values()]),
        "realtime": {
            "limits": next((r.get("limits") for r in rt if r.get("limits")), None),
            "preflight": {
                k: (s.get("realtime") or {}).get("preflight") for k, s in reports.items()
            },
            "held": next((r.get("held") for r in rt if r.get("held")), None),
        },
        "startup": {
            k: _worst([(s.get("startup") or {}).get(k) for s in reports.values()])
            for k in ("first_heartbeat_to_takeoff_s", "first_heartbeat_to_t0_s")
        },
        "vehicles_lost": _union(reports, "vehicles_lost") or {},
        "vehicles_held": _union(reports, "vehicles_held") or {},
        # every process's vehicle events, in the order of mission time
        "vehicle_events": sorted(
            (e for s in reports.values() for e in s.get("vehicle_events") or []),
            key=lambda e: (e["t"], e["vehicle"]),
        ),
        "fleet_held": _first(reports, "fleet_held"),
        "landed_at_exit": _union(reports, "landed_at_exit"),
        "mavlink_links": [x for s in reports.values() for x in s.get("mavlink_links", [])],
        "autopilot": _first(reports, "autopilot"),
        "monitor_feed": {k: s.get("monitor_feed") for k, s in reports.items()},
    }


def vehicle_sections(reports: Mapping[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each vehicle's section as its flying process sent it."""
    out: dict[str, dict[str, Any]] = {}
    for s in reports.values():
        out.update(s.get("vehicles") or {})
    return out
