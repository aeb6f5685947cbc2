"""Monte Carlo and batch workflows: the same numbers on every executor, failures
reported with their seeds, the summary statistics against their definitions, the
sign conventions of the scores, logs through the front door."""

from __future__ import annotations

import dataclasses
import pickle
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from functools import lru_cache, partial

import numpy as np
import pytest
from scipy.stats import chi2, norm

from insgnss import earth
from insgnss.ekf import FilterConfig
from insgnss.errors import NAV15
from insgnss.imu import TACTICAL
from insgnss.io.imu_csv import write_imu_csv
from insgnss.io.solution import GnssSolution
from insgnss.io.solution_csv import write_solution_csv
from insgnss.measurements import inject_error
from insgnss.mounting import Mounting
from insgnss.sim.scenarios import car_drive, drive_segments
from insgnss.sim.trajectory import Trajectory
from insgnss.strapdown import NavSeries
from insgnss.workflows import batch, montecarlo
from insgnss.workflows.montecarlo import (
    Case,
    MonteCarloResult,
    NisRecord,
    RunRecord,
    Scores,
)

DRIVE_S = 12.0  # 10 s at rest, then moving off: a few seconds of simulated data
OUTAGE = (6.0, 9.0)


@lru_cache(maxsize=1)
def _trajectory() -> Trajectory:
    return Trajectory.from_segments(np.radians(48.78), np.radians(9.18), 300.0, 0.0,
                                    np.radians(30.0), drive_segments(DRIVE_S), vehicle="car")


def short_case(rng: np.random.Generator, duration_s: float = DRIVE_S) -> Case:
    """A short tactical-grade drive with a GNSS outage (module level: it pickles)."""
    sc = car_drive(duration_s, TACTICAL, imu_rate_hz=50.0, outages=[OUTAGE], rng=rng,
                   trajectory=_trajectory())
    return Case(sc, FilterConfig(TACTICAL))


def failing_case(rng: np.random.Generator, bad: int) -> Case:
    """The short case, but the run seeded ``bad`` raises inside make_case."""
    if rng.bit_generator.seed_seq.entropy == bad:
        raise ValueError(f"simulated failure of the run seeded {bad}")
    return short_case(rng)


def _unpicklable(x):
    return lambda: x


def _assert_same_records(a: MonteCarloResult, b: MonteCarloResult) -> None:
    """Every per-run figure equal to the bit (timings aside)."""
    assert len(a.runs) == len(b.runs) and not a.failures and not b.failures
    for ra, rb in zip(a.runs, b.runs, strict=True):
        assert ra.index == rb.index and ra.blocks == rb.blocks and ra.t0 == rb.t0
        assert ra.seed.entropy == rb.seed.entropy and ra.seed.spawn_key == rb.seed.spawn_key
        assert np.array_equal(ra.t, rb.t)
        for sol in ("filter", "smoother"):
            sa, sb = ra.scores(sol), rb.scores(sol)
            for name in ("err", "sigma", "err_ned", "sigma_ned"):
                assert np.array_equal(getattr(sa, name), getattr(sb, name)), (sol, name)
            assert sa.nees.keys() == sb.nees.keys()
            for k in sa.nees:
                assert np.array_equal(sa.nees[k], sb.nees[k]), (sol, k)
        assert ra.nis.keys() == rb.nis.keys()
        for k in ra.nis:
            assert np.array_equal(ra.nis[k].t, rb.nis[k].t)
            assert np.array_equal(ra.nis[k].nis, rb.nis[k].nis)
            assert np.array_equal(ra.nis[k].accepted, rb.nis[k].accepted)


@pytest.fixture(scope="module")
def serial():
    return montecarlo.run(short_case, 4, seed=2026, progress=False, smoother=True)


# --- fast: seeds, records, conventions, statistics, bad input ------------------------


