"""``gcs sweep MISSION --runs N``: N seeded runs of one mission by ``gcs sim``, and statistics.

Run i flies the mission with ``network.seed`` = S + i (message loss, the estimator's errors)
and, for each ``--vary KEY=LOW:HIGH``, a value drawn uniformly from [LOW, HIGH] by a generator
seeded with S + i, so every run is reproduced exactly by
``gcs sim MISSION --seed S+i --set KEY=VALUE ...`` with the values that ``sweep.json`` records.
Runs that can fly side by side (the same mission but for its vehicles, network,
disturbances and the gains held per vehicle, and the same phase timing) are flown in batches
of up to :data:`BATCH_MAX` by one controller and one vehicle model over all their vehicles
(:mod:`gcs.sim.lockstep`), each vehicle's numbers bit for bit those of its run alone; the
batches are spread over the machine's cores. Only the figures are kept (no logs are written). With
``--compare-clock`` every seed is flown a second time with the clock baseline (gamma = t).

``DIR/sweep.json``: ``runs`` (per run: ``seed``, ``mode``, ``vary``, ``status`` and the figures
of :data:`FIGURES`; status ``invalid`` with the ``error`` for a combination of drawn values that
cannot be flown), ``percentiles`` (per mode and figure: p50, p95, max over the runs that
have the figure), ``statuses`` (counts per mode) and ``wall_time_s``; ``DIR/sweep.png``: the
distributions.
"""

from __future__ import annotations

import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.machine import whole_cores
from gcs.mission import MissionError, load_mission
from gcs.mission.overrides import apply_overrides, parse_key_path
from gcs.mission.parse import parse_mission
from gcs.mission.schema import Mission
from gcs.mission.table import read_toml
from gcs.summary import largest_over_vehicles

__all__ = [
    "FIGURES",
    "Vary",
    "parse_vary",
    "run_overrides",
    "fly_run",
    "percentiles",
    "run_sweep",
    "progress_bar",
    "BatchProgress",
]

FIGURES = (
    "arrival_spread_s",
    "progress_spread_max_s",
    "min_separation_m",
    "gamma_spread_final",
    "max_final_error_m",
    "last_arrival_s",
)
"""The figures kept per run (those of ``summary.json``, maxima over the vehicles)."""


@dataclass(frozen=True)
class Vary:
    key: str
    low: float
    high: float


