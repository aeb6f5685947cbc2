"""Attitude math: skew matrices, rotation vectors, quaternions, roll/pitch/yaw.

Rotation matrices are ``C_ab`` mapping b-coordinates to a (``v_a = C_ab @ v_b``).
Quaternions, where they appear, are scalar-last ``[x, y, z, w]`` (scipy's order)
and represent the same rotation as the matrix. Roll, pitch, yaw are the ZYX
Euler angles of the body relative to local NED: ``C_nb = R_z(yaw) R_y(pitch) R_x(roll)``
(Groves eq. 2.22 transposed; Jekeli eq. 1.87).

scipy's :class:`~scipy.spatial.transform.Rotation` does the conversions; the
functions here fix the conventions and shapes and add what scipy lacks
(skew matrices, re-orthonormalisation, batched quaternion products).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ._validate import as_array


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Skew-symmetric matrix ``[v x]`` with ``skew(v) @ w == cross(v, w)``.

    Parameters
    ----------
    v : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Examples
    --------
    >>> skew([1.0, 2.0, 3.0]) @ [0.0, 0.0, 1.0]
    array([ 2., -1.,  0.])
    """
    v = as_array(v, "v", (-1, 3))
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def unskew(m: ArrayLike) -> NDArray[np.float64]:
    """The vector of the skew-symmetric part of ``m``, inverse of :func:`skew`."""
    m = as_array(m, "m", (-1, 3, 3))
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def rotvec_to_dcm(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix ``exp([rotvec x])``, shape (..., 3, 3)."""
    rv = as_array(rotvec, "rotvec", (-1, 3))
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(rv.shape[:-1] + (3, 3))


def dcm_to_rotvec(C: ArrayLike) -> NDArray[np.float64]:
    """Rotation vector of a rotation matrix, shape (..., 3)."""
    C = as_array(C, "C", (-1, 3, 3))
    return Rotation.from_matrix(C.reshape(-1, 3, 3)).as_rotvec().reshape(C.shape[:-2] + (3,))


def dcm_to_quat(C: ArrayLike) -> NDArray[np.float64]:
    """Quaternion ``[x, y, z, w]`` of a rotation matrix, shape (..., 4)."""
    C = as_array(C, "C", (-1, 3, 3))
    return Rotation.from_matrix(C.reshape(-1, 3, 3)).as_quat().reshape(C.shape[:-2] + (4,))


def quat_to_dcm(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a quaternion ``[x, y, z, w]`` (normalised first)."""
    q = as_array(q, "q", (-1, 4))
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))