def test_runs_use_spawned_streams_and_small_records(serial):
    """Run i draws from SeedSequence(seed).spawn(n)[i] (the study's seed and the run's
    index only); a record holds the record grid (1 s over 12 s) and the NIS of every
    fix, not the 50 Hz data; one_run with a run's seed repeats it."""
    kids = np.random.SeedSequence(2026).spawn(4)
    assert [r.index for r in serial.runs] == [0, 1, 2, 3]
    for r, k in zip(serial.runs, kids, strict=True):
        assert r.seed.entropy == 2026 and r.seed.spawn_key == k.spawn_key
    assert serial.t.tolist() == [float(k) for k in range(1, 13)]
    assert serial.layout == NAV15 and serial.labels == NAV15.labels
    # the outage's fixes are withheld by the simulator: 12 - 4 epochs of each kind
    assert serial.runs[0].nis["gnss_pos"].t.size == 8 and serial.runs[0].nis["gnss_pos"].dim == 3
    # a run is a few kB, whatever the IMU rate (600 samples of 6 floats here: 29 kB)
    assert len(pickle.dumps(serial.runs[0])) < 20_000
    again = montecarlo.one_run(short_case, serial.runs[2].seed, index=2, smoother=True)
    assert np.array_equal(again.filter.err, serial.runs[2].filter.err)
    assert np.array_equal(again.smoother.sigma, serial.runs[2].smoother.sigma)
    # different runs differ: independent streams
    assert not np.array_equal(serial.runs[0].filter.err, serial.runs[1].filter.err)


def test_integer_seeds_per_run_are_the_serial_loop_seeding():
    """seed=[s0, s1] gives run i the generator default_rng(s_i): what a serial loop
    `for s in seeds: default_rng(s)` used, so older studies reproduce."""
    res = montecarlo.run(short_case, 2, seed=[5, 9], progress=False)
    one = montecarlo.one_run(short_case, 9)
    assert np.array_equal(res.runs[1].filter.err, one.filter.err)
    assert np.random.default_rng(np.random.SeedSequence(9)).random() == \
        np.random.default_rng(9).random()


def test_scores_follow_the_error_state_conventions():
    """The scores are computed minus true for navigation (the psi angle of
    inject_error) and true minus estimated for the sensors: against a truth with a
    known error injected, the scores move by exactly that error (position and
    velocity to float precision, attitude to first order: the difference is within
    |psi x a| / 2, the second-order term of composing the two small rotations, with
    a margin for the third order)."""
    dx = NAV15.pack(dx_e=[3.0, -2.0, 1.0], dv_e=[0.2, 0.1, -0.3], psi_e=[1e-2, -2e-2, 3e-2])
    bias_a, bias_g = np.array([1e-3, -2e-3, 3e-3]), np.array([1e-5, 2e-5, -3e-5])

    @dataclasses.dataclass
    class Shifted:
        inner: object

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def truth(self, t):
            tr = self.inner.truth(t)
            moved = [inject_error(tr[k], dx, NAV15) for k in range(len(t))]
            return NavSeries(tr.t, np.array([m.r_e for m in moved]),
                             np.array([m.v_e for m in moved]), np.array([m.C_pe for m in moved]))

        @property
        def errors(self):
            e = self.inner.errors
            return dataclasses.replace(e, accel_bias=e.accel_bias + bias_a,
                                       gyro_bias=e.gyro_bias + bias_g)

    def shifted(rng):
        case = short_case(rng)
        return dataclasses.replace(case, scenario=Shifted(case.scenario))

    base = montecarlo.one_run(short_case, 11).filter
    moved = montecarlo.one_run(shifted, 11).filter
    d = base.err - moved.err
    lay = NAV15
    np.testing.assert_allclose(d[:, lay["dx_e"]], np.tile(dx[lay["dx_e"]], (12, 1)), atol=1e-8)
    np.testing.assert_allclose(d[:, lay["dv_e"]], np.tile(dx[lay["dv_e"]], (12, 1)), atol=1e-12)
    second = 0.6 * np.abs(base.err[:, lay["psi_e"]]).max() * np.linalg.norm(dx[lay["psi_e"]])
    assert second < 0.2 * np.abs(dx[lay["psi_e"]]).min()  # the test can tell a sign
    np.testing.assert_allclose(d[:, lay["psi_e"]], np.tile(dx[lay["psi_e"]], (12, 1)),
                               rtol=0.0, atol=second)
    np.testing.assert_allclose(-d[:, lay["da_p"]], np.tile(bias_a, (12, 1)), atol=1e-15)
    np.testing.assert_allclose(-d[:, lay["dw_p"]], np.tile(bias_g, (12, 1)), atol=1e-17)
    # NED views: the same errors rotated into the true local frame
    tr = short_case(np.random.default_rng(11)).scenario.truth(np.arange(1.0, 13.0))
    en = np.einsum("nji,nj->ni", tr.C_ne, base.err[:, lay["dx_e"]])
    np.testing.assert_allclose(base.err_ned[:, :3], en, atol=1e-12)


