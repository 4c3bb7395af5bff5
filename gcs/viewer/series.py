"""``/vehicles/<name>``: one vehicle's state at one control step, for Foxglove's Plot panel.

The message is a ROS 2 message definition (schema encoding ``ros2msg``, named
``tcpf/msg/VehicleState``) in CDR (``cdr``), which Foxglove, the MCAP readers
(``mcap-ros2-support``) and ROS 2 tools decode without our code. CDR holds the 35 numbers as
raw little-endian float64, so a step of 64 vehicles is 64 byte copies rather than 2,500 numbers
printed as text (JSON cost as much as the CSV log: about 1 ms a step at 64 vehicles).

Plot paths are the field names: ``/vehicles/A.gamma``, ``/vehicles/A.e_x``,
``/vehicles/A.position.z``. Frames and units as in ``log.csv`` (:mod:`gcs.flightlog`).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gcs.control.so3 import row_norm
from gcs.fleet.phase import Phase
from gcs.flightlog import COLUMN, VECTOR_COLUMNS, StepFrame

__all__ = ["SCHEMA_NAME", "SCHEMA_TEXT", "SCALARS", "VECTORS", "SeriesEncoder", "vehicle_topic"]

SCHEMA_NAME = "tcpf/msg/VehicleState"
SCALARS = {
    "t": "mission time, s (0 starts the coordinated phase)",
    "wall_time": "gcs run: wall time, s since 1970 (NaN in gcs sim)",
    "gamma": "virtual time gamma_i, s",
    "gamma_dot": "its rate",
    "gamma_ddot": "gamma_ddot of eq 29, 1/s",
    "alpha_bar": "alpha_bar_i of eq 29",
    "laplacian_gamma": "(L gamma)_i of eq 29 as this agent saw it, s",
    "e_x": "||e_x|| of eq 2, m",
    "e_v": "||e_v|| of eq 3, m/s",
    "e_r": "||e_R|| of eq 12",
    "psi": "Psi(R~) of eq 11",
    "f_n": "thrust of eq 27 (after clipping), N",
    "thrust_norm": "normalized thrust sent, 0..1",
    "psi_d": "desired heading, ENU rad",
}
VECTORS = {
    "position": "position, ENU m",
    "velocity": "velocity, ENU m/s",
    "x_d": "reference x_d(gamma), ENU m",
    "e_x_vec": "e_x of eq 2, ENU m",
    "omega_c": "body-rate command of eq 28, FLU rad/s",
    "rates_frd": "body rates sent in SET_ATTITUDE_TARGET, FRD rad/s",
    "d_hat": "steady force estimate, ENU N",
}
SCHEMA_TEXT = (
    "\n".join(f"float64 {k}  # {d}" for k, d in SCALARS.items())
    + "\n"
    + "\n".join(f"tcpf/Vec3 {k}  # {d}" for k, d in VECTORS.items())
    + "\nbool clipped  # eq 27 was clipped to [0, f_max]"
    + "\nbool kept_apart  # the keep-apart barrier changed A"
    + "\nuint32 links_up_count"
    + "\nuint32 neighbours_count"
    + "\nstring vehicle"
    + "\nstring phase  # as in log.csv"
    + "\nstring[] links_up  # neighbours whose link the schedule has up now"
    + "\nstring[] neighbours  # neighbours used in eq 29 now (heard from recently)"
    + "\n" + "=" * 80 + "\nMSG: tcpf/Vec3\nfloat64 x\nfloat64 y\nfloat64 z\n"
)  # fmt: skip
"""The ``ros2msg`` definition of :data:`SCHEMA_NAME`, with the one type it uses."""

_CDR_LE = b"\x00\x01\x00\x00"
"""CDR's encapsulation header: plain CDR, little endian."""
_N_FLOATS = len(SCALARS) + 3 * len(VECTORS)
_FIXED = _N_FLOATS * 8  # bytes of the floats, after the header; a multiple of 8
_PHASES = {p.value: p.name.lower() for p in Phase}