def euler_to_dcm(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """``C_nb`` from roll, pitch, yaw [rad] (ZYX: yaw first, then pitch, then roll).

    Examples
    --------
    >>> np.round(euler_to_dcm(0.0, 0.0, np.pi / 2) @ [1.0, 0.0, 0.0], 12)
    array([0., 1., 0.])
    """
    roll, pitch, yaw = np.broadcast_arrays(
        as_array(roll, "roll"), as_array(pitch, "pitch"), as_array(yaw, "yaw")
    )
    angles = np.stack([yaw, pitch, roll], axis=-1)
    return (
        Rotation.from_euler("ZYX", angles.reshape(-1, 3))
        .as_matrix()
        .reshape(angles.shape[:-1] + (3, 3))
    )


def dcm_to_euler(C_nb: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """Roll, pitch, yaw [rad] of ``C_nb``; yaw in (-pi, pi], pitch in [-pi/2, pi/2].

    Computed from the matrix elements directly (Groves eq. 2.23), which is
    exact away from pitch = +-90 deg and does not warn there.
    """
    C = as_array(C_nb, "C_nb", (-1, 3, 3))
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    pitch = -np.arcsin(np.clip(C[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(C[..., 1, 0], C[..., 0, 0])
    return roll, pitch, yaw


def orthonormalize(C: ArrayLike) -> NDArray[np.float64]:
    """Nearest rotation matrix (polar decomposition by SVD), shape (..., 3, 3)."""
    C = as_array(C, "C", (-1, 3, 3))
    u, _, vt = np.linalg.svd(C)
    out = u @ vt
    # guard against reflections
    det = np.linalg.det(out)
    if np.any(det < 0):
        raise ValueError("Expected `C` to be close to a rotation matrix, got a reflection")
    return out


# --- batched quaternion algebra for the strapdown's hot path -------------------------
# These take component-first ("structure of arrays") stacks: a quaternion series is
# (4, n) with rows x, y, z, w, a vector series (3, n), so that every operation runs
# on contiguous rows. Use them through the strapdown; the public conversions above
# follow the (n, 4) / (n, 3) convention.


def quat_mul(p: NDArray, q: NDArray) -> NDArray:
    """Hamilton product ``p * q`` of component-first quaternions, (4, ...) broadcasting.

    ``C(p * q) = C(p) @ C(q)`` for the rotation matrices of :func:`quat_to_dcm`.
    """
    px, py, pz, pw = p[0], p[1], p[2], p[3]
    qx, qy, qz, qw = q[0], q[1], q[2], q[3]
    shape = np.broadcast_shapes(p.shape, q.shape)
    if len(shape) == 1:
        return np.array(
            [
                pw * qx + px * qw + py * qz - pz * qy,
                pw * qy - px * qz + py * qw + pz * qx,
                pw * qz + px * qy - py * qx + pz * qw,
                pw * qw - px * qx - py * qy - pz * qz,
            ]
        )
    out = np.empty(shape)
    x, y, z, w = out[0], out[1], out[2], out[3]
    np.multiply(pw, qx, out=x)
    x += px * qw
    x += py * qz
    x -= pz * qy
    np.multiply(pw, qy, out=y)
    y -= px * qz
    y += py * qw
    y += pz * qx
    np.multiply(pw, qz, out=z)
    z += px * qy
    z -= py * qx
    z += pz * qw
    np.multiply(pw, qw, out=w)
    w -= px * qx
    w -= py * qy
    w -= pz * qz
    return out


def quat_from_rotvec(rv: NDArray) -> NDArray:
    """Quaternion (4, n) of ``exp([rv x])`` for rotation vectors (3, n), exact for tiny angles."""
    a2 = rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]
    a = np.sqrt(a2)
    # sin(a/2)/a with its Taylor series below 1e-4 rad (error < 1e-20)
    small = a < 1e-4
    k = np.where(small, 0.5 - a2 / 48.0, np.sin(0.5 * a) / np.where(small, 1.0, a))
    return np.array([rv[0] * k, rv[1] * k, rv[2] * k, np.cos(0.5 * a)])


def quat_rotate(q: NDArray, v: NDArray) -> NDArray:
    """Rotate component-first vectors ``v`` (3, n) by unit quaternions ``q`` (4, n)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    v0, v1, v2 = v[0], v[1], v[2]
    t0 = 2.0 * (y * v2 - z * v1)
    t1 = 2.0 * (z * v0 - x * v2)
    t2 = 2.0 * (x * v1 - y * v0)
    return np.array(
        [
            v0 + w * t0 + (y * t2 - z * t1),
            v1 + w * t1 + (z * t0 - x * t2),
            v2 + w * t2 + (x * t1 - y * t0),
        ]
    )


def quat_cumprod(q: NDArray, block: int | None = None) -> NDArray:
    """Prefix products ``q[:, 0] * q[:, 1] * ... * q[:, k]`` for every k; (4, n) -> (4, n).

    The product is associative. Up to 4096 elements it is a doubling scan
    (``log2(n)`` vectorised products, O(n log n) work); longer series are
    evaluated in blocks: sequential products inside blocks of length ``block``
    (vectorised across blocks), a recursive prefix over the block totals, and
    one combining product (O(n) work, O(sqrt(n)) Python steps). The rounding
    differs from a sequential loop by a few ulp per level.
    """
    n = q.shape[1]
    if block is None:
        if n <= 4096:
            # short series: inclusive doubling scan, log2(n) vectorised products
            out = q.copy()
            s = 1
            while s < n:
                out[:, s:] = quat_mul(out[:, :-s], out[:, s:])
                s *= 2
            return out
        block = int(np.sqrt(n))
    if n <= block:
        out = np.empty_like(q)
        if n:
            out[:, 0] = q[:, 0]
        for k in range(1, n):
            out[:, k] = quat_mul(out[:, k - 1], q[:, k])
        return out
    nb = -(-n // block)
    pad = nb * block - n
    qq = np.zeros((4, nb * block))
    qq[3] = 1.0
    qq[:, :n] = q
    # (4, block, nb): step k of every block is a contiguous row
    local = np.ascontiguousarray(qq.reshape(4, nb, block).transpose(0, 2, 1))
    for k in range(1, block):
        local[:, k] = quat_mul(local[:, k - 1], local[:, k])
    totals = quat_cumprod(local[:, -1])
    # element (k, b) = totals[b - 1] * local[k, b]
    local[:, :, 1:] = quat_mul(totals[:, None, :-1], local[:, :, 1:])
    out = local.transpose(0, 2, 1).reshape(4, nb * block)
    return out[:, : n] if pad else out


def cross(a: NDArray, b: NDArray) -> NDArray:
    """Cross product ``a x b`` of two (3,) vectors or of component-first (3, ...) stacks.

    Faster than ``np.cross`` for single vectors and for stacks; the one cross
    product of the library.

    Examples
    --------
    >>> cross(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    array([0., 0., 1.])
    """
    if a.ndim == 1 and b.ndim == 1:
        return np.array(
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        )
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def rodrigues(phi: NDArray) -> NDArray:
    """``exp([phi x])`` of one (3,) rotation vector, without input checks (hot path).

    Rodrigues' formula, with its series below 1e-4 rad; :func:`rotvec_to_dcm`
    is the checked, stacked version.
    """
    a2 = float(phi @ phi)
    if a2 < 1e-8:
        s1 = 1.0 - a2 / 6.0
        s2 = 0.5 - a2 / 24.0
    else:
        a = np.sqrt(a2)
        s1 = np.sin(a) / a
        s2 = (1.0 - np.cos(a)) / a2
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    return np.eye(3) + s1 * K + s2 * (K @ K)