def _synthetic(c: float, n_runs: int = 4, m: int = 7) -> MonteCarloResult:
    """Runs whose every error is c sigma (NEES of a 3-block: 3 c^2)."""
    t = np.arange(1.0, m + 1.0) * 10.0
    sigma = np.tile(np.linspace(0.5, 2.0, 15), (m, 1))
    err = c * sigma
    nees = {b: np.full(m, 3 * c**2) for b in NAV15.names} | {"all": np.full(m, 15 * c**2)}
    s = Scores(err, sigma, err[:, :9], sigma[:, :9], nees)
    nis = {"gnss_pos": NisRecord(t, np.full(m, 3.0 * c**2), np.ones(m, bool), 3)}
    runs = tuple(RunRecord(i, np.random.SeedSequence(i), 0.0, t, NAV15.blocks, s, None, nis)
                 for i in range(n_runs))
    return MonteCarloResult(runs, (), n_runs, 0.0, "serial")


def test_consistency_statistics_are_their_definitions():
    """ANEES is the mean NEES over runs x check times, its interval
    chi2.ppf(0.025 / 0.975, d N) / N; RMS(err/sigma) per state; the check times are
    the multiples of check_every_s."""
    res = _synthetic(1.0)
    c = res.consistency(check_every_s=20.0)
    assert c.check_times.tolist() == [20.0, 40.0, 60.0]
    N = 4 * 3
    assert c.anees["dx_e"] == 3.0 and c.anees["all"] == 15.0
    # (1 - 0.95) / 2 is 0.025 to 2e-17: the interval to 1e-12
    assert c.interval["dv_e"] == pytest.approx(
        (chi2.ppf(0.025, 3 * N) / N, chi2.ppf(0.975, 3 * N) / N), rel=1e-12)
    assert c.interval["all"] == pytest.approx(
        (chi2.ppf(0.025, 15 * N) / N, chi2.ppf(0.975, 15 * N) / N), rel=1e-12)
    np.testing.assert_allclose(c.rms_ratio, 1.0, rtol=1e-15)
    assert c.consistent and "consistent" in str(c)
    # errors of 1.5 sigma: ANEES 6.75, outside; RMS 1.5 beyond 1.3
    bad = _synthetic(1.5).consistency(check_every_s=20.0)
    assert bad.anees["psi_e"] == pytest.approx(6.75) and not bad.inside("psi_e")
    assert not bad.consistent and "NOT consistent" in str(bad)
    summ = res.nis_summary()["gnss_pos"]
    assert summ[0] == 3.0 and summ[3] == 28
    assert summ[1:3] == pytest.approx((chi2.ppf(0.025, 3 * 28) / 28,
                                       chi2.ppf(0.975, 3 * 28) / 28), rel=1e-12)


