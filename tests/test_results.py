"""Results for people: FilterResult / NavSeries to pandas, slicing, repr, summary."""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from insgnss import ekf
from insgnss.imu import TACTICAL
from insgnss.results import FilterResult, nav_between, nav_frame, nav_select
from insgnss.sim import scenarios

OUTAGE = (20.0, 26.0)


@pytest.fixture(scope="module")
def run():
    sc = scenarios.car_drive(40.0, TACTICAL, outages=[OUTAGE], rng=3)
    kf = ekf.ErrorStateEKF(sc.truth0, ekf.FilterConfig(TACTICAL))
    return sc, kf.run(sc.t, sc.dtheta_p, sc.dv_p, sc.measurements, outages=[OUTAGE])


@pytest.fixture(scope="module")
def result(run) -> FilterResult:
    return run[1]


def _read(df, tmp_path, name):
    path = tmp_path / f"{name}.csv"
    df.to_csv(path)
    # float repr is the shortest string that reads back to the same double; pandas >= 3
    # parses it exactly by default, pandas 2 needs the round-trip parser asked for
    kw = {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}
    return pd.read_csv(path, index_col="t_s", **kw)


def test_nav_frame_csv_round_trip_equals_the_arrays(result, tmp_path):
    nav = result.nav
    back = _read(result.to_frame(ecef=True), tmp_path, "nav")
    g = nav.geodetic
    # exact: the CSV holds each double's round-trip repr
    np.testing.assert_array_equal(back.index.to_numpy(), nav.t)
    np.testing.assert_array_equal(back["lat_deg"], np.degrees(g.lat))
    np.testing.assert_array_equal(back["lon_deg"], np.degrees(g.lon))
    np.testing.assert_array_equal(back["h_m"], g.h)
    np.testing.assert_array_equal(back[["vn_mps", "ve_mps", "vd_mps"]], nav.v_n)
    np.testing.assert_array_equal(back[["roll_deg", "pitch_deg", "yaw_deg"]],
                                  np.degrees(nav.euler))
    np.testing.assert_array_equal(back[["x_e_m", "y_e_m", "z_e_m"]], nav.r_e)
    np.testing.assert_array_equal(back[["vx_e_mps", "vy_e_mps", "vz_e_mps"]], nav.v_e)
    # and back to the library's units: radians to a few ulps of the angle
    np.testing.assert_allclose(np.radians(back["lat_deg"]), g.lat, rtol=4e-16, atol=0)


def test_records_and_innovation_frames_round_trip(result, tmp_path):
    rec = _read(result.to_frame("records"), tmp_path, "records")
    np.testing.assert_array_equal(rec.index.to_numpy(), result.t_epoch)
    np.testing.assert_array_equal(rec[["sd_n_m", "sd_e_m", "sd_d_m"]], result.sigma_ned[:, :3])
    np.testing.assert_array_equal(rec[["sd_psi_n_deg", "sd_psi_e_deg", "sd_psi_d_deg"]],
                                  np.degrees(result.sigma_ned[:, 6:]))
    np.testing.assert_array_equal(
        rec[["accel_err_x_mps2", "accel_err_y_mps2", "accel_err_z_mps2"]], result.accel_error)
    np.testing.assert_array_equal(
        rec[["sd_gyro_err_x_radps", "sd_gyro_err_y_radps", "sd_gyro_err_z_radps"]],
        result.gyro_error_sigma)
    inn = result.innovations["gnss_pos"]
    back = _read(result.to_frame("gnss_pos"), tmp_path, "gnss_pos")
    np.testing.assert_array_equal(back.index.to_numpy(), inn.t)
    np.testing.assert_array_equal(back[["nu0_m", "nu1_m", "nu2_m"]], inn.nu)
    np.testing.assert_array_equal(back["nis"], inn.nis)
    np.testing.assert_array_equal(back["sd1_m"], np.sqrt(inn.S[:, 1, 1]))
    np.testing.assert_array_equal(back["accepted"].to_numpy(), inn.accepted)