def parse_vary(text: str) -> Vary:
    """``KEY=LOW:HIGH`` -> :class:`Vary`; ValueError saying what is wrong."""
    key, sep, rng = text.partition("=")
    low, sep2, high = rng.partition(":")
    if not sep or not sep2:
        raise ValueError(f"--vary {text!r}: expected KEY=LOW:HIGH")
    parse_key_path(key)
    try:
        lo, hi = float(low), float(high)
    except ValueError:
        raise ValueError(f"--vary {text!r}: LOW and HIGH must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"--vary {text!r}: needs finite LOW <= HIGH")
    return Vary(key, lo, hi)


def run_overrides(seed: int, varies: Sequence[Vary]) -> dict[str, Any]:
    """The overrides of the run with this seed: the seed itself and the drawn variations."""
    rng = np.random.default_rng([seed, 0x5EED])
    out: dict[str, Any] = {"network.seed": seed}
    for v in varies:
        out[v.key] = float(rng.uniform(v.low, v.high))
    return out


@dataclass(frozen=True)
class MissionSource:
    """A mission file as read once: its name (for errors) and its TOML, so that a worker on
    another machine (``--dask``) needs no copy of the file."""

    file: str
    data: dict[str, Any]


Job = tuple["str | MissionSource", dict[str, Any], str]
"""One run of a sweep: (mission file or its source, overrides, mode)."""

BATCH_MAX = 64
"""The most runs flown side by side in one process: past ~50 runs of 4 vehicles numpy's cost
per call is shared out and a bigger batch only holds more memory."""
BATCH_MAX_VEHICLES = 1024
"""... and the most vehicles (16 runs of a 64-vehicle ring): beyond, the cost per vehicle no
longer falls (gcs bench batch) and the kept steps grow."""


def _row(job: Job) -> dict[str, Any]:
    file, overrides, mode = job
    return {
        "seed": overrides["network.seed"],
        "mode": mode,
        "vary": {k: v for k, v in overrides.items() if k != "network.seed"},
    }


def _mission(job: Job, validate: bool = True) -> Mission:
    """The run's mission, validated (MissionError for drawn values that cannot be flown)."""
    import dataclasses

    from gcs.check import validate_feasibility

    src, overrides, mode = job
    if isinstance(src, str):  # a file named (fly_run's callers): read here, as load_mission does
        src = MissionSource(src, read_toml(src))
    data = apply_overrides(src.data, overrides, src.file) if overrides else src.data
    m = parse_mission(data, src.file)
    if mode != m.coordination.mode:
        coord = dataclasses.replace(m.coordination, mode="clock" if mode == "clock" else "tcpf")
        m = dataclasses.replace(m, coordination=coord)
    if validate:
        validate_feasibility(m)
    return m


def _figures(row: dict[str, Any], s: dict[str, Any]) -> dict[str, Any]:
    """The sweep's figures of one run from its summary."""
    row["status"] = s["status"]
    for k in ("arrival_spread_s", "progress_spread_max_s", "min_separation_m"):
        row[k] = s[k]
    row["gamma_spread_final"] = s["gamma_spread_final"]
    row["max_final_error_m"] = largest_over_vehicles(s, "final_position_error_m")
    row["last_arrival_s"] = largest_over_vehicles(s, "arrival_time_s")
    for k in FIGURES:
        x = row[k]
        row[k] = None if x is None or not math.isfinite(x) else float(x)
    return row


def fly_runs(
    jobs: Sequence[Job], progress_queue: Any = None, batch: int = 0
) -> list[dict[str, Any]]:
    """Runs of one mission (in a worker process), flown side by side as one batch
    (:func:`gcs.sim.lockstep.fly`; they must share :func:`gcs.fleet.plan.batch_key`) -> their
    figures, in order. A run whose drawn values cannot be flown is recorded as ``invalid``.
    With a ``progress_queue``, (batch, how far 0..1) is put on it now and then."""
    from gcs.sim.lockstep import fly
    from gcs.sim.runner import summarize
    from gcs.summary import LOG_COLUMNS

    rows = [_row(job) for job in jobs]
    missions: dict[int, Mission] = {}
    for k, job in enumerate(jobs):
        try:
            missions[k] = _mission(job)
        except MissionError as exc:  # a combination of drawn values that cannot be flown
            rows[k].update(status="invalid", error=str(exc), **dict.fromkeys(FIGURES))
    if missions:
        t0 = time.perf_counter()
        q = progress_queue
        report = None if q is None else (lambda f: q.put((batch, f)))
        flown = fly(list(missions.values()), columns=LOG_COLUMNS, on_progress=report)
        wall = (time.perf_counter() - t0) / len(flown)  # each run's share of the batch
        for (k, m), run in zip(missions.items(), flown, strict=True):
            _figures(rows[k], summarize(m, run, wall))
    return rows


def fly_run(job: Job) -> dict[str, Any]:
    """One run alone: (mission file, overrides, mode) -> its figures."""
    return fly_runs([job])[0]


def batches(jobs: Sequence[Job], workers: int) -> list[list[int]]:
    """The jobs (by index) in batches of runs that can fly side by side (equal
    :func:`gcs.fleet.plan.batch_key`; a run that cannot be flown goes alone), each group cut
    into at least ``workers`` batches of at most :data:`BATCH_MAX` runs and
    :data:`BATCH_MAX_VEHICLES` vehicles for the processes."""
    from gcs.fleet.plan import batch_key, build_plan

    groups: dict[Any, list[int]] = {}
    fleet: dict[Any, int] = {}
    for k, job in enumerate(jobs):
        try:
            plan = build_plan(_mission(job, validate=False))  # the workers validate
            key: Any = (job[2], batch_key(plan))
            fleet[key] = len(plan.names)
        except MissionError:
            key = ("invalid", k)
        groups.setdefault(key, []).append(k)
    out = []
    for key, members in groups.items():
        most = max(1, min(BATCH_MAX, BATCH_MAX_VEHICLES // fleet.get(key, 1)))
        parts = max(min(workers, len(members)), math.ceil(len(members) / most))
        size = math.ceil(len(members) / parts)
        out += [members[i : i + size] for i in range(0, len(members), size)]
    return out


def percentiles(runs: list[dict[str, Any]], mode: str) -> dict[str, dict[str, float | None]]:
    """p50, p95 and max of each figure over the runs of ``mode`` that have it."""
    out: dict[str, dict[str, float | None]] = {}
    for k in FIGURES:
        xs = np.array([r[k] for r in runs if r["mode"] == mode and r[k] is not None], dtype=float)
        if xs.size == 0:
            out[k] = {"p50": None, "p95": None, "max": None, "n": 0}
        else:
            out[k] = {
                "p50": float(np.percentile(xs, 50)),
                "p95": float(np.percentile(xs, 95)),
                "max": float(xs.max()),
                "n": int(xs.size),
            }
    return out


def progress_bar(done: int, total: int) -> None:
    """A progress bar on standard error (for a terminal)."""
    width = 30
    fill = int(width * done / max(total, 1))
    sys.stderr.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs")
    sys.stderr.flush()
    if done == total:
        sys.stderr.write("\n")


class BatchProgress:
    """How far a sweep's batches have flown (each 0..1, from the progress its batch puts on a
    queue, 1 when its figures are in), said as runs done whenever that count moves."""

    def __init__(
        self, parts: list[list[int]], total: int, progress: Callable[[int, int], None] | None
    ) -> None:
        self.parts, self.total, self.progress = parts, total, progress
        self.far = [0.0] * len(parts)
        self._shown = -1

    def moved(self, batch: int, fraction: float) -> None:
        self.far[batch] = max(self.far[batch], fraction)

    def report(self) -> None:
        now = round(sum(f * len(p) for f, p in zip(self.far, self.parts, strict=True)))
        if self.progress and now != self._shown:
            self.progress(now, self.total)
            self._shown = now


def _in_processes(
    stack: ExitStack,
    work: list[Job],
    parts: list[list[int]],
    n_jobs: int,
    progress: Callable[[int, int], None] | None,
) -> list[tuple[int, dict[str, Any]]]:
    """The batches in this machine's processes: (index in ``work``, figures) of every run,
    the progress reported as the batches fly."""
    out: list[tuple[int, dict[str, Any]]] = []
    shown = BatchProgress(parts, len(work), progress)
    pool = stack.enter_context(ProcessPoolExecutor(max_workers=n_jobs))
    queue = stack.enter_context(multiprocessing.Manager()).Queue() if progress else None
    futures = {
        pool.submit(fly_runs, [work[k] for k in part], queue, b): b for b, part in enumerate(parts)
    }
    pending = set(futures)
    while pending:
        done, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
        for d in done:
            b = futures[d]
            out += zip(parts[b], d.result(), strict=True)
            shown.moved(b, 1.0)
        while queue is not None and not queue.empty():
            shown.moved(*queue.get())
        shown.report()
    return out


def run_sweep(
    file: str,
    runs: int,
    varies: Sequence[Vary],
    seed: int = 0,
    compare_clock: bool = False,
    jobs: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    wall_clock: Callable[[], float] = time.perf_counter,
    dask_scheduler: str | None = None,
) -> dict[str, Any]:
    """Fly the runs and return the sweep's report (what ``sweep.json`` holds). The mission is
    validated with every variation at both ends of its range before anything flies. The
    batches run in this machine's processes, or as tasks of the Dask cluster whose scheduler
    is at ``dask_scheduler`` (gcs.tools.sweep_dask); the runs' figures are the same either way."""
    base = load_mission(file)
    for v in varies:
        for end in (v.low, v.high):
            load_mission(file, {v.key: end})
    modes = [base.coordination.mode] + (["clock"] if compare_clock else [])
    src = MissionSource(file, read_toml(file))
    work: list[Job] = [
        (src, run_overrides(seed + i, varies), mode) for i in range(runs) for mode in modes
    ]
    t0 = wall_clock()
    slots: list[dict[str, Any] | None] = [None] * len(work)
    with ExitStack() as stack:
        if dask_scheduler is None:
            n_jobs = max(1, min(jobs or whole_cores(), len(work)))
            flown = _in_processes(stack, work, batches(work, n_jobs), n_jobs, progress)
        else:
            from gcs.tools.sweep_dask import on_dask

            n_jobs, flown = on_dask(stack, dask_scheduler, work, batches, progress)
        for k, row in flown:
            slots[k] = row
    wall = wall_clock() - t0
    rows = [r for r in slots if r is not None]  # every slot is filled, in the order of work
    return {
        "mission": base.mission.name,
        "file": file,
        "runs": rows,
        "seeds": [seed, seed + runs - 1],
        "vary": [{"key": v.key, "low": v.low, "high": v.high} for v in varies],
        "percentiles": {mode: percentiles(rows, mode) for mode in modes},
        "statuses": {
            mode: {
                st: sum(1 for r in rows if r["mode"] == mode and r["status"] == st)
                for st in sorted({r["status"] for r in rows})
            }
            for mode in modes
        },
        "jobs": n_jobs,
        "wall_time_s": wall,
    }
