"""The per-step flight log: one CSV file, one row per (control step, vehicle).

The format (``log.csv`` in a run's output folder) is plain CSV with a header row, so that a
spreadsheet, pandas (``pd.read_csv``) or numpy can read it; a crash leaves every flushed row
readable (rows are flushed at least once a second). Columns, all SI, frames as named:

=================  ===========================================================================
t                  mission time, s (t = 0 starts the coordinated phase)
vehicle            vehicle name
phase              takeoff | coordinated | hold | land | done | lost | held
gamma, gamma_dot   virtual time gamma_i (s) and its rate; gamma_ddot (1/s) from eq 29
alpha_bar          alpha_bar_i of eq 29; L_gamma: (L gamma)_i as this agent saw it, s
x, y, z            position, ENU m; vx, vy, vz velocity, ENU m/s
xd_x, xd_y, xd_z   reference x_d(gamma) (or the take-off / landing line), ENU m
ex_*, ev_*, eR_*   e_x (m), e_v (m/s) and e_R of eqs 2, 3 and 12, ENU / body FLU
psi                Psi(R~) of eq 11
f_n                thrust command of eq 27 (after clipping), N
wx, wy, wz         body-rate command of eq 28, rad/s, body FLU
thrust_norm        normalized thrust sent (0..1); rate_x, rate_y, rate_z the rates sent, FRD
dhat_x, _y, _z     steady force estimate d_hat subtracted from A (gcs.control.disturbance), ENU N
psi_d              desired heading, ENU rad (turns from the initial heading before t = 0)
true_x, _y, _z     the simulated truth's position, ENU m, where the vehicle tells it (gcs sim,
                   vehicle-sim and PX4 SIH's HIL_STATE_QUATERNION), else empty (nan)
clipped            1 if eq 27 was clipped to [0, f_max]
kept_apart         1 if the keep-apart barrier changed A (gcs.control.keep_apart)
links_up           neighbours whose link is up now (the schedule; with a range radio, also within
                   range_m at equal gamma), '+'-separated
neighbours         neighbours used in eq 29 now (heard from recently), '+'-separated
=================  ===========================================================================
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import Array
from gcs.fleet.phase import ControlStep, Phase

__all__ = [
    "COLUMNS",
    "FlightLogWriter",
    "FlightLog",
    "StepKeeper",
    "StepFrame",
    "StepRecord",
    "read_log",
    "step_frame",
    "step_table",
    "NUMERIC",
    "COLUMN",
    "VECTOR_COLUMNS",
]

PHASE_NAMES = {p.value: p.name.lower() for p in Phase}
VECTOR_COLUMNS = {  # the three columns of each vector, by key
    "pos": ("x", "y", "z"),
    "vel": ("vx", "vy", "vz"),
    "xd": ("xd_x", "xd_y", "xd_z"),
    "ex": ("ex_x", "ex_y", "ex_z"),
    "ev": ("ev_x", "ev_y", "ev_z"),
    "eR": ("eR_x", "eR_y", "eR_z"),
    "w": ("wx", "wy", "wz"),
    "rate": ("rate_x", "rate_y", "rate_z"),
    "dhat": ("dhat_x", "dhat_y", "dhat_z"),
    "true": ("true_x", "true_y", "true_z"),
}
_V = VECTOR_COLUMNS
COLUMNS = (
    ["t", "vehicle", "phase", "gamma", "gamma_dot", "gamma_ddot", "alpha_bar", "L_gamma"]
    + list(_V["pos"] + _V["vel"] + _V["xd"] + _V["ex"] + _V["ev"] + _V["eR"])
    + ["psi", "f_n"]
    + list(_V["w"])
    + ["thrust_norm"]
    + list(_V["rate"])
    + list(_V["dhat"])
    + ["psi_d"]
    + list(_V["true"])
    + ["clipped", "kept_apart", "links_up", "neighbours"]
)


_N_NUMERIC = len(COLUMNS) - 7  # all but t, vehicle, phase, the flags, links_up, neighbours
_NUMERIC = [c for c in COLUMNS if c not in ("t", "vehicle", "phase", "links_up", "neighbours")]
"""The numeric columns, in file order: the keys of a :class:`FlightLog`'s ``num``."""
NUMERIC = tuple(_NUMERIC)
COLUMN = {c: k for k, c in enumerate(_NUMERIC)}
"""Each numeric column's index in a step's table (:func:`step_table`)."""


@dataclass(frozen=True)
class StepRecord:
    """What one control step logs, in ``log.csv`` and in ``flight.mcap`` (gcs.viewer)."""

    step: ControlStep
    x: Array
    """(N, 3) positions, ENU m (what the controller read)."""
    v: Array
    """(N, 3) velocities, ENU m/s."""
    R: Array
    """(N, 3, 3) attitudes, body FLU in ENU."""
    rates_frd: Array
    """(N, 3) body rates sent, FRD rad/s."""
    thrust_norm: Array
    """(N,) normalized thrust sent."""
    links_up: NDArray[np.bool_]
    """(N, fleet) links the schedule has up now, row i hearing column j."""
    x_true: Array | None = None
    """(N, 3) the true positions, ENU m, where known (None: none)."""