def test_envelope_counts_runs_inside_k_sigma():
    """Axis errors of 0.5, 1.5, 2.5 sigma: inside 1 sigma only the first axis, inside 2
    the first two, inside 3 all; a run is inside throughout only at 3 sigma; the
    Gaussian reference is 2 Phi(k) - 1."""
    res = _synthetic(1.0)
    for r in res.runs:
        r.filter.err_ned[:, :3] = np.array([0.5, -1.5, 2.5]) * r.filter.sigma_ned[:, :3]
    env = res.envelope((20.0, 50.0), "dx_e")
    assert env.frame == "ned" and env.t.tolist() == [20.0, 30.0, 40.0, 50.0]
    np.testing.assert_array_equal(env.samples, [[1, 0, 0], [1, 1, 0], [1, 1, 1]])
    np.testing.assert_array_equal(env.runs, [0, 0, 1])
    assert env.fraction.shape == (3, 4, 3)
    np.testing.assert_allclose(env.expected, [2 * norm.cdf(k) - 1 for k in (1, 2, 3)])
    assert "3 sigma" in str(env)
    assert res.envelope((20.0, 50.0), "da_p").frame == "p"


def test_bad_input_is_named():
    with pytest.raises(TypeError, match="`make_case`"):
        montecarlo.run("case", 2, seed=0)
    with pytest.raises(ValueError, match="`n_runs`"):
        montecarlo.run(short_case, 0, seed=0)
    with pytest.raises(ValueError, match="`n_runs`"):
        montecarlo.run(short_case, True, seed=0)
    with pytest.raises(TypeError, match="`seed`"):
        montecarlo.run(short_case, 2, seed=-1)
    with pytest.raises(TypeError, match="`seed`"):
        montecarlo.run(short_case, 2, seed="1")
    with pytest.raises(ValueError, match=r"one seed per run in `seed` \(3\), got 2"):
        montecarlo.run(short_case, 3, seed=[1, 2])
    with pytest.raises(TypeError, match="`executor`"):
        montecarlo.run(short_case, 2, seed=0, executor=object())
    with pytest.raises(ValueError, match="`record_every_s`"):
        montecarlo.run(short_case, 2, seed=0, record_every_s=-1.0)
    with pytest.raises(TypeError, match="`progress`"):
        montecarlo.run(short_case, 2, seed=0, progress="yes")
    with ProcessPoolExecutor(1) as pool:  # no worker starts: refused before any task
        with pytest.raises(TypeError, match="`make_case` to be picklable"):
            montecarlo.run(lambda rng: None, 2, seed=0, executor=pool)
    with pytest.raises(TypeError, match="`scenario` with t, dtheta_p"):
        Case(object(), FilterConfig(TACTICAL))
    with pytest.raises(ValueError, match="`run_options` without 'store_smoother'"):
        Case(car_drive(1.0, rng=0), FilterConfig(TACTICAL), run_options={"store_smoother": 0})
    res = _synthetic(1.0)
    with pytest.raises(ValueError, match="`check_every_s`"):
        res.consistency(check_every_s=0.0)
    with pytest.raises(ValueError, match="multiples of check_every_s = 13"):
        res.consistency(check_every_s=13.0)
    with pytest.raises(ValueError, match="`solution`"):
        res.consistency(solution="smoothed")
    with pytest.raises(ValueError, match="smoother=True"):
        res.consistency(solution="smoother")
    with pytest.raises(ValueError, match="`window`"):
        res.envelope((1000.0, 2000.0))
    with pytest.raises(ValueError, match="`frame`"):
        res.envelope((20.0, 30.0), "dw_p", frame="ned")
    with pytest.raises(ValueError, match="measurement kind"):
        res.nis("gnss_vel")


def test_a_failing_run_is_reported_and_the_others_complete():
    """make_case raising for one seed: that run is in failures with its seed, the
    error and the traceback through make_case; the other runs are the runs they
    would have been."""
    res = montecarlo.run(partial(failing_case, bad=1), 3, seed=[0, 1, 2], progress=False)
    assert [r.index for r in res.runs] == [0, 2]
    (f,) = res.failures
    assert f.index == 1 and f.seed.entropy == 1
    assert f.error == "ValueError: simulated failure of the run seeded 1"
    assert "failing_case" in f.traceback and "raise ValueError" in f.traceback
    assert "run 1 (seed entropy 1" in str(f) and "run 1 failed" in res.table(4.0)
    ok = montecarlo.one_run(short_case, 2)
    assert np.array_equal(res.runs[1].filter.err, ok.filter.err)
    with pytest.raises(ValueError, match="simulated failure"):
        montecarlo.one_run(partial(failing_case, bad=1), f.seed)


