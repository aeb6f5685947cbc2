"""Long runs in bounded memory: chunked and streamed runs, decimated output, and the
coarse-grid gravitation of the batch strapdown against the fine evaluation."""

import numpy as np
import pytest

from insgnss import earth, ekf, runner, strapdown
from insgnss.imu import TACTICAL
from insgnss.sim.scenarios import car_drive


@pytest.fixture(scope="module")
def drive():
    return car_drive(30.0, TACTICAL, imu_rate_hz=100.0, rng=3)


def _chunks(sc, cuts):
    """The drive in chunks cut at the sample indices ``cuts``, each with the fixes of
    its span (the previous chunk's last time, its own last time]."""
    edges = [0, *cuts, len(sc.t)]
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        lo = sc.t[a - 1] if a else -np.inf
        meas = [m for m in sc.measurements if lo < m.t <= sc.t[b - 1]]
        out.append(runner.Chunk(sc.t[a:b], sc.dtheta_p[a:b], sc.dv_p[a:b], meas))
    return out


def _assert_same(a, b):
    """Two results of the same computation: the same records, equal to float precision
    (the same strapdown batches and covariance steps, in the same order)."""
    np.testing.assert_array_equal(a.t_epoch, b.t_epoch)
    np.testing.assert_array_equal(a.nav.t, b.nav.t)
    np.testing.assert_allclose(a.nav.r_e, b.nav.r_e, rtol=0, atol=1e-9)  # |r| ulp 1e-9 m
    np.testing.assert_allclose(a.nav.v_e, b.nav.v_e, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.nav.C_pe, b.nav.C_pe, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.sigma, b.sigma, rtol=1e-12, atol=0)
    np.testing.assert_allclose(a.sigma_ned, b.sigma_ned, rtol=1e-12, atol=0)
    np.testing.assert_allclose(a.accel_error, b.accel_error, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(a.solution_epoch.r_e, b.solution_epoch.r_e, rtol=0, atol=1e-9)
    assert a.innovations.keys() == b.innovations.keys()
    for kind in a.innovations:
        ia, ib = a.innovations[kind], b.innovations[kind]
        np.testing.assert_array_equal(ia.t, ib.t)
        np.testing.assert_allclose(ia.nu, ib.nu, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(ia.action, ib.action)
    assert a.withheld == b.withheld
    assert a.health.min_eigenvalue_P == pytest.approx(b.health.min_eigenvalue_P, rel=1e-9)
    if a.smoother is not None:
        for f in ("P_prior", "P_post", "Phi", "dx"):
            x, y = getattr(a.smoother, f), getattr(b.smoother, f)
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * np.abs(y).max())


@pytest.mark.parametrize("closed_loop", [True, pytest.param(False, marks=pytest.mark.slow)])
def test_chunked_run_equals_one_run(drive, closed_loop):
    """Chunks cut between record times (not on the 1 s grid) and across an outage give
    the records of one run over all the data."""
    sc = drive
    cfg = ekf.FilterConfig(TACTICAL, closed_loop=closed_loop)
    opts = {"outages": [(8.0, 17.5)], "store_smoother": True}
    one = ekf.ErrorStateEKF(sc.truth0, cfg).run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements,
                                                **opts)
    pieces = _chunks(sc, [1234, 1500, 2217, 2218])
    chunked = ekf.ErrorStateEKF(sc.truth0, cfg).run_chunks(iter(pieces), **opts)
    _assert_same(chunked, one)
    assert one.withheld > 0


def test_stream_pieces_concatenate_to_the_run(drive):
    sc = drive
    cfg = ekf.FilterConfig(TACTICAL)
    pieces = _chunks(sc, [1500, 2400])
    whole = ekf.ErrorStateEKF(sc.truth0, cfg).run_chunks(pieces, output_every=7)
    parts = list(ekf.ErrorStateEKF(sc.truth0, cfg).stream(pieces, output_every=7))
    assert len(parts) == 3
    # each piece holds the records up to its chunk's last event, in order
    assert all(p.t_epoch[-1] < q.t_epoch[0] for p, q in zip(parts[:-1], parts[1:], strict=True))
    assert parts[0].t_epoch[-1] <= sc.t[1499]
    _assert_same(runner.concatenate(parts), whole)


