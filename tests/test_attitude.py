"""Attitude conventions and round trips."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from insgnss import attitude as att


def _random_dcms(n, seed=0):
    rng = np.random.default_rng(seed)
    return att.rotvec_to_dcm(rng.normal(size=(n, 3)))


def test_skew_is_cross():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, 5, 3))
    np.testing.assert_allclose(att.skew(a) @ b[..., None], np.cross(a, b)[..., None], atol=1e-15)
    np.testing.assert_allclose(att.unskew(att.skew(a)), a, atol=0)


def test_cross_in_both_layouts_is_numpys():
    """Component-first stacks, (n, 3) series and single vectors, broadcast; rounding of
    products of unit-normal numbers: 1e-15."""
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 50, 3))
    want = np.cross(a, b)
    np.testing.assert_allclose(att.cross(a, b, axis=-1), want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(att.cross(a.T, b.T), want.T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(att.cross(a[0], b[0]), want[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(att.cross(a[0], b, axis=-1), np.cross(a[0], b), rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(att.cross(a.T, b[0]), np.cross(a, b[0]).T, rtol=0, atol=1e-15)


def test_rotvec_to_dcm_is_scipys_and_rodrigues_per_vector():
    """One Rodrigues formula, stacked or per vector, series below 1e-4 rad; against
    scipy: a few ulp of entries of size 1 on either side, 2e-15."""
    rng = np.random.default_rng(6)
    scale = rng.choice([1e-9, 1e-5, 9.9e-5, 1.01e-4, 1e-3, 1.0, 3.0], size=(140, 1))
    rv = rng.normal(size=(140, 3)) / np.sqrt(3.0) * scale
    C = att.rotvec_to_dcm(rv)
    np.testing.assert_allclose(C, Rotation.from_rotvec(rv).as_matrix(), rtol=0, atol=2e-15)
    np.testing.assert_allclose(C, np.array([att.rodrigues(v) for v in rv]), rtol=0, atol=1e-15)
    assert att.rotvec_to_dcm(rv[:7].reshape(7, 1, 3)).shape == (7, 1, 3, 3)
    with pytest.raises(ValueError, match="`rotvec`.*shape"):
        att.rotvec_to_dcm(np.zeros(4))


def test_frame_rotation_z():
    """R_3(theta) as a matrix, applied in both layouts, inverted, as a quaternion."""
    rng = np.random.default_rng(7)
    theta = rng.uniform(-np.pi, np.pi, 20)
    R = att.FrameRotationZ(theta)
    c, s = np.cos(theta), np.sin(theta)
    M = np.zeros((20, 3, 3))
    M[:, 0, 0] = M[:, 1, 1] = c
    M[:, 0, 1], M[:, 1, 0], M[:, 2, 2] = s, -s, 1.0
    np.testing.assert_array_equal(R.as_matrix(), M)
    v = rng.normal(size=(20, 3))
    Mv = np.einsum("nij,nj->ni", M, v)
    np.testing.assert_allclose(R.apply(v, axis=-1), Mv, rtol=0, atol=1e-15)
    np.testing.assert_allclose(R.apply(v.T), Mv.T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(R.inverse().apply(Mv, axis=-1), v, rtol=0, atol=1e-15)
    np.testing.assert_allclose(att.quat_to_dcm(R.as_quat().T), M, rtol=0, atol=1e-15)
    # a frame turned by +90 deg sees the x axis on its -y axis
    R90 = att.FrameRotationZ(np.pi / 2)
    np.testing.assert_allclose(R90.apply(np.array([1.0, 0.0, 0.0])), [0.0, -1.0, 0.0],
                               rtol=0, atol=1e-16)
    # one angle on the rows of a matrix: R_3 @ C
    C = rng.normal(size=(3, 4))
    np.testing.assert_allclose(R90.apply(C), R90.as_matrix() @ C, rtol=0, atol=1e-15)
    assert repr(att.FrameRotationZ(0.25)) == "FrameRotationZ(theta=0.25)"


def test_round_trips():
    C = _random_dcms(200)
    np.testing.assert_allclose(att.rotvec_to_dcm(att.dcm_to_rotvec(C)), C, atol=1e-14)
    np.testing.assert_allclose(att.quat_to_dcm(att.dcm_to_quat(C)), C, atol=1e-14)
    r, p, y = att.dcm_to_euler(C)
    np.testing.assert_allclose(att.euler_to_dcm(r, p, y), C, atol=1e-12)


def test_euler_convention_zyx():
    # yaw 90 deg: body x (forward) points east
    C = att.euler_to_dcm(0.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(C @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    # pitch +30 deg: nose up, body x has a negative down component
    C = att.euler_to_dcm(0.0, np.radians(30), 0.0)
    np.testing.assert_allclose(C @ [1, 0, 0], [np.cos(np.radians(30)), 0, -0.5], atol=1e-15)
    # roll +30 deg: right wing down, body y has a positive down component
    C = att.euler_to_dcm(np.radians(30), 0.0, 0.0)
    np.testing.assert_allclose(C @ [0, 1, 0], [0, np.cos(np.radians(30)), 0.5], atol=1e-15)
    # C = Rz(yaw) Ry(pitch) Rx(roll)
    r, p, y = 0.3, -0.2, 2.5
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(att.euler_to_dcm(r, p, y), Rz @ Ry @ Rx, atol=1e-15)


def test_euler_to_dcm_is_scipys_zyx():
    """The closed form against scipy's intrinsic ZYX sequence (yaw, pitch, roll)."""
    rng = np.random.default_rng(3)
    e = rng.uniform(-np.pi, np.pi, (200, 3))
    e[:, 1] /= 2
    want = Rotation.from_euler("ZYX", e[:, ::-1]).as_matrix()
    np.testing.assert_allclose(att.euler_to_dcm(e[:, 0], e[:, 1], e[:, 2]), want, rtol=0,
                               atol=1e-15)


