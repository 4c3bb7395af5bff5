"""Rotations of the vehicle model, batched over N vehicles as (k, N) rows (NED / FRD).

Every product of a small matrix and a (k, N) array here is written as elementwise products
summed over fewer than 8 terms, which numpy adds in order whatever N is: a vehicle's numbers
are then the same whether it is stepped alone or with hundreds of others (gcs sweep batches
runs side by side and reproduces each of them exactly; BLAS's matrix products do not, by 1 ulp).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["mat_rows", "cross_rows", "quat_rate", "body_z", "quat_to_rot", "quat_yaw", "quat_yaws"]

# dq/dt = 1/2 Xi(q) omega with Xi[k, j] = sign * q[index] (rows w, x, y, z; columns p, q, r)
_QI = np.array([[1, 2, 3], [0, 3, 2], [3, 0, 1], [2, 1, 0]])
_QS3 = (
    0.5
    * np.array([[-1.0, -1.0, -1.0], [1.0, -1.0, 1.0], [1.0, 1.0, -1.0], [-1.0, 1.0, 1.0]])[
        :, :, None
    ]
)
# third column of R(q) = (2(xz + wy), 2(yz - wx), w^2 - x^2 - y^2 + z^2): row k is
# sum_m _ZC[k, m] q[_ZA[k, m]] q[_ZB[k, m]] (q = w, x, y, z)
_ZA = np.array([[1, 0, 3, 2], [2, 0, 3, 1], [0, 1, 2, 3]])
_ZB = np.array([[3, 2, 1, 0], [3, 1, 2, 0], [0, 1, 2, 3]])
_ZC = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 1.0, -1.0], [1.0, -1.0, -1.0, 1.0]])[:, :, None]


def mat_rows(M: Array, X: Array) -> Array:
    """M @ X for a (k, j) matrix with j < 8 and a (j, N) array, summed in order (see above)."""
    return np.add.reduce(M[:, :, None] * X[None, :, :], axis=1)


def cross_rows(a: Array, b: Array) -> Array:
    """a x b for (3, N) arrays (np.cross with axis=0 is several times slower)."""
    out = np.empty_like(a)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


def quat_rate(q: Array, omega: Array) -> Array:
    """dq/dt = 1/2 q * (0, omega) for (4, N) quaternions (w, x, y, z) and (3, N) body rates."""
    return np.add.reduce(_QS3 * q[_QI] * omega[None, :, :], axis=1)


def body_z(q: Array) -> Array:
    """R(q) e3, the body z axis in NED, for (4, N) unit quaternions: (3, N)."""
    return np.add.reduce(_ZC * q[_ZA] * q[_ZB], axis=1)


def quat_to_rot(q: Array) -> Array:
    """(N, 4) quaternions (w, x, y, z) to (N, 3, 3) rotation matrices."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quat_yaw(q: Array) -> float:
    """Heading from north of one (w, x, y, z) body FRD -> NED quaternion, rad (plain floats:
    the commanders ask for it at every tick; :func:`quat_yaws` for many)."""
    w, x, y, z = (float(c) for c in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_yaws(q: Array) -> Array:
    """:func:`quat_yaw` of (k, 4) quaternions, rad (k,)."""
    w, x, y, z = q.T
    return np.asarray(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