_NORMED = ("ex", "ev", "eR")
"""The vectors of the step's table whose norms the message carries (e_x, e_v, e_R)."""
_SOURCES = (
    ["t", "wall_time", "gamma", "gamma_dot", "gamma_ddot", "alpha_bar", "L_gamma"]
    + [f"|{key}|" for key in _NORMED]
    + ["psi", "f_n", "thrust_norm", "psi_d"]
    + [c for key in ("pos", "vel", "xd", "ex", "w", "rate", "dhat") for c in VECTOR_COLUMNS[key]]
)
"""Where each of the message's floats comes from, in its order (SCALARS, then VECTORS): a
column of the step's table (gcs.flightlog), a vector's norm, or t and wall_time."""
assert len(_SOURCES) == _N_FLOATS
_FROM_TABLE = [k for k, src in enumerate(_SOURCES) if src in COLUMN]
_TABLE_COLS = [COLUMN[src] for src in _SOURCES if src in COLUMN]
_NORMS = [_SOURCES.index(f"|{key}|") for key in _NORMED]
_NORM_COLS = [COLUMN[c] for key in _NORMED for c in VECTOR_COLUMNS[key]]


def vehicle_topic(name: str) -> str:
    return f"/vehicles/{name}"


def _pad(offset: int) -> bytes:
    """Zeros that bring a CDR offset (counted after the header) to a multiple of 4."""
    return b"\x00" * (-offset % 4)


def _string(text: str, offset: int) -> bytes:
    raw = text.encode() + b"\x00"
    return _pad(offset) + struct.pack("<I", len(raw)) + raw


def _strings(items: Sequence[str], offset: int) -> bytes:
    out = _pad(offset) + struct.pack("<I", len(items))
    for s in items:
        out += _string(s, offset + len(out))
    return out


class SeriesEncoder:
    """Encodes ``/vehicles/<name>`` for the vehicles ``names``; link masks' columns are
    ``fleet_names``. What follows a message's floats is cached by its content."""

    def __init__(self, names: Sequence[str], fleet_names: Sequence[str]) -> None:
        self.names = list(names)
        self.fleet_names = list(fleet_names)
        self._tails: dict[tuple[object, ...], bytes] = {}

    def encode(self, frame: StepFrame, wall_time: float | None = None) -> list[bytes]:
        """One message per vehicle of ``names``, in their order."""
        n = len(self.names)
        col = frame.col
        floats = np.empty((n, _N_FLOATS), dtype="<f8")
        floats[:, 0] = frame.t
        floats[:, 1] = np.nan if wall_time is None else wall_time
        floats[:, _FROM_TABLE] = frame.table[:, _TABLE_COLS]
        floats[:, _NORMS] = row_norm(frame.table[:, _NORM_COLS].reshape(n, len(_NORMED), 3))
        raw = floats.tobytes()
        clipped = (col("clipped") != 0).tolist()
        kept = (col("kept_apart") != 0).tolist()
        phases = frame.phase.tolist()
        links_up, linked = frame.links_up, frame.linked
        out = []
        for i, name in enumerate(self.names):
            # what follows the floats changes only with the flags, the phase and the links:
            # made once for each such state of each vehicle
            key = (
                i,
                clipped[i],
                kept[i],
                phases[i],
                links_up[i].tobytes(),
                linked[i].tobytes(),
            )
            tail = self._tails.get(key)
            if tail is None:
                tail = self._tails[key] = self._tail(
                    name, clipped[i], kept[i], phases[i], links_up[i], linked[i]
                )
            out.append(_CDR_LE + raw[i * _FIXED : (i + 1) * _FIXED] + tail)
        return out

    def _tail(
        self,
        name: str,
        clipped: bool,
        kept: bool,
        phase: int,
        links_up: NDArray[np.bool_],
        linked: NDArray[np.bool_],
    ) -> bytes:
        """The message after its floats: two bools, two uint32 (aligned to 4 after the
        bools), then the strings, each aligned as CDR wants it at its offset."""
        body = struct.pack("<??2xII", clipped, kept, int(links_up.sum()), int(linked.sum()))
        off = _FIXED + len(body)
        for text in (name, _PHASES[phase]):
            s = _string(text, off)
            body += s
            off += len(s)
        for mask in (links_up, linked):
            s = _strings([self.fleet_names[j] for j in np.flatnonzero(mask)], off)
            body += s
            off += len(s)
        return body