def test_euler_ranges_and_values():
    r, p, y = att.dcm_to_euler(att.euler_to_dcm(-3.0, 1.2, -3.1))
    np.testing.assert_allclose([r, p, y], [-3.0, 1.2, -3.1], atol=1e-12)


def test_orthonormalize():
    C = _random_dcms(10)
    rng = np.random.default_rng(3)
    noisy = C + 1e-6 * rng.normal(size=C.shape)
    O = att.orthonormalize(noisy)
    np.testing.assert_allclose(O @ np.swapaxes(O, -1, -2), np.broadcast_to(np.eye(3), O.shape),
                               atol=1e-14)
    assert np.abs(O - C).max() < 1e-5
    with pytest.raises(ValueError, match="reflection"):
        att.orthonormalize(np.diag([1.0, 1.0, -1.0]))


def test_batched_quaternion_helpers_match_matrices():
    rng = np.random.default_rng(4)
    rv = rng.normal(size=(3, 50)) * 0.1
    q = att.quat_from_rotvec(rv)
    np.testing.assert_allclose(att.quat_to_dcm(q.T), att.rotvec_to_dcm(rv.T), atol=1e-15)
    p = att.quat_from_rotvec(rng.normal(size=(3, 50)))
    np.testing.assert_allclose(
        att.quat_to_dcm(att.quat_mul(p, q).T), att.quat_to_dcm(p.T) @ att.quat_to_dcm(q.T),
        atol=1e-14,
    )
    v = rng.normal(size=(3, 50))
    np.testing.assert_allclose(
        att.quat_rotate(p, v).T, np.einsum("nij,jn->ni", att.quat_to_dcm(p.T), v), atol=1e-14
    )
    # tiny angles use the series: exact to float precision
    tiny = att.quat_from_rotvec(np.array([[1e-9], [0.0], [0.0]]))
    np.testing.assert_allclose(tiny[:, 0], [5e-10, 0, 0, 1.0], rtol=1e-15, atol=0)


@pytest.mark.parametrize("n", [1, 7, 300, 5001])
def test_quat_cumprod_matches_sequential(n):
    rng = np.random.default_rng(n)
    q = att.quat_from_rotvec(rng.normal(size=(3, n)) * 0.01)
    out = att.quat_cumprod(q)
    seq = np.empty_like(q)
    seq[:, 0] = q[:, 0]
    for k in range(1, n):
        seq[:, k] = att.quat_mul(seq[:, k - 1], q[:, k])
    # rounding: a few ulp per product along the chain; 5000 products ~ 1e-12
    np.testing.assert_allclose(out, seq, atol=1e-12)


def test_conversions_refuse_what_is_not_a_rotation():
    C = _random_dcms(4)
    flipped = C.copy()
    flipped[2] = flipped[2] @ np.diag([1.0, 1.0, -1.0])  # one left-handed matrix in a stack
    for fn, name in ((att.dcm_to_euler, "C_nb"), (att.dcm_to_quat, "C"), (att.dcm_to_rotvec, "C")):
        fn(C)
        with pytest.raises(ValueError, match=rf"`{name}`.*reflection"):
            fn(flipped)
        # |C C^T - I| of (1 + e) C is about 2 e: 1e-6 is the tolerance
        fn(C * (1.0 + 4e-7))
        with pytest.raises(ValueError, match=rf"`{name}`.*orthonormalize"):
            fn(C * (1.0 + 6e-7))
