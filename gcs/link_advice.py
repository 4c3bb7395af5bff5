"""``gcs check``'s consensus: how fast eq 29 settles on the mission's graph
(:func:`consensus_report`), and its topology advice: the links to add so that it settles within
a target (gcs.control.topology, the greedy lambda_2 growth of Ghosh
and Boyd), what a faster gamma rate alone would do, and the mission file with the links added
(``gcs check --advise-out FILE``).

The target, unless ``--settle-within`` says: the shortest of the mission's holds (a
disturbance of kind "hold"), so that the news of a held vehicle reaches the whole fleet while
it is held and the others wait with it, rather than after; without a hold, duration_s, the
limit past which ``gcs check`` already warns. The held 64-ring is the case in point
(docs/results.md, "Topology advice").
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from gcs.control.analysis import consensus_settling
from gcs.control.coordination import delay_scale, laplacian
from gcs.control.so3 import Array
from gcs.control.topology import advise_links
from gcs.fleet.plan import FlightPlan
from gcs.mission.schema import Mission
from gcs.network.radio import RangeSchedule
from gcs.network.schedule import LinkSchedule

__all__ = [
    "consensus_report",
    "link_advice",
    "default_target_s",
    "format_advice",
    "with_links",
    "write_advised",
]


def default_target_s(m: Mission) -> float:
    holds = [d.end_s - d.start_s for d in m.disturbances if d.kind == "hold"]
    return min(holds) if holds else m.mission.duration_s


def link_advice(
    m: Mission,
    plan: FlightPlan,
    sched: LinkSchedule | RangeSchedule,
    L_mean: Array,
    scale: float,
    target_s: float | None,
) -> dict[str, Any]:
    """The advice for ``gcs check`` (its JSON's ``consensus.advice``)."""
    n = len(plan.names)
    target = default_target_s(m) if target_s is None else target_s
    base = sched.base & ~np.eye(n, dtype=bool)
    # an added link is down as often as the others are (the schedule's dropouts)
    weight = float(np.mean(-L_mean[base])) if base.any() else 1.0
    a = advise_links(L_mean, base, weight, plan.params.tc, scale, target, max_links=4 * n)
    # a faster gamma rate shortens the delay of eq 29's scaling, and no more than that
    fastest = float(delay_scale(np.array([m.network.delay_s]), plan.params.tc)[0])
    at_any_rate = consensus_settling(L_mean, plan.params.tc, fastest).settling_s
    return {
        "target_s": target,
        "links": [[plan.names[i], plan.names[j]] for i, j in a.links],
        "lambda_2": list(a.lambda_2),
        "settling_s": list(a.settling_s),
        "met": a.met,
        "settling_at_any_gamma_rate_s": at_any_rate,
    }


def format_advice(adv: dict[str, Any]) -> list[str]:
    if not adv["links"]:
        return []
    before, after = adv["settling_s"]
    lam0, lam1 = adv["lambda_2"]
    k = len(adv["links"])
    head = (
        f"topology advice: add {k} link{'s' if k > 1 else ''} to settle within "
        f"{adv['target_s']:g} s (lambda_2 {lam0:.4f} -> {lam1:.4f}, settling {before:.1f} -> "
        f"{after:.1f} s{'' if adv['met'] else ', the most the greedy choice reached'}; a faster "
        f"gamma rate alone: {adv['settling_at_any_gamma_rate_s']:.1f} s): "
    )
    return [head + ", ".join(f"{a}-{b}" for a, b in adv["links"])]


_LINKS = re.compile(r"^(links\s*=\s*\[)((?:[^\[\]]|\[[^\[\]]*\])*)\]", re.M)


def with_links(text: str, links: list[list[str]]) -> str:
    """A mission file's text with ``links`` added to its [network] links (one line, or an array
    over several); ValueError if it names none (every pair is linked: nothing to add)."""
    if not links:
        return text
    net = re.search(r"^\[network\]\s*$", text, re.M)
    if net is None:
        raise ValueError("the mission names no [network] links: every pair is linked already")
    nxt = re.search(r"^\[", text[net.end() :], re.M)
    end = net.end() + (nxt.start() if nxt else len(text[net.end() :]))
    section = text[net.end() : end]
    mm = _LINKS.search(section)
    if mm is None:
        raise ValueError("the mission names no [network] links: every pair is linked already")
    old = mm.group(2).rstrip().rstrip(",")
    extra = ", ".join(f'["{a}", "{b}"]' for a, b in links)
    joined = f"{old}, {extra}" if old.strip() else extra
    section = section[: mm.start()] + mm.group(1) + joined + "]" + section[mm.end() :]
    return text[: net.end()] + section + text[end:]


def write_advised(mission_path: str, out: str, links: list[list[str]]) -> None:
    Path(out).write_text(with_links(Path(mission_path).read_text(), links))


def consensus_report(
    m: Mission,
    plan: FlightPlan,
    sched: LinkSchedule | RangeSchedule,
    warnings: list[str],
    settle_within_s: float | None = None,
) -> dict[str, Any] | None:
    """How fast eq 29's consensus settles on the mission's graph, from the Laplacian averaged
    over the link schedule (dropouts, session outages; message loss is left out: with
    extrapolation a lossy link still counts as up) and the delay scaling at the network's delay
    plus half the gamma period (:func:`consensus_settling`); a warning when it is slower than
    the mission is long."""
    n = len(plan.names)
    if n < 2 or m.coordination.mode != "tcpf":
        return None
    c = m.coordination
    times = np.arange(0.0, m.mission.duration_s, 0.01)
    L_mean = sum(laplacian(sched.adjacency(float(t))) for t in times) / len(times)
    tau = m.network.delay_s + 0.5 / c.gamma_rate_hz
    scale = float(delay_scale(np.array([tau]), plan.params.tc)[0])
    r = consensus_settling(np.asarray(L_mean), plan.params.tc, scale)
    base = consensus_settling(laplacian(sched.base), plan.params.tc, scale)
    if r.settling_s > m.mission.duration_s:
        warnings.append(
            f"the consensus settles in {r.settling_s:.0f} s (lambda_2 = {r.lambda_2:.4f} over "
            f"the dropouts), longer than duration_s = {m.mission.duration_s:g} s: a "
            "disagreement (a vehicle held back, a dropout) is not made up before the end; "
            "add links (lambda_2 grows with them) or fly a longer mission"
        )
    return {
        "lambda_2_base": base.lambda_2,
        "lambda_2_mean": r.lambda_2,
        "slowest_rate_per_s": r.rate,
        "settling_s": r.settling_s,
        "delay_scale": scale,
        "advice": link_advice(m, plan, sched, np.asarray(L_mean), scale, settle_within_s),
    }