def test_slicing_by_time_gives_the_rows_of_a_mask(result):
    a, b = 12.5, 30.0
    part = result.between(a, b)
    m = (result.nav.t >= a) & (result.nav.t <= b)
    np.testing.assert_array_equal(part.nav.t, result.nav.t[m])
    np.testing.assert_array_equal(part.nav.r_e, result.nav.r_e[m])
    np.testing.assert_array_equal(part.nav.C_pe, result.nav.C_pe[m])
    me = (result.t_epoch >= a) & (result.t_epoch <= b)
    np.testing.assert_array_equal(part.t_epoch, result.t_epoch[me])
    np.testing.assert_array_equal(part.sigma, result.sigma[me])
    np.testing.assert_array_equal(part.solution_epoch.v_e, result.solution_epoch.v_e[me])
    for kind, rec in result.innovations.items():
        mk = (rec.t >= a) & (rec.t <= b)
        np.testing.assert_array_equal(part.innovations[kind].nu, rec.nu[mk])
    assert part.outages == [OUTAGE]  # inside the window, kept whole
    assert result.between(22.0, 30.0).outages == [(22.0, OUTAGE[1])]  # clipped
    # the frame of the slice is the frame sliced with pandas' loc (both ends included)
    pd.testing.assert_frame_equal(part.to_frame(), result.to_frame().loc[a:b])
    # the functions on a bare NavSeries
    np.testing.assert_array_equal(nav_between(result.nav, a, b).t, result.nav.t[m])
    np.testing.assert_array_equal(nav_select(result.nav, m).v_e, result.nav.v_e[m])
    pd.testing.assert_frame_equal(nav_frame(nav_select(result.nav, m)),
                                  nav_frame(result.nav)[m])


def test_slicing_by_index(result):
    part = result[5:15]
    np.testing.assert_array_equal(part.t_epoch, result.t_epoch[5:15])
    np.testing.assert_array_equal(part.x, result.x[5:15])
    t0, t1 = result.t_epoch[5], result.t_epoch[14]
    np.testing.assert_array_equal(part.nav.t, result.nav.t[(result.nav.t >= t0)
                                                           & (result.nav.t <= t1)])
    np.testing.assert_array_equal(nav_select(result.nav, slice(10, 20)).t, result.nav.t[10:20])
    idx = np.array([0, 7, 3])
    np.testing.assert_array_equal(result[idx].t_epoch, result.t_epoch[idx])


def test_nav_series_slices_by_index_and_time_and_goes_to_pandas(result):
    """result.nav[10:20] (which raised a TypeError before) is the series of those rows;
    one int is still one NavState; between() and to_frame() are the module functions'."""
    nav = result.nav
    part = nav[10:20]
    np.testing.assert_array_equal(part.t, nav.t[10:20])
    np.testing.assert_array_equal(part.C_pe, nav.C_pe[10:20])
    assert type(nav[3]).__name__ == "NavState" and nav[3].t == nav.t[3]
    m = nav.t > nav.t[-1] - 5.0
    np.testing.assert_array_equal(nav[m].r_e, nav.r_e[m])
    a, b = nav.t[100], nav.t[200]
    np.testing.assert_array_equal(nav.between(a, b).t, nav_between(nav, a, b).t)
    assert nav.between(a, b).t.size == 101
    pd.testing.assert_frame_equal(nav[10:20].to_frame(), nav_frame(nav)[10:20])
    with pytest.raises(TypeError, match="one sample is `nav\\[k\\]`|index array"):
        nav[1.5]