def _fmt(v: float) -> str:
    return f"{v:.12g}"


def step_table(rec: StepRecord) -> Array:
    """(N, columns) the step's numbers in file order (:data:`_NUMERIC`), flags as 0 / 1."""
    step = rec.step
    pf = step.out.pf
    return np.column_stack(
        [
            step.gamma,
            step.gamma_dot,
            step.out.gamma_ddot,
            step.out.alpha_bar,
            step.L_gamma,
            rec.x,
            rec.v,
            step.x_d,
            pf.e_x,
            pf.e_v,
            pf.e_R,
            pf.psi,
            pf.f,
            pf.omega_c,
            rec.thrust_norm,
            rec.rates_frd,
            step.d_hat,
            step.psi_d,
            np.full((len(rec.x), 3), np.nan) if rec.x_true is None else rec.x_true,
            pf.thrust_clipped,
            step.out.kept_apart,
        ]
    )


@dataclass(frozen=True)
class StepFrame:
    """One control step of N vehicles as the flight's files and views read it (log.csv, the
    summary's steps, flight.mcap and the live view): its numbers in file order, phases,
    attitudes and link masks. Made from a control step (:func:`step_frame`), or from the
    steps that agents publish (gcs.monitor), so that every sink reads one form."""

    t: float
    """Mission time, s."""
    phase: NDArray[np.int64]
    """(N,) :class:`gcs.fleet.phase.Phase` values."""
    table: Array
    """(N, len(NUMERIC)) the numeric columns (:func:`step_table`)."""
    R: Array
    """(N, 3, 3) attitudes, body FLU in ENU."""
    links_up: NDArray[np.bool_]
    """(N, fleet) links the schedule has up now, row i hearing column j."""
    linked: NDArray[np.bool_]
    """(N, fleet) neighbours used in eq 29 now."""

    def col(self, name: str) -> Array:
        """(N,) one numeric column."""
        return self.table[:, COLUMN[name]]

    def vec(self, key: str) -> Array:
        """(N, 3) for one of pos, vel, xd, ex, ev, eR, w, rate, dhat."""
        k = COLUMN[VECTOR_COLUMNS[key][0]]
        return self.table[:, k : k + 3]


def step_frame(rec: StepRecord) -> StepFrame:
    """The frame of a control step."""
    step = rec.step
    return StepFrame(step.t, step.phase, step_table(rec), rec.R, rec.links_up, step.linked)


class _LinkNames:
    """'+'-joined names of the columns set in a link mask's rows, cached by mask."""

    def __init__(self, names: list[str]) -> None:
        self.names = names
        self._row: dict[bytes, str] = {}
        self._whole: dict[bytes, list[str]] = {}

    def row(self, mask: NDArray[np.bool_]) -> str:
        key = mask.tobytes()
        text = self._row.get(key)
        if text is None:
            text = "+".join(self.names[j] for j in np.flatnonzero(mask))
            self._row[key] = text
        return text

    def rows(self, masks: NDArray[np.bool_]) -> list[str]:
        """One string per row of an (N, fleet) mask (links change seldom: cached whole)."""
        key = masks.tobytes()
        out = self._whole.get(key)
        if out is None:
            out = [self.row(m) for m in masks]
            self._whole[key] = out
        return out


class FlightLogWriter:
    """Appends rows; flushes at least every ``flush_s`` of wall time and on close."""

    def __init__(
        self,
        path: Path,
        names: list[str],
        flush_s: float = 1.0,
        wall_clock: Callable[[], float] = time.monotonic,
        fleet_names: list[str] | None = None,
    ) -> None:
        self.path = path
        self.names = names
        self.fleet_names = list(names) if fleet_names is None else list(fleet_names)
        """Names of the columns of the link masks (the whole fleet, for a shard)."""
        self._fh: IO[str] = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        self._fh.write(",".join(COLUMNS) + "\n")
        self._row_fmt = "%s,%s,%s," + ",".join(["%.12g"] * _N_NUMERIC) + ",%d,%d,%s,%s\n"
        self._flush_s = flush_s
        self._clock = wall_clock
        self._last_flush = wall_clock()
        self.rows = 0
        self._links = _LinkNames(self.fleet_names)

    def write(self, frame: StepFrame, rows: NDArray[np.bool_] | None = None) -> None:
        """Rows for every vehicle (or those in ``rows``) at one control step."""
        links_up, linked, phase = frame.links_up, frame.linked, frame.phase
        t = _fmt(frame.t)
        values = frame.table.tolist()
        which = range(len(self.names)) if rows is None else np.flatnonzero(rows).tolist()
        # one formatting of every row of the step: the vehicle's text fields, its numbers,
        # its flags and its link names, in file order
        fields: list[object] = []
        for i in which:
            fields += (t, self.names[i], PHASE_NAMES[int(phase[i])])
            fields += values[i][:_N_NUMERIC]
            fields += (int(values[i][_N_NUMERIC]), int(values[i][_N_NUMERIC + 1]))
            fields += (self._links.row(links_up[i]), self._links.row(linked[i]))
        self._fh.write((self._row_fmt * len(which)) % tuple(fields))
        self.rows += len(which)
        now = self._clock()
        if now - self._last_flush >= self._flush_s:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()


