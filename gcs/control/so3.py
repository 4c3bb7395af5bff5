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


def cross(a: Array, b: Array) -> Array:
    """a x b over the last axis (np.cross is several times slower on small batches)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def dot(a: Array, b: Array) -> Array:
    """a . b over the last axis."""
    return (a * b).sum(axis=-1)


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
    return 0.5 * (3.0 - np.trace(R_tilde, axis1=-2, axis2=-1))


def attitude_error(R_tilde: Array) -> Array:
    """e_R = 1/2 vee(R~ - R~^T)  (eq 12)."""
    return 0.5 * vee(R_tilde - np.swapaxes(R_tilde, -1, -2))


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


def quat_to_rot(q: Array) -> Array:
    """Unit quaternion (w, x, y, z) to the rotation matrix it represents (body to world)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def rot_to_quat(R: Array) -> Array:
    """Rotation matrix to unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method: from
    the largest of trace, R00, R11, R22, batched over any leading axes)."""
    R = np.asarray(R, dtype=float)
    M = R.reshape(-1, 3, 3)
    r00, r11, r22 = M[:, 0, 0], M[:, 1, 1], M[:, 2, 2]
    d10, d02, d21 = M[:, 1, 0] - M[:, 0, 1], M[:, 0, 2] - M[:, 2, 0], M[:, 2, 1] - M[:, 1, 2]
    s01, s02, s12 = M[:, 0, 1] + M[:, 1, 0], M[:, 0, 2] + M[:, 2, 0], M[:, 1, 2] + M[:, 2, 1]
    tr = r00 + r11 + r22
    which = np.argmax(np.stack([tr, r00, r11, r22]), axis=0)
    # the branch's own component is s / 4, the others the differences and sums over s
    big = np.stack([1.0 + tr, 1.0 + r00 - r11 - r22, 1.0 + r11 - r00 - r22, 1.0 + r22 - r00 - r11])
    s = 2.0 * np.sqrt(np.maximum(big[which, np.arange(len(M))], 0.0))
    cand = np.stack(
        [
            np.stack([0.25 * s, d21 / s, d02 / s, d10 / s], axis=-1),
            np.stack([d21 / s, 0.25 * s, s01 / s, s02 / s], axis=-1),
            np.stack([d02 / s, s01 / s, 0.25 * s, s12 / s], axis=-1),
            np.stack([d10 / s, s02 / s, s12 / s, 0.25 * s], axis=-1),
        ]
    )
    out = cand[which, np.arange(len(M))]
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    out[out[:, 0] < 0] *= -1.0
    return out.reshape(R.shape[:-2] + (4,))
