"""The RTS smoother: exact on a linear problem, closed loop as open loop, useful in outages.

The oracle for exactness is a batch least-squares solution of the same linear
Gaussian problem (all states at once, normal equations): the fixed-interval
smoother is its recursive form, so the two agree to rounding. filterpy's
``rts_smoother`` is a second, independent implementation for the open-loop
case.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from filterpy.kalman import rts_smoother

from insgnss import ekf
from insgnss.imu import TACTICAL
from insgnss.sim.scenarios import car_drive
from insgnss.smoother import SmoothedResult, rts_backward, smooth, smooth_nav

# --- a linear toy problem --------------------------------------------------------------

N_STEPS = 40
DT = 0.5
# 1-D position/velocity/"bias" plus a slowly decorrelating "gravity" state: the last
# state is kept in x by the closed-loop toy (like dg_e in the ekf), the others are fed back
PHI = np.array([
    [1.0, DT, 0.5 * DT**2, 0.0],
    [0.0, 1.0, DT, DT],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, np.exp(-DT / 20.0)],
])
Q = np.diag([1e-4, 4e-4, 1e-6, 2e-3])
H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
R = np.diag([0.04, 0.01])
P0 = np.diag([1.0, 0.25, 0.01, 0.5])
KEPT = np.array([False, False, False, True])


def _simulate(rng):
    x = rng.multivariate_normal(np.zeros(4), P0)
    xs, ys = [], []
    for k in range(N_STEPS):
        if k:
            x = PHI @ x + rng.multivariate_normal(np.zeros(4), Q)
        xs.append(x)
        ys.append(H @ x + rng.multivariate_normal(np.zeros(2), R))
    return np.array(xs), np.array(ys)


def _toy_filter(ys, m0, closed_loop):
    """An error-state KF in the ekf's conventions, recording what the ekf records.

    The reference ``ref`` is the computed state; the error is ``e = ref - truth``;
    ``z = H ref - y``. Closed loop subtracts the estimate from the reference after
    each update and keeps only the KEPT part in ``x`` (as the ekf keeps ``dg_e``).
    Record 0 is the first measurement, with prior (m0, P0) and Phi = I.
    """
    ref = m0.copy()
    x = np.zeros(4)
    P = P0.copy()
    rec = {k: [] for k in ("P_prior", "P_post", "Phi", "x_prior", "x_post", "dx", "ref")}
    for k, y in enumerate(ys):
        F = np.eye(4) if k == 0 else PHI
        if k:
            ref = PHI @ ref
            x = PHI @ x
            P = PHI @ P @ PHI.T + Q
        rec["P_prior"].append(P.copy())
        rec["x_prior"].append(x.copy())
        rec["Phi"].append(F)
        z = H @ ref - y
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        dx = K @ (z - H @ x)
        x = x + dx
        IKH = np.eye(4) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        if closed_loop:
            ref = ref - np.where(KEPT, 0.0, x)
            x = np.where(KEPT, x, 0.0)
        rec["P_post"].append(P.copy())
        rec["x_post"].append(x.copy())
        rec["dx"].append(dx)
        rec["ref"].append(ref.copy())
    return {k: np.array(v) for k, v in rec.items()}


def _batch_least_squares(ys, m0):
    """All states at once: minimise the prior, process and measurement misfits.

    Returns the estimates (N, 4) and the marginal covariances (N, 4, 4).
    """
    n = 4
    dim = n * N_STEPS
    Ainfo = np.zeros((dim, dim))
    b = np.zeros(dim)
    Pi = np.linalg.inv(P0)
    Qi = np.linalg.inv(Q)
    Ri = np.linalg.inv(R)
    Ainfo[:n, :n] += Pi
    b[:n] += Pi @ m0
    for k in range(N_STEPS):
        s = slice(n * k, n * k + n)
        Ainfo[s, s] += H.T @ Ri @ H
        b[s] += H.T @ Ri @ ys[k]
        if k:
            p = slice(n * (k - 1), n * k)
            # (x_k - PHI x_{k-1})^T Qi (x_k - PHI x_{k-1})
            Ainfo[s, s] += Qi
            Ainfo[p, p] += PHI.T @ Qi @ PHI
            Ainfo[s, p] -= Qi @ PHI
            Ainfo[p, s] -= PHI.T @ Qi
    cov = np.linalg.inv(Ainfo)
    est = np.linalg.solve(Ainfo, b)
    return est.reshape(N_STEPS, n), np.array(
        [cov[n * k:n * k + n, n * k:n * k + n] for k in range(N_STEPS)]
    )


@pytest.fixture(scope="module")
def toy():
    rng = np.random.default_rng(7)
    xs, ys = _simulate(rng)
    m0 = np.array([0.5, -0.2, 0.05, 0.3])  # prior mean (not the truth)
    return xs, ys, m0, _batch_least_squares(ys, m0)


@pytest.mark.parametrize("closed_loop", [False, True])
def test_smoother_matches_batch_least_squares(toy, closed_loop):
    xs, ys, m0, (x_ls, P_ls) = toy
    rec = _toy_filter(ys, m0, closed_loop)
    s, P_s, n_pinv = rts_backward(rec["P_prior"], rec["P_post"], rec["Phi"], rec["dx"])
    assert n_pinv == 0
    # the smoothed estimate of the truth: reference minus the smoothed error
    x_s = rec["ref"] - (rec["x_post"] + s)
    # float precision: the information matrix has condition ~1e5, the states are O(1)
    scale = np.abs(x_ls).max()
    assert np.abs(x_s - x_ls).max() < 1e-11 * scale
    assert np.abs(P_s - P_ls).max() < 1e-11 * np.abs(P_ls).max()
    # and the smoother is worth having here: the batch solution beats the filter
    x_f = rec["ref"] - rec["x_post"]
    assert np.sqrt(np.mean((x_s - xs) ** 2)) < np.sqrt(np.mean((x_f - xs) ** 2))


def test_smoother_matches_filterpy_open_loop(toy):
    """filterpy's rts_smoother on the full-state filter (its Fs[k] maps k to k+1)."""
    _, ys, m0, _ = toy
    rec = _toy_filter(ys, m0, closed_loop=False)
    x_f = rec["ref"] - rec["x_post"]  # open loop: the full-state posterior means
    Fs = np.concatenate([rec["Phi"][1:], [np.eye(4)]])
    Qs = np.array([Q] * N_STEPS)
    x_fp, P_fp, _, _ = rts_smoother(x_f, rec["P_post"], Fs, Qs)
    s, P_s, _ = rts_backward(rec["P_prior"], rec["P_post"], rec["Phi"], rec["dx"])
    assert np.abs(rec["ref"] - (rec["x_post"] + s) - x_fp).max() < 1e-11
    assert np.abs(P_s - P_fp).max() < 1e-11