def test_slicing_refuses_bad_input(result):
    with pytest.raises(ValueError, match=r"`t0_s` <= `t1_s`, got 30.0 and 10.0"):
        result.between(30.0, 10.0)
    with pytest.raises(TypeError, match="`t0_s` to be a number"):
        result.between("10", 30.0)
    with pytest.raises(TypeError, match="one sample is `nav\\[k\\]`"):
        nav_select(result.nav, 3)
    with pytest.raises(ValueError, match=r"shape \(4001,\), got \(3,\)"):
        nav_select(result.nav, np.array([True, False, True]))
    with pytest.raises(ValueError, match="at least one of the"):
        result[np.zeros(len(result.t_epoch), dtype=bool)]
    with pytest.raises(ValueError, match=r"'nav', 'records' or a measurement kind .*'gnss_pos'"):
        result.to_frame("gnss")


def test_repr_is_short_and_names_what_matters(result):
    text = repr(result)
    assert len(text.splitlines()) <= 15
    assert "100 Hz" in text and "21 states" in text and "gnss_pos" in text
    assert "1, 6.0 s in all" in text  # the outage
    # many measurement kinds still fit in 15 lines
    rec = result.innovations["gnss_pos"]
    many = replace(result, innovations={f"kind{i}": rec for i in range(30)})
    lines = repr(many).splitlines()
    assert len(lines) == 15 and lines[-1].strip().startswith("... and")
    html = result._repr_html_()
    assert html.count("<tr>") == 4 + 1 + len(result.innovations)  # overview, header, kinds


def test_summary_flags_a_lost_kind(result):
    buf = io.StringIO()
    result.summary(file=buf)
    text = buf.getvalue()
    assert "gnss_pos" in text and "final sigma NED" in text and "lost" not in text
    rec = result.innovations["gnss_pos"]
    acc = rec.accepted.copy()
    acc[10:22] = False  # twelve in a row
    bad = replace(result, innovations={"gnss_pos": replace(rec, accepted=acc)})
    buf = io.StringIO()
    bad.summary(file=buf)
    expected = f"12 of {len(rec.t)} rejected, the longest run 12 in a row  <- the filter has lost"
    assert expected in buf.getvalue()


def test_plots_draw_into_the_callers_axes_and_return_the_artists(run):
    from matplotlib.figure import Figure

    from insgnss.analysis.plots import plot_errors, plot_innovations, plot_trajectory
    from insgnss.analysis.report import navigation_errors

    sc, res = run
    fig = Figure()
    axes = fig.subplots(1, 2)
    err = navigation_errors(res, sc.truth)
    art = plot_errors(res, sc.truth, ax=axes, errors=err,
                      panels=[("position", "north"), ("attitude", "down")])
    assert set(art) == {"position north", "attitude down"}
    line = art["position north"]["error"]
    assert line.axes is axes[0]
    np.testing.assert_array_equal(line.get_ydata(), err.pos_err_n[:, 0])
    np.testing.assert_array_equal(art["attitude down"]["error"].get_ydata(),
                                  np.degrees(1.0) * err.att_err_n[:, 2])
    # the band spans +-3 sigma of the filter's NED position sigma (north)
    band = art["position north"]["envelope"].get_paths()[0].vertices[:, 1]
    assert band.max() == pytest.approx(3 * res.sigma_ned[:, 0].max(), rel=1e-12)
    assert len(art["position north"]["outages"]) == 1
    (ax_t,) = Figure().subplots(1, 1, squeeze=False)[0]
    tr = plot_trajectory(res, ax=ax_t)
    assert tr["solution"].axes is ax_t and len(tr["outages"]) == 1
    ax_i = Figure().subplots(1, 1)
    inn = plot_innovations(res, ["gnss_vel"], ax=ax_i)
    assert len(inn["gnss_vel"]["innovations"]) == 3 and len(inn["gnss_vel"]["bounds"]) == 6
    with pytest.raises(ValueError, match=r"one Axes per panel \(9\), got 2"):
        plot_errors(res, sc.truth, ax=axes, errors=err)
    with pytest.raises(ValueError, match="quantity in"):
        plot_errors(res, sc.truth, panels=[("speed", "north")])
