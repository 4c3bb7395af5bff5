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


def expm_so3(w: Array) -> Array:
    """exp(S(w)) by Rodrigues' formula, batched; exact for any rotation vector w."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = hat(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a * K + b * (K @ K)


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


def _rotation_of_quat_map() -> Array:
    """The linear map from q q^T (flattened, 16) to |q|^2 R (row-major, 9) of the rotation of
    quaternion q = (w, x, y, z): R00 = w^2 + x^2 - y^2 - z^2, R01 = 2 (x y - w z), ..."""
    lin = np.zeros((16, 9))
    w, x, y, z = range(4)
    terms = {
        (0, 0): ((w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)),
        (0, 1): ((x, y, 2), (w, z, -2)),
        (0, 2): ((x, z, 2), (w, y, 2)),
        (1, 0): ((x, y, 2), (w, z, 2)),
        (1, 1): ((w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)),
        (1, 2): ((y, z, 2), (w, x, -2)),
        (2, 0): ((x, z, 2), (w, y, -2)),
        (2, 1): ((y, z, 2), (w, x, 2)),
        (2, 2): ((w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)),
    }
    for (i, j), ts in terms.items():
        for a, b, c in ts:
            lin[4 * a + b, 3 * i + j] += c
    return lin


_R_OF_QQ = _rotation_of_quat_map()


def quat_to_rot(q: Array) -> Array:
    """Unit quaternion (w, x, y, z) to the rotation matrix it represents (body to world); a
    quaternion off unit length is normalized (|q|^2 R is quadratic in q: one outer product
    and one linear map, :func:`_rotation_of_quat_map`)."""
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, 4)
    qq = (flat[:, :, None] * flat[:, None, :]).reshape(-1, 16)
    R = (qq @ _R_OF_QQ) / np.einsum("ij,ij->i", flat, flat)[:, None]
    return R.reshape(q.shape[:-1] + (3, 3))


def _shepperd_map() -> tuple[Array, Array]:
    """The linear map from R's nine entries (row-major) to the symmetric matrix Q = 4 q q^T
    (flattened, 16): its diagonal is 1 + tr R and 1 + 2 R_ii - tr R, its off-diagonal the
    sums and differences of R's off-diagonal pairs."""
    lin, const = np.zeros((9, 16)), np.zeros(16)
    r = {(i, j): 3 * i + j for i in range(3) for j in range(3)}
    signs = ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1))
    for k, sg in enumerate(signs):  # Q_kk
        const[5 * k] = 1.0
        for i in range(3):
            lin[r[i, i], 5 * k] = sg[i]
    pairs = {  # Q_ab = Q_ba: (entry, sign) terms
        (0, 1): (((2, 1), 1), ((1, 2), -1)),
        (0, 2): (((0, 2), 1), ((2, 0), -1)),
        (0, 3): (((1, 0), 1), ((0, 1), -1)),
        (1, 2): (((0, 1), 1), ((1, 0), 1)),
        (1, 3): (((0, 2), 1), ((2, 0), 1)),
        (2, 3): (((1, 2), 1), ((2, 1), 1)),
    }
    for (a, b), terms in pairs.items():
        for e, sg_ in terms:
            lin[r[e], 4 * a + b] = lin[r[e], 4 * b + a] = sg_
    return lin, const


_Q_OF_R, _Q_CONST = _shepperd_map()
_Q_DIAG = np.array([0, 5, 10, 15])


def rot_to_quat(R: Array) -> Array:
    """Rotation matrix to unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method: the
    column of Q = 4 q q^T whose diagonal entry, 4 q_k^2, is largest, batched over any leading
    axes; Q is one linear map of R, :func:`_shepperd_map`)."""
    R = np.asarray(R, dtype=float)
    M = R.reshape(-1, 9)
    Q = M @ _Q_OF_R + _Q_CONST
    k = np.argmax(Q[:, _Q_DIAG], axis=1)
    col = Q.reshape(-1, 4, 4)[np.arange(len(M)), k]  # 4 q_k q, q_k of the largest magnitude
    col *= np.where(col[:, :1] < 0.0, -1.0, 1.0)
    col /= np.sqrt(np.einsum("ij,ij->i", col, col))[:, None]
    return col.reshape(R.shape[:-2] + (4,))