def test_rts_backward_validates_and_warns():
    with pytest.raises(ValueError, match="P_post"):
        rts_backward(np.ones((3, 2, 2)), np.ones((3, 3, 3)), np.ones((3, 2, 2)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="dx"):
        rts_backward(np.tile(np.eye(2), (3, 1, 1)), np.tile(np.eye(2), (3, 1, 1)),
                     np.tile(np.eye(2), (3, 1, 1)), np.ones((2, 2)))
    singular = np.tile(np.diag([1.0, 0.0]), (3, 1, 1))
    singular[:, 1, 1] = -1e-30  # not positive definite
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        _, _, n_pinv = rts_backward(singular, singular, np.tile(np.eye(2), (3, 1, 1)),
                                    np.zeros((3, 2)))
    assert n_pinv == 2 and any("pseudo-inverse" in str(x.message) for x in w)


# --- the smoother on the navigation filter ------------------------------------------------

OUTAGE = (300.0, 360.0)


@pytest.fixture(scope="module")
def drive():
    sc = car_drive(540.0, TACTICAL, rng=3, outages=[OUTAGE])
    kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL))
    res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, record_interval_s=1.0,
                 store_smoother=True)
    return sc, res, smooth(res)


@pytest.mark.slow
def test_smoother_reduces_outage_error(drive):
    sc, res, sm = drive
    assert isinstance(sm, SmoothedResult) and sm.n_pinv == 0
    truth = sc.truth(res.t_epoch)
    inside = (res.t_epoch > OUTAGE[0]) & (res.t_epoch < OUTAGE[1])
    e_f = np.linalg.norm(res.solution_epoch.r_e - truth.r_e, axis=1)[inside]
    e_s = np.linalg.norm(sm.solution.r_e - truth.r_e, axis=1)[inside]
    # a 60 s outage with a tactical IMU: the forward solution drifts by metres; the
    # smoother ties both ends of the gap and leaves a fraction of that
    assert e_f.max() > 1.0
    assert e_s.max() < 0.25 * e_f.max()
    assert np.sqrt(np.mean(e_s**2)) < 0.25 * np.sqrt(np.mean(e_f**2))
    # smoothed sigmas never exceed the filtered ones (P_s = P_post - PSD term)
    assert np.all(sm.sigma <= res.sigma * (1.0 + 1e-9) + 1e-15)
    # and they describe the smoothed errors: position NEES per epoch, mean near 3
    d = sm.solution.r_e - truth.r_e
    pos = sm.layout["dx_e"]
    nees = np.einsum("ki,kij,kj->k", d, np.linalg.inv(sm.P[:, pos, pos]), d)
    assert 1.5 < nees.mean() < 4.5