class StepKeeper:
    """Every step in memory, for the summary: :meth:`log` gives the :class:`FlightLog` that
    reading ``log.csv`` back would give, without parsing it and with the values' full
    precision (the file holds 12 significant digits), so that the file is an export.

    The steps may hold several fleets of ``names`` laid end to end (gcs sweep's batch), each
    with its link masks over its own fleet; :meth:`log` gives one fleet's, with the numeric
    ``columns`` kept (a sweep keeps only those the summary reads).
    """

    def __init__(
        self,
        names: list[str],
        columns: Sequence[str] | None = None,
        fleet_names: list[str] | None = None,
    ) -> None:
        """``fleet_names``: the columns of the link masks (the whole fleet, for a shard)."""
        self.names = list(names)
        self.columns = list(_NUMERIC if columns is None else columns)
        """The numeric columns kept (all by default)."""
        self._cols = [_NUMERIC.index(c) for c in self.columns]
        self._all = self.columns == _NUMERIC
        self._t: list[float] = []
        self._phase: list[NDArray[np.int64]] = []
        self._table: list[Array] = []
        self._links: list[tuple[NDArray[np.bool_], NDArray[np.bool_]]] = []
        # every fleet's masks are over the same names: its own, or the whole fleet of a shard
        self._link_names = _LinkNames(self.names if fleet_names is None else list(fleet_names))

    def keep(self, frame: StepFrame) -> None:
        self._t.append(float(_fmt(frame.t)))  # the time as written: 9.87, not 9.870000000000001
        self._phase.append(frame.phase.copy())
        table = frame.table
        self._table.append(table if self._all else table[:, self._cols])
        self._links.append((frame.links_up, frame.linked))

    def log(self, fleet: int = 0, steps: int | None = None) -> FlightLog:
        """Fleet ``fleet``'s first ``steps`` steps (all kept steps by default)."""
        n = len(self.names)
        T = len(self._t) if steps is None else steps
        rows = slice(fleet * n, (fleet + 1) * n)
        t = np.array(self._t[:T])
        if T == 0:
            return FlightLog(list(self.names), t, np.zeros((0, n), dtype=str), {}, [], [])
        data = np.stack([k[rows] for k in self._table[:T]])
        phase = np.array(
            [[PHASE_NAMES[int(p)] for p in k[rows]] for k in self._phase[:T]], dtype=str
        ).reshape(T, n)
        num = {c: data[:, :, j] for j, c in enumerate(self.columns)}
        names = self._link_names
        up = [names.rows(u[rows]) for u, _ in self._links[:T]]
        used = [names.rows(u[rows]) for _, u in self._links[:T]]
        return FlightLog(list(self.names), t, phase, num, up, used)


@dataclass(frozen=True)
class FlightLog:
    """A log read back: per-vehicle arrays on a common time grid (T steps x N vehicles)."""

    names: list[str]
    t: Array
    """(T,) mission times."""
    phase: NDArray[np.str_]
    """(T, N) phase names."""
    num: dict[str, Array]
    """Numeric column -> (T, N) array (NaN where a vehicle has no row at that step)."""
    links_up: list[list[str]]
    """links_up strings per step, per vehicle."""
    neighbours: list[list[str]]

    def vec(self, key: str) -> Array:
        """(T, N, 3) for one of pos, vel, xd, ex, ev, eR, w, rate."""
        return np.stack([self.num[c] for c in VECTOR_COLUMNS[key]], axis=-1)


def read_log(path: Path) -> FlightLog:
    """Read a log (tolerates a truncated last line, as a crash may leave)."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [r for r in reader if len(r) == len(header)]
    col = {c: k for k, c in enumerate(header)}
    names: list[str] = []
    for r in rows:
        if r[col["vehicle"]] not in names:
            names.append(r[col["vehicle"]])
    times = sorted({float(r[col["t"]]) for r in rows})
    t_index = {t: k for k, t in enumerate(times)}
    v_index = {n: k for k, n in enumerate(names)}
    T, N = len(times), len(names)
    numeric = [c for c in header if c not in ("vehicle", "phase", "links_up", "neighbours", "t")]
    num = {c: np.full((T, N), np.nan) for c in numeric}
    phase = np.full((T, N), "", dtype=object)
    links = [["" for _ in range(N)] for _ in range(T)]
    neigh = [["" for _ in range(N)] for _ in range(T)]
    for r in rows:
        k = t_index[float(r[col["t"]])]
        i = v_index[r[col["vehicle"]]]
        for c in numeric:
            num[c][k, i] = float(r[col[c]])
        phase[k, i] = r[col["phase"]]
        links[k][i] = r[col["links_up"]]
        neigh[k][i] = r[col["neighbours"]]
    return FlightLog(names, np.array(times), phase.astype(str), num, links, neigh)