def test_map_tasks_and_process_many_keep_order_and_failures():
    """Outcomes in task order whatever order threads finish in; an exception is kept
    as text with its traceback; process_many refuses a bare path."""
    with ThreadPoolExecutor(2) as pool:
        out = batch.map_tasks(abs, [-1, 2, "x", -4], executor=pool)
        many = batch.process_many([3, -1, None], abs, executor=pool, progress=False)
    assert [o.value for o in out] == [1, 2, None, 4] and [o.index for o in out] == [0, 1, 2, 3]
    assert out[2].error.startswith("TypeError: bad operand type") and out[2].traceback
    assert out[0].wall_s >= 0.0 and out[0].cpu_s >= 0.0
    assert many.summaries == [3, 1] and [f.index for f in many.failures] == [2]
    assert many.failures[0].item is None and "FAILED TypeError" in str(many)
    done = []
    batch.map_tasks(abs, [1, 2, 3], progress=lambda k, n: done.append((k, n)))
    assert done == [(1, 3), (2, 3), (3, 3)]
    with pytest.raises(TypeError, match="`paths` to be a list"):
        batch.process_many("imu.csv", abs)
    with pytest.raises(ValueError, match="at least one item"):
        batch.process_many([], abs)
    with pytest.raises(TypeError, match="`pipeline`"):
        batch.process_many([1], None)
    with pytest.raises(TypeError, match="`spec`"):
        batch.FrontDoor("tactical")
    with pytest.raises(ValueError, match="`gnss_format`"):
        batch.FrontDoor(TACTICAL, gnss_format="rinex")


# --- slow: real executors, the front door on files -----------------------------------


@pytest.mark.slow
def test_same_numbers_serial_threads_processes_and_dask(serial):
    """The same study, bit for bit: serially, on two threads, on a two-process pool,
    and on a real dask cluster (LocalCluster, two worker processes, one thread each)."""
    import distributed
    with ThreadPoolExecutor(2) as pool:
        threads = montecarlo.run(short_case, 4, seed=2026, executor=pool, progress=False,
                                 smoother=True)
    with ProcessPoolExecutor(2) as pool:
        procs = montecarlo.run(short_case, 4, seed=2026, executor=pool, progress=False,
                               smoother=True)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        with pytest.raises(TypeError, match=r"pass its .get_executor\(\)"):
            montecarlo.run(short_case, 2, seed=0, executor=client)
        dask = montecarlo.run(short_case, 4, seed=2026, executor=client.get_executor(),
                              progress=False, smoother=True)
        # and a failing run inside a dask worker comes back with its traceback
        bad = montecarlo.run(partial(failing_case, bad=1), 3, seed=[0, 1, 2],
                             executor=client.get_executor(), progress=False)
    assert dask.executor == "ClientExecutor" and procs.executor == "ProcessPoolExecutor"
    for other in (threads, procs, dask):
        _assert_same_records(serial, other)
    assert [r.index for r in bad.runs] == [0, 2] and bad.failures[0].seed.entropy == 1
    assert "failing_case" in bad.failures[0].traceback


@pytest.mark.slow
def test_an_executor_failure_is_reported_too():
    """A task whose value cannot travel back (pickling fails in the worker's reply)
    is an outcome with the executor's error; the other tasks complete."""
    with ProcessPoolExecutor(2) as pool:
        out = batch.map_tasks(_unpicklable, [1, 2], executor=pool)
        ok = batch.map_tasks(abs, [-1, -2], executor=pool)
    assert all(not o.ok for o in out)
    assert all("pickle" in o.error.lower() for o in out) and out[0].traceback
    assert [o.value for o in ok] == [1, 2]