@pytest.mark.slow
def test_smoothed_nav_at_imu_rate(drive):
    sc, res, sm = drive
    nav = smooth_nav(res, sm)
    truth = sc.truth(nav.t)
    inside = (nav.t > OUTAGE[0]) & (nav.t < OUTAGE[1])
    e_f = np.linalg.norm(res.nav.r_e - truth.r_e, axis=1)[inside]
    e_s = np.linalg.norm(nav.r_e - truth.r_e, axis=1)[inside]
    assert e_s.max() < 0.25 * e_f.max()
    # at the record times it is the record-time smoothed solution
    k = np.searchsorted(nav.t, sm.t[10:20])
    assert np.abs(nav.r_e[k] - sm.solution.r_e[10:20]).max() < 1e-9


def test_closed_loop_smoother_equals_open_loop():
    """Both formulations on the same data. With a small initial uncertainty (0.1 deg
    yaw) the two filters linearise about states a fraction of a milliradian apart,
    so their smoothed solutions must agree to a small part of the smoothed sigma;
    the exact agreement of the formulations is the linear toy's test above."""
    sc = car_drive(60.0, TACTICAL, rng=5)
    ini = ekf.InitialSigmas(position_m=0.5, velocity_mps=0.05, tilt_rad=np.radians(0.02),
                            yaw_rad=np.radians(0.1))
    sm, nav = [], []
    for closed in (True, False):
        kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL, closed_loop=closed,
                                                           initial=ini))
        res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, store_smoother=True)
        sm.append(smooth(res))
        nav.append(smooth_nav(res, sm[-1]))
    sigma_r = sm[0].block_sigma("dx_e")
    assert np.all(np.abs(sm[0].solution.r_e - sm[1].solution.r_e) < 0.05 * sigma_r)
    # at IMU rate too (the interpolation differs between the modes: closed loop adds
    # the prior error estimate, open loop's output already holds it)
    assert np.abs(nav[0].r_e - nav[1].r_e).max() < 0.05 * sigma_r.min()
    # velocity: the forward filters themselves differ by up to 0.1 sigma here (the
    # f x psi linearisation in the braking at 50 s); the smoothers by up to 0.25
    sigma_v = sm[0].block_sigma("dv_e")
    assert np.all(np.abs(sm[0].solution.v_e - sm[1].solution.v_e) < 0.3 * sigma_v)


def test_smooth_needs_stored_records():
    sc = car_drive(5.0, TACTICAL, rng=0)
    kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL))
    res = kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements)
    with pytest.raises(ValueError, match="store_smoother"):
        smooth(res)
    with pytest.raises(TypeError):
        smooth("not a result")
