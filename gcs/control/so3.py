"""SO(3) helpers, batched over a leading axis.

``hat`` maps R^3 to so(3) (the paper's S(.)), ``vee`` is its inverse. Arrays have shape
(..., 3) for vectors and (..., 3, 3) for matrices.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
AnyArray = NDArray[Any]

__all__ = [
    "Array",
    "BoolArray",
    "AnyArray",
    "hat",
    "vee",
    "attitude_error",
    "psi",
    "expm_so3",
    "rotation_z",
    "quat_to_rot",
    "rot_to_quat",
    "cross",
    "dot",
    "row_norm",
    "clip",
]


def _levi_civita() -> Array:
    eps = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[i, j, k], eps[i, k, j] = 1.0, -1.0
    return eps


_EPS = _levi_civita()


def cross(a: Array, b: Array) -> Array:
    """a x b over the last axis, (a x b)_i = eps_ijk a_j b_k in one einsum (a tenth of
    np.cross's time on a few vehicles, a sixth of nine element-wise products)."""
    return np.einsum("ijk,...j,...k->...i", _EPS, a, b)


def dot(a: Array, b: Array) -> Array:
    """a . b over the last axis (one einsum: a third of a product and a sum's time)."""
    return np.einsum("...i,...i->...", a, b)


def row_norm(a: Array) -> Array:
    """|a| over the last axis: bit for bit ``np.linalg.norm(a, axis=-1)`` (its sum of squares
    in the same order) without its Python wrapper, which costs more than the sum on a few
    vehicles."""
    return np.sqrt(np.add.reduce(a * a, axis=-1))


def clip(a: Array, lo: Array | float, hi: Array | float) -> Array:
    """``np.clip(a, lo, hi)`` bit for bit (NaN stays NaN) as two ufuncs, without its wrapper."""
    return np.minimum(np.maximum(a, lo), hi)


def hat(w: Array) -> Array:
    """S(w): the skew-symmetric matrix with S(w) u = w x u."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def vee(S: Array) -> Array:
    """Inverse of :func:`hat` (reads the lower-triangular entries)."""
    S = np.asarray(S, dtype=float)
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], axis=-1)


def psi(R_tilde: Array) -> Array:
    """Psi(R~) = 1/2 tr(I - R~)  (eq 11); 0 at identity, 2 at a half turn."""
    return 0.5 * (3.0 - np.einsum("...ii->...", R_tilde))


_VEE_ROWS, _VEE_COLS = [2, 0, 1], [1, 2, 0]  # vee reads entries (3,2), (1,3), (2,1)


def attitude_error(R_tilde: Array) -> Array:
    """e_R = 1/2 vee(R~ - R~^T)  (eq 12)."""
    R_tilde = np.asarray(R_tilde)
    lower = R_tilde[..., _VEE_ROWS, _VEE_COLS]
    upper = R_tilde[..., _VEE_COLS, _VEE_ROWS]
    return 0.5 * (lower - upper)


_I3 = np.eye(3)


def expm_so3(w: Array) -> Array:
    """exp(S(w)) by Rodrigues' formula, batched; exact for any rotation vector w."""
    w = np.asarray(w, dtype=float)
    theta = row_norm(w)[..., None, None]
    K = hat(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return _I3 + a * K + b * (K @ K)


def rotation_z(yaw: Array | float) -> Array:
    """Rotation about +z by ``yaw`` radians (batched over the shape of ``yaw``)."""
    yaw = np.asarray(yaw, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros(yaw.shape + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def _rotation_of_quat_terms() -> tuple[NDArray[np.intp], Array]:
    """|q|^2 R of the rotation of quaternion q = (w, x, y, z), row-major, as four signed
    entries of q q^T (flattened) per entry of R: R00 = w^2 + x^2 - y^2 - z^2,
    R01 = 2 (x y - w z) = xy + yx - wz - zw, ..."""
    w, x, y, z = range(4)
    terms = (
        ((w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)),
        ((x, y, 1), (y, x, 1), (w, z, -1), (z, w, -1)),
        ((x, z, 1), (z, x, 1), (w, y, 1), (y, w, 1)),
        ((x, y, 1), (y, x, 1), (w, z, 1), (z, w, 1)),
        ((w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)),
        ((y, z, 1), (z, y, 1), (w, x, -1), (x, w, -1)),
        ((x, z, 1), (z, x, 1), (w, y, -1), (y, w, -1)),
        ((y, z, 1), (z, y, 1), (w, x, 1), (x, w, 1)),
        ((w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)),
    )
    index = np.array([[4 * i + j for i, j, _ in row] for row in terms], dtype=np.intp)
    sign = np.array([[float(c) for _, _, c in row] for row in terms])
    return index, sign


_QQ_INDEX, _QQ_SIGN = _rotation_of_quat_terms()


def quat_to_rot(q: Array) -> Array:
    """Unit quaternion (w, x, y, z) to the rotation matrix it represents (body to world); a
    quaternion off unit length is normalized. |q|^2 R is quadratic in q: four signed entries
    of q q^T for each entry (:func:`_rotation_of_quat_terms`), summed in order, so that a
    vehicle's R is the same bit for bit whatever the batch (a matrix product through BLAS is
    not: gcs sweep reproduces a run alone exactly)."""
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, 4)
    qq = (flat[:, :, None] * flat[:, None, :]).reshape(-1, 16)
    R = (
        np.add.reduce(qq[:, _QQ_INDEX] * _QQ_SIGN, axis=2)
        / np.add.reduce(flat * flat, axis=1)[:, None]
    )
    return R.reshape(q.shape[:-1] + (3, 3))


def _shepperd_terms() -> tuple[NDArray[np.intp], Array, Array]:
    """The symmetric matrix Q = 4 q q^T (flattened, 16) of a rotation R as three signed
    entries of R (row-major) and a constant per entry: its diagonal is 1 + tr R and
    1 + 2 R_kk - tr R, its off-diagonal the sums and differences of R's off-diagonal pairs
    (a third term of sign 0 pads those)."""
    index = np.zeros((16, 3), dtype=np.intp)
    sign, const = np.zeros((16, 3)), np.zeros(16)
    diag = ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1))
    for k, sg in enumerate(diag):
        index[5 * k], sign[5 * k], const[5 * k] = (0, 4, 8), sg, 1.0
    pairs = {  # Q_ab = Q_ba: (entry of R, sign) twice
        (0, 1): ((7, 1), (5, -1)),
        (0, 2): ((2, 1), (6, -1)),
        (0, 3): ((3, 1), (1, -1)),
        (1, 2): ((1, 1), (3, 1)),
        (1, 3): ((2, 1), (6, 1)),
        (2, 3): ((5, 1), (7, 1)),
    }
    for (a, b), ((e1, s1), (e2, s2)) in pairs.items():
        for k in (4 * a + b, 4 * b + a):
            index[k, :2], sign[k, :2] = (e1, e2), (s1, s2)
    return index, sign, const


_Q_INDEX, _Q_SIGN, _Q_CONST = _shepperd_terms()
_Q_DIAG = np.array([0, 5, 10, 15])


def rot_to_quat(R: Array) -> Array:
    """Rotation matrix to unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method: the
    column of Q = 4 q q^T whose diagonal entry, 4 q_k^2, is largest, batched over any leading
    axes; Q's entries are sums of a few of R's, :func:`_shepperd_terms`, in order)."""
    R = np.asarray(R, dtype=float)
    M = R.reshape(-1, 9)
    Q = np.add.reduce(M[:, _Q_INDEX] * _Q_SIGN, axis=2) + _Q_CONST
    k = np.argmax(Q[:, _Q_DIAG], axis=1)
    col = Q.reshape(-1, 4, 4)[np.arange(len(M)), k]  # 4 q_k q, q_k of the largest magnitude
    col *= np.where(col[:, :1] < 0.0, -1.0, 1.0)
    col /= row_norm(col)[:, None]
    return col.reshape(R.shape[:-2] + (4,))