def _solution(sc) -> GnssSolution:
    g = sc.gnss
    geo = earth.ecef_to_geodetic(g.r_e)
    C = earth.C_ne(geo.lat, geo.lon)
    Ct = np.swapaxes(C, 1, 2)
    return GnssSolution.from_geodetic(
        g.t, geo.lat, geo.lon, geo.h, np.ones(len(g.t), int), Ct @ g.cov_r_e @ C,
        v_n=np.einsum("nji,nj->ni", C, g.v_e), cov_v_n=Ct @ g.cov_v_e @ C, source="simulation")


@pytest.mark.slow
def test_process_many_runs_the_front_door_on_files(tmp_path):
    """Two simulated logs written as files (IMU CSV increments, GNSS solution CSV) and
    a broken one: the two are summarised (every fix used, position sigma at the end
    below the 0.5 m of a fix: the filter combines them), the broken one is reported
    with the reader's error, and the order is kept."""
    items = []
    for k in range(2):
        sc = car_drive(40.0, TACTICAL, rng=k)
        imu_p, gnss_p = tmp_path / f"imu{k}.csv", tmp_path / f"gnss{k}.csv"
        write_imu_csv(imu_p, sc.t, dv_s=sc.dv_p, dtheta_s=sc.dtheta_p)
        write_solution_csv(gnss_p, _solution(sc))
        items.append((imu_p, gnss_p))
    broken = tmp_path / "broken.csv"
    broken.write_text("t_s,nonsense\n1,2\n")
    items.insert(1, (items[0][0], broken))
    door = batch.FrontDoor(TACTICAL, {"mounting": Mounting(
        np.eye(3), lever_arm_antenna_p=sc.gnss.lever_arm_p)})
    out = batch.process_many(items, door, progress=False)
    assert [o.ok for o in out.outcomes] == [True, False, True]
    assert "broken.csv" in out.failures[0].error and out.failures[0].traceback
    for s in out.summaries:
        assert s.n_measurements["gnss_pos"] == 40 and s.n_rejected["gnss_pos"] == 0
        assert np.all(s.final_sigma_ned[:2] < 0.5)
        assert "initial state:" in s.text


def test_plots_draw_into_the_given_axes_and_return_their_artists():
    """The sigma band is +-k times the runs' mean sigma, the spread +-k times the RMS
    over the runs; the ANEES over time against chi2(d n) / n; each block's ANEES / d
    against its interval / d."""
    from matplotlib.figure import Figure

    from insgnss.analysis.mc_plots import plot_anees, plot_anees_time, plot_error_spread

    res = _synthetic(1.0)
    ax = Figure().add_subplot()
    art = plot_error_spread(res, "dv_e", 2, k=2.0, ax=ax)
    assert art["ax"] is ax and len(art["runs"]) == 4
    sig = res.stacked("sigma_ned")[:, :, 5]
    np.testing.assert_allclose(art["sigma"][0].get_ydata(), 2.0 * sig.mean(axis=0))
    np.testing.assert_allclose(art["spread"][1].get_ydata(), -2.0 * sig.mean(axis=0))
    assert "dv_e down" in ax.get_ylabel()
    art = plot_anees_time(res, "psi_e")
    assert art["ax"].figure is not ax.figure
    np.testing.assert_allclose(art["anees"].get_ydata(), 3.0)
    np.testing.assert_allclose(art["interval"][1].get_ydata(), chi2.ppf(0.975, 12) / 4)
    c = res.consistency(check_every_s=20.0)
    art = plot_anees(c, ax=ax)
    assert len(art["points"]) == 6
    assert art["points"][-1].get_ydata()[0] == pytest.approx(1.0)  # "all": 15 / 15
    with pytest.raises(ValueError, match="`component`"):
        plot_error_spread(res, "dx_e", 3)
