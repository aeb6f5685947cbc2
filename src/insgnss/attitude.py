"""Attitude math: cross products, skew matrices, rotation vectors, quaternions,
roll/pitch/yaw, frame rotations about z. The one home of each in the library.

Rotation matrices are ``C_ab`` mapping b-coordinates to a (``v_a = C_ab @ v_b``).
Quaternions, where they appear, are scalar-last ``[x, y, z, w]`` (scipy's order)
and represent the same rotation as the matrix. Roll, pitch, yaw are the ZYX
Euler angles of the body relative to local NED: ``C_nb = R_z(yaw) R_y(pitch) R_x(roll)``
(Groves eq. 2.22 transposed; Jekeli eq. 1.87).

- :func:`cross`, :func:`skew`, :func:`unskew`: the cross product and its matrix;
- :func:`rotvec_to_dcm` (checked) and :func:`rodrigues` (unchecked): ``exp([phi x])``;
- :func:`euler_to_dcm`, :func:`dcm_to_euler`, :func:`dcm_to_rotvec`,
  :func:`dcm_to_quat`, :func:`quat_to_dcm`, :func:`orthonormalize`: conversions
  (scipy's :class:`~scipy.spatial.transform.Rotation` where it has them, with the
  conventions and shapes fixed here);
- :class:`FrameRotationZ`: ``R_3(theta)``, the change of coordinates into a frame
  turned about z (the Earth's rotation between two epochs);
- :func:`quat_mul`, :func:`quat_from_rotvec`, :func:`quat_rotate`,
  :func:`quat_cumprod`: batched quaternion algebra for the strapdown's hot path.

The unchecked kernels (:func:`cross`, :func:`rodrigues`, :class:`FrameRotationZ`
and the quaternion algebra) take arrays as they are, for callers that validated
their input already.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ._validate import as_array, rotation_matrix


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
    return _skew(as_array(v, "v", (-1, 3)))


def _skew(v: NDArray) -> NDArray[np.float64]:
    """:func:`skew` without input checks."""
    if v.ndim == 1:  # one vector (the hot path of :func:`rodrigues`)
        return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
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


def cross(a: NDArray, b: NDArray, *, axis: int = 0) -> NDArray:
    """Cross product ``a x b`` of (3,) vectors or of stacks, without input checks.

    Parameters
    ----------
    a, b : ndarray
        Vectors of shape (3,), or stacks whose components lie along ``axis``
        (broadcast against each other over the other axes).
    axis : int
        The axis of the components: 0 for component-first (3, ...) stacks, the
        layout of the strapdown's hot path; -1 for (..., 3) series.

    Returns
    -------
    ndarray
        Components along ``axis``, like the inputs.

    Examples
    --------
    >>> cross(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    array([0., 0., 1.])
    >>> cross(np.array([[1.0, 0.0, 0.0]]), np.array([0.0, 1.0, 0.0]), axis=-1)
    array([[0., 0., 1.]])
    """
    if a.ndim == 1 and b.ndim == 1:
        return np.array(
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        )
    if axis != 0:
        a = np.moveaxis(a, axis, 0) if a.ndim > 1 else a
        b = np.moveaxis(b, axis, 0) if b.ndim > 1 else b
    out = np.empty((3,) + np.broadcast_shapes(a.shape[1:], b.shape[1:]))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out if axis == 0 else np.moveaxis(out, 0, axis)


def rotvec_to_dcm(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix ``exp([rotvec x])`` of rotation vectors [rad], shape (..., 3, 3).

    Parameters
    ----------
    rotvec : array_like, shape (..., 3)
        Rotation vectors [rad] (axis times angle).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        :func:`rodrigues` of the checked input.

    Examples
    --------
    >>> np.round(rotvec_to_dcm([0.0, 0.0, np.pi / 2]) @ [1.0, 0.0, 0.0], 12)
    array([0., 1., 0.])
    """
    return rodrigues(as_array(rotvec, "rotvec", (-1, 3)))


def rodrigues(phi: NDArray) -> NDArray[np.float64]:
    """``exp([phi x])`` of rotation vectors [rad], without input checks (hot path).

    Rodrigues' formula ``I + sin(a)/a K + (1 - cos a)/a^2 K^2`` with ``K = [phi x]``
    and ``a = |phi|``, the coefficients by their Taylor series below 1e-4 rad (the
    first omitted terms, ``a^4/120`` and ``a^4/720``, are below 1e-18 there, far
    below rounding); :func:`rotvec_to_dcm` is the checked version.

    Parameters
    ----------
    phi : ndarray, shape (3,) or (..., 3)

    Returns
    -------
    ndarray, shape (3, 3) or (..., 3, 3)
    """
    K = _skew(phi)
    if phi.ndim == 1:
        a2 = float(phi @ phi)
        if a2 < 1e-8:
            s1 = 1.0 - a2 / 6.0
            s2 = 0.5 - a2 / 24.0
        else:
            a = np.sqrt(a2)
            s1 = np.sin(a) / a
            s2 = (1.0 - np.cos(a)) / a2
        return np.eye(3) + s1 * K + s2 * (K @ K)
    a2v = (phi * phi).sum(axis=-1)
    small = a2v < 1e-8
    den = np.where(small, 1.0, a2v)
    av = np.sqrt(den)
    s1v = np.where(small, 1.0 - a2v / 6.0, np.sin(av) / av)[..., None, None]
    s2v = np.where(small, 0.5 - a2v / 24.0, (1.0 - np.cos(av)) / den)[..., None, None]
    return np.eye(3) + s1v * K + s2v * (K @ K)


def dcm_to_rotvec(C: ArrayLike) -> NDArray[np.float64]:
    """Rotation vector of a rotation matrix, shape (..., 3).

    ``C`` must be a rotation (``|C C^T - I| <= 1e-6``, det +1), else ``ValueError``.
    """
    C = rotation_matrix(C, "C", (-1, 3, 3))
    return Rotation.from_matrix(C.reshape(-1, 3, 3)).as_rotvec().reshape(C.shape[:-2] + (3,))


def dcm_to_quat(C: ArrayLike) -> NDArray[np.float64]:
    """Quaternion ``[x, y, z, w]`` of a rotation matrix, shape (..., 4).

    ``C`` must be a rotation (``|C C^T - I| <= 1e-6``, det +1), else ``ValueError``.
    """
    C = rotation_matrix(C, "C", (-1, 3, 3))
    return Rotation.from_matrix(C.reshape(-1, 3, 3)).as_quat().reshape(C.shape[:-2] + (4,))


def quat_to_dcm(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a quaternion ``[x, y, z, w]`` (normalised first)."""
    q = as_array(q, "q", (-1, 4))
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))


def euler_to_dcm(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """``C_nb = R_z(yaw) R_y(pitch) R_x(roll)`` from roll, pitch, yaw [rad], in closed form.

    ZYX: yaw first, then pitch, then roll (Groves eq. 2.22 transposed).

    Parameters
    ----------
    roll, pitch, yaw : array_like
        Angles [rad], broadcastable to a common shape (...).

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Examples
    --------
    >>> np.round(euler_to_dcm(0.0, 0.0, np.pi / 2) @ [1.0, 0.0, 0.0], 12)
    array([0., 1., 0.])
    """
    roll, pitch, yaw = np.broadcast_arrays(
        as_array(roll, "roll"), as_array(pitch, "pitch"), as_array(yaw, "yaw")
    )
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    C = np.empty(roll.shape + (3, 3))
    C[..., 0, 0] = cp * cy
    C[..., 0, 1] = sr * sp * cy - cr * sy
    C[..., 0, 2] = cr * sp * cy + sr * sy
    C[..., 1, 0] = cp * sy
    C[..., 1, 1] = sr * sp * sy + cr * cy
    C[..., 1, 2] = cr * sp * sy - sr * cy
    C[..., 2, 0] = -sp
    C[..., 2, 1] = sr * cp
    C[..., 2, 2] = cr * cp
    return C


def dcm_to_euler(C_nb: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """Roll, pitch, yaw [rad] of ``C_nb``; yaw in (-pi, pi], pitch in [-pi/2, pi/2].

    Computed from the matrix elements directly (Groves eq. 2.23), which is
    exact away from pitch = +-90 deg and does not warn there.

    Raises
    ------
    ValueError
        ``C_nb`` not a rotation: ``|C C^T - I| > 1e-6`` (use :func:`orthonormalize`
        on a matrix read with few digits) or a reflection (det -1).
    """
    C = rotation_matrix(C_nb, "C_nb", (-1, 3, 3))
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


class FrameRotationZ:
    """``R_3(theta)``: coordinates in a frame turned by ``+theta`` about the z axis.

    ``R_3(theta) = [[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]`` (Jekeli's
    notation), the change of coordinates from a frame a to a frame b that is a
    turned by ``theta`` about their common z axis: ``v_b = R_3(theta) v_a`` (the
    vector itself seen to turn by ``-theta``). E.g. ECEF at time ``t`` from an
    inertial frame that coincided with it at ``t_0``:
    ``theta = omega_ie (t - t_0)``. The sines and cosines are evaluated once, at
    construction, for every :meth:`apply`; no input checks (hot path).

    Parameters
    ----------
    theta : float or ndarray, shape (...)
        Angle(s) [rad].

    Attributes
    ----------
    theta, cos, sin : ndarray, shape (...)
        The angle(s) [rad], their cosines and sines.

    Examples
    --------
    >>> R = FrameRotationZ(np.pi / 2)
    >>> np.round(R.apply(np.array([1.0, 0.0, 0.0])), 12)
    array([ 0., -1.,  0.])
    >>> np.round(R.inverse().apply(R.apply(np.array([1.0, 2.0, 3.0]))), 12)
    array([1., 2., 3.])
    """

    __slots__ = ("theta", "cos", "sin", "_one")

    def __init__(self, theta: ArrayLike) -> None:
        self.theta = np.asarray(theta, dtype=np.float64)
        self.cos = np.cos(self.theta)
        self.sin = np.sin(self.theta)
        self._one = self.theta.ndim == 0

    def inverse(self) -> FrameRotationZ:
        """``R_3(theta)^T = R_3(-theta)`` (no new sines and cosines evaluated)."""
        out = object.__new__(FrameRotationZ)
        out.theta, out.cos, out.sin, out._one = -self.theta, self.cos, -self.sin, self._one
        return out

    def apply(self, v: NDArray, *, axis: int = 0) -> NDArray[np.float64]:
        """``R_3(theta) v`` for a (3,) vector, a (3, 3) matrix or a stack of vectors.

        Parameters
        ----------
        v : ndarray
            Components along ``axis`` (0: a (3,) vector, the rows of a (3, k)
            matrix, whose product ``R_3 @ v`` this is, or a component-first
            (3, ...) stack; -1: a (..., 3) series). The angles broadcast
            against the other axes.
        axis : int

        Returns
        -------
        ndarray
            A new array, components along ``axis`` (C-contiguous in that layout).
        """
        c, s = self.cos, self.sin
        if self._one and axis == 0:  # one angle (the step API): no broadcasting
            return np.array([c * v[0] + s * v[1], c * v[1] - s * v[0], v[2]])
        vv = np.moveaxis(v, axis, 0) if axis != 0 else v
        x, y = vv[0], vv[1]
        shape = np.broadcast_shapes(x.shape, np.shape(c))
        k = axis % (len(shape) + 1)
        out = np.empty(shape[:k] + (3,) + shape[k:])
        oo = np.moveaxis(out, k, 0) if k else out
        np.multiply(c, x, out=oo[0])
        oo[0] += s * y
        np.multiply(c, y, out=oo[1])
        oo[1] -= s * x
        oo[2] = vv[2]
        return out

    def as_matrix(self) -> NDArray[np.float64]:
        """The matrix ``R_3(theta)``, shape (3, 3) or (..., 3, 3)."""
        c, s = self.cos, self.sin
        if self._one:
            return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        m = np.zeros(self.theta.shape + (3, 3))
        m[..., 0, 0] = m[..., 1, 1] = c
        m[..., 0, 1] = s
        m[..., 1, 0] = -s
        m[..., 2, 2] = 1.0
        return m

    def as_quat(self) -> NDArray[np.float64]:
        """The quaternion of ``R_3(theta)``, component-first: ``[0, 0, -sin(theta/2),
        cos(theta/2)]``, shape (4, ...) (the layout of :func:`quat_mul`)."""
        q = np.zeros((4,) + self.theta.shape)
        q[2] = -np.sin(0.5 * self.theta)
        q[3] = np.cos(0.5 * self.theta)
        return q

    def __repr__(self) -> str:
        return f"FrameRotationZ(theta={np.array2string(self.theta, precision=6)})"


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
    """Rotate component-first vectors ``v`` (3, n) by unit quaternions ``q`` (4, n).

    ``v + w t + u x t`` with ``t = 2 u x v``, ``u = q[:3]``, ``w = q[3]``.
    """
    u, w = q[:3], q[3]
    t = cross(u, v)
    t *= 2.0
    out = v + w * t
    out += cross(u, t)
    return out


def quat_cumprod(q: NDArray, block: int | None = None) -> NDArray:
    """Prefix (running) products of the quaternions ``q[:, :k + 1]`` for every k; (4, n) -> (4, n).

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