def test_output_interval_gives_the_solution_at_the_records(drive):
    """output_interval_s=2: the navigation output is the posterior solution at the
    records on multiples of 2 s (and the start); the records themselves are those of
    the run with the full output."""
    sc = drive
    cfg = ekf.FilterConfig(TACTICAL)
    full = ekf.ErrorStateEKF(sc.truth0, cfg).run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements)
    dec = ekf.ErrorStateEKF(sc.truth0, cfg).run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements,
                                                output_interval_s=2.0)
    t_rel = dec.nav.t - sc.truth0.t
    np.testing.assert_allclose(t_rel, 2.0 * np.arange(len(t_rel)), rtol=0, atol=1e-9)
    assert len(t_rel) == 16  # 0, 2, ..., 30 s
    k = np.searchsorted(full.t_epoch, dec.nav.t[1:])
    np.testing.assert_array_equal(full.t_epoch[k], dec.nav.t[1:])
    np.testing.assert_array_equal(dec.nav.r_e[1:], full.solution_epoch.r_e[k])
    np.testing.assert_array_equal(dec.sigma, full.sigma)
    with pytest.raises(ValueError, match="output_interval_s"):
        ekf.ErrorStateEKF(sc.truth0, cfg).run(sc.t, sc.dtheta_p, sc.dv_p,
                                              output_interval_s=-1.0)


def test_chunk_errors(drive):
    sc = drive
    kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL))
    pieces = _chunks(sc, [1000])
    with pytest.raises(ValueError, match="at least one chunk"):
        kf.run_chunks([])
    with pytest.raises(TypeError, match="Chunk"):
        kf.run_chunks([(sc.t, sc.dtheta_p)])
    late = [pieces[0], runner.Chunk(*pieces[1][:3], pieces[0].measurements[-1:])]
    with pytest.raises(ValueError, match="span holds it"):
        ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL)).run_chunks(late)
    back = [pieces[0], pieces[0]]
    with pytest.raises(ValueError, match=r"Expected `t\[0\]` > the filter time 10, got 0.01"):
        ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL)).run_chunks(back)
    with pytest.raises(TypeError, match="record_interval"):
        kf.run_chunks(pieces, record_every=1.0)


@pytest.fixture(scope="module")
def benchmark_drive():
    """The first 200 s of the strapdown benchmark's drive (car_drive, 200 Hz, rng 0)."""
    sc = car_drive(200.0, imu_rate_hz=200.0, rng=0)
    return sc.truth0, sc.t, sc.dtheta_p, sc.dv_p


@pytest.mark.slow
def test_coarse_gravitation_within_its_bound_of_the_fine_evaluation(benchmark_drive,
                                                                     monkeypatch):
    """Every block of the batch strapdown on the benchmark drive takes the coarse-grid
    path (coarse fixed point, one fine pass, a coarse Newton step), and the
    gravitation it integrates is within the fixed point's tolerance, 1e-12 m/s^2
    (times 1 + kappa: the residual of an error e is (I - Gamma L) e), of the fine
    evaluation of the normal field at the midpoints it integrates to."""
    s0, t, dth, dv = benchmark_drive
    blocks = []
    inner = strapdown._normal_block

    def spy(r0, v0, dv_i, dt, g_ref):
        out = inner(r0, v0, dv_i, dt, g_ref)
        blocks.append((r0.copy(), v0.copy(), dv_i.copy(), dt.copy(), out))
        return out

    monkeypatch.setattr(strapdown, "_normal_block", spy)
    out = strapdown.integrate(s0, t, dth, dv)
    assert len(blocks) == 10  # 200 s in blocks of 20 s, none falling back
    assert all(b[-1] is not None for b in blocks)
    worst = 0.0
    for r0, v0, dv_i, dt, (_, _, _, _, g) in blocks:
        m = len(dt)
        V, R = np.empty((3, m + 1)), np.empty((3, m + 1))
        w = g * dt + dv_i
        r_mid = strapdown._kinematics(r0, v0, w, 0.5 * dt, dt * dt / 8.0, V, R)
        fine = np.array(earth.gravitation_xyz(r_mid[0], r_mid[1], r_mid[2]))
        worst = max(worst, float(np.abs(g - fine).max()) * np.sqrt(3.0))
    kappa = 1.1 * earth.GM / np.linalg.norm(s0.r_e) ** 3 * 20.0**2
    assert worst <= strapdown._G_TOL * (1.0 + kappa)
    # and the batch equals stepping to float precision (as tests/test_strapdown.py)
    s = s0
    for k in range(400):
        s = strapdown.step(s, t[k], dth[k], dv[k], dth[k - 1] if k else None,
                           dv[k - 1] if k else None)
    assert np.abs(out[400].r_e - s.r_e).max() < 2e-9 * 400
    assert np.abs(out[400].v_e - s.v_e).max() < 1e-11 * 400
