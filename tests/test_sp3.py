"""SP3 precise orbits: reading real SP3-c/SP3-d products, interpolation, bad files.

The data are real products (``tests/data/sp3/README.md``): an IGS rapid orbit
(SP3-c, 15 min) and an ESA multi-GNSS final orbit (SP3-d, 5 min). The
interpolation error is measured against epochs of the files held out of the
interpolation.
"""

from __future__ import annotations

import dataclasses
import datetime
import gzip
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from insgnss.gnss.observables import from_rinex
from insgnss.gnss.satellites import C_LIGHT, Ephemeris, satellite_states
from insgnss.gnss.sp3 import DEFAULT_POINTS, Sp3Orbits, read_sp3
from insgnss.gnss.spp import single_point
from insgnss.io.stations import load_geonet

DATA = Path(__file__).parent / "data" / "sp3"
IGS = DATA / "igr21882_12h.sp3.gz"  # SP3-c, GPS week 2188, 172800 s of week, 15 min
ESA = DATA / "ESA0MGNFIN_20213460000_04H_05M_ORB.SP3.gz"  # SP3-d, week 2188, 0 s, 5 min


@pytest.fixture(scope="module")
def igs() -> Sp3Orbits:
    return read_sp3(IGS)


@pytest.fixture(scope="module")
def esa() -> Sp3Orbits:
    return read_sp3(ESA)


def _every(o: Sp3Orbits, step: int) -> Sp3Orbits:
    """The orbits at every ``step``-th epoch (the others held out)."""
    sl = slice(None, None, step)
    return dataclasses.replace(
        o, week=o.week[sl], tow=o.tow[sl], r_e=o.r_e[sl], clock_s=o.clock_s[sl],
        clock_event=o.clock_event[sl], maneuver=o.maneuver[sl], predicted=o.predicted[sl],
    )


def _gps_columns(o: Sp3Orbits) -> list[tuple[int, int]]:
    return [(j, int(s[1:])) for j, s in enumerate(o.sats) if s[0] == "G"]


# ---------------------------------------------------------------- reading


def test_sp3c_header_and_records(igs: Sp3Orbits) -> None:
    assert (igs.version, igs.time_system, igs.coordinate_system, igs.agency) == (
        "c", "GPS", "IGb14", "IGS")
    assert len(igs) == 48 and igs.sats == tuple(f"G{p:02d}" for p in range(1, 33))
    assert np.all(igs.week == 2188)
    np.testing.assert_array_equal(igs.tow, 172800.0 + 900.0 * np.arange(48))
    # first record of the file: PG01 12439.850240 -21691.270701 -8699.268697 484.801109
    np.testing.assert_allclose(igs.r_e[0, 0], [12439850.240, -21691270.701, -8699268.697],
                               rtol=0, atol=1e-8)  # float64 of a km value times 1e3
    assert igs.clock_s[0, 0] == pytest.approx(484.801109e-6, rel=1e-15)
    # G11 has no clock (999999.999999) at any epoch; every other value is there
    assert np.all(np.isnan(igs.clock_s[:, 10]))
    assert np.isnan(igs.clock_s).sum() == 48 and not np.isnan(igs.r_e).any()
    # positions of GPS satellites: 26 560 km semi-major axis, e < 0.03
    radius = np.linalg.norm(igs.r_e, axis=-1)
    assert radius.min() > 25.7e6 and radius.max() < 27.4e6
    assert not (igs.clock_event.any() or igs.maneuver.any() or igs.predicted.any())


def test_sp3d_header_and_records(esa: Sp3Orbits) -> None:
    assert (esa.version, esa.time_system, esa.coordinate_system, esa.agency) == (
        "d", "GPS", "ITRF", "ESOC")
    assert len(esa) == 49 and len(esa.sats) == 116  # seven '+' lines in SP3-d
    counts = {k: sum(s[0] == k for s in esa.sats) for k in "GREC J"}
    assert counts == {"G": 31, "R": 20, "E": 24, "C": 37, " ": 0, "J": 4}
    np.testing.assert_array_equal(esa.tow, 300.0 * np.arange(49))
    j = esa.column("E11")  # PE11  -9998.836529 -13378.397543 -24439.208167   4910.631961
    np.testing.assert_allclose(esa.r_e[0, j], [-9998836.529, -13378397.543, -24439208.167],
                               rtol=0, atol=1e-8)
    assert esa.clock_s[0, j] == pytest.approx(4910.631961e-6, rel=1e-15)
    assert repr(esa).startswith("Sp3Orbits(") and "SP3-d, 49 epochs" in repr(esa)


# ---------------------------------------------------------------- interpolation


def test_nodes_reproduced(igs: Sp3Orbits) -> None:
    """On an epoch the polynomial passes through the file's value (the basis is 1 and 0)."""
    s = igs.states(np.arange(1, 33)[None, :], igs.tow[:, None], missing="nan")
    np.testing.assert_allclose(s.r_e, igs.r_e, rtol=0, atol=1e-6)  # float rounding of 2.7e7 m
    np.testing.assert_allclose(s.clock_bias_s - s.relativistic_s, igs.clock_s, rtol=0,
                               atol=1e-18)


def test_held_out_epochs_of_a_15_min_grid(esa: Sp3Orbits) -> None:
    """5-min product decimated to 15 min: the held-out GPS epochs, 10 points.

    Measured: 1.4 mm at most where the window is centred (the file's values are
    rounded to 1 mm per axis, so the held-out truth itself is uncertain by
    0.5 mm per axis), 24 mm at most within the first and last hour.
    """
    coarse = _every(esa, 3)
    held = np.array([k for k in range(len(esa)) if k % 3])
    centred = (esa.elapsed_s[held] >= 4 * 900.0) & (esa.elapsed_s[held] <= esa.elapsed_s[-1]
                                                     - 5 * 900.0)
    err, clk = [], []
    for j, prn in _gps_columns(esa):
        s = coarse.states(np.full(held.size, prn), esa.tow[held])
        err.append(np.linalg.norm(s.r_e - esa.r_e[held, j], axis=1))
        clk.append(s.clock_bias_s - s.relativistic_s - esa.clock_s[held, j])
    e = np.array(err)
    assert e[:, centred].max() < 3e-3  # 1.4 mm measured; 1 mm rounding per axis
    assert e.max() < 0.05  # 24 mm measured at the ends
    # clocks, linear between 15-min samples: 0.133 ns RMS, 0.70 ns at most measured
    c = np.array(clk)
    assert np.sqrt(np.mean(c**2)) < 0.2e-9 and np.abs(c).max() < 1.0e-9


def test_held_out_epochs_of_a_30_min_grid(igs: Sp3Orbits) -> None:
    """IGS 15-min product with every other epoch dropped: the truncation error at 30 min.

    Measured (centred windows, all 32 satellites): 0.46 m with 10 points, 0.053 m
    with 12. The bound of the 10-point error, R w^10 h^10 prod(u - u_k) / 10!
    with w = 2.2e-4 rad/s (the fastest ECEF term, 3 cycles per day), h = 1800 s,
    R = 26.6e6 m and the node product 872 at mid-interval, is 0.57 m.
    """
    coarse = _every(igs, 2)
    held = np.arange(1, len(igs) - 1, 2)
    x = igs.elapsed_s[held]
    centred = (x >= 4 * 1800.0) & (x <= igs.elapsed_s[-2] - 5 * 1800.0)
    worst = {}
    for points in (10, 12):
        e = [np.linalg.norm(coarse.states(np.full(held.size, p), igs.tow[held], points=points,
                                          missing="nan").r_e - igs.r_e[held, p - 1], axis=1)
             for p in range(1, 33)]
        worst[points] = float(np.array(e)[:, centred].max())
    bound = 26.6e6 * (2.2e-4 * 1800.0) ** 10 * 872.0 / 3628800.0
    assert 0.3 < worst[10] < bound  # 0.46 m measured; bound 0.57 m
    assert worst[12] < 0.2 * worst[10]  # two more points: 0.053 m measured


def test_velocity_is_the_derivative_of_the_position(esa: Sp3Orbits) -> None:
    """Polynomial velocity and relativistic drift against central differences (+-1 s).

    The difference's truncation error is |r'''| dt^2 / 6 < 3e-4 m/s^3 x 1 s^2 / 6 =
    5e-5 m/s (r''' ~ w^3 R for the fastest ECEF term); rounding of 2.7e7 m over
    2 s adds 1e-8 m/s.
    """
    prn = np.array([[p] for _, p in _gps_columns(esa)])
    t = esa.tow[0] + 150.0 + 300.0 * np.arange(48)[None, :]  # mid-interval: one window
    # (across an epoch the window moves on, and r, v step by the interpolation error)
    s = esa.states(prn, t)
    plus, minus = esa.states(prn, t + 1.0), esa.states(prn, t - 1.0)
    fd = (plus.r_e - minus.r_e) / 2.0
    assert np.abs(s.v_e - fd).max() < 1e-4
    speed = np.linalg.norm(s.v_e, axis=-1)  # ECEF speed of GPS satellites: 1.5-3.9 km/s
    assert speed.min() > 1.4e3 and speed.max() < 4.0e3
    # the relativistic part of the drift, alone where the SP3 clock is zero
    no_clock = dataclasses.replace(esa, clock_s=np.zeros_like(esa.clock_s))
    s0, p0, m0 = (no_clock.states(prn, t + d) for d in (0.0, 1.0, -1.0))
    np.testing.assert_array_equal(s0.clock_bias_s, s0.relativistic_s)
    rel_fd = (p0.relativistic_s - m0.relativistic_s) / 2.0
    assert np.abs(s0.clock_drift_s_per_s - rel_fd).max() < 1e-17  # truncation ~1e-20 s/s
    assert np.abs(rel_fd).max() > 1e-13  # the drift tested is there (2e-12 s/s measured)


# a real broadcast record: G01 of the GEONET file 07590920.05n, toc 2005-04-02 02:00
G01 = Ephemeris(
    prn=1, toe=525600.0, toc=525600.0, week=1316, sqrtA=5153.63647842, e=5.95761800651e-3,
    M0=2.87153499034, delta_n=4.02659638965e-9, omega0=-2.49318481774, i0=0.983391914449,
    omega=-1.65049681327, omega_dot=-7.88997134293e-9, idot=-8.5717856424e-12,
    cuc=-2.67662107944e-6, cus=4.17418777943e-6, crc=309.375, crs=-52.1875,
    cic=1.06170773506e-7, cis=-9.31322574615e-8, af0=3.96659597754e-4, af1=1.70530256582e-12,
    af2=0.0, tgd=-3.25962901115e-9, iode=140,
)


def test_broadcast_orbit_through_sp3(igs: Sp3Orbits) -> None:
    """A broadcast orbit sampled at 15 min, as an SP3 product would hold it, and back.

    Positions: the 15-min truncation error of 10 points (~1 mm, see above);
    velocities: that error over the 15-min scale (< 1e-5 m/s). SP3 clocks
    exclude the relativistic term, which ``states`` adds as -2 r.v/c^2 (the IGS
    convention); for a Keplerian orbit that equals the broadcast F e sqrtA sin E,
    but the radial harmonics (crs, crc) add 2 |crs + i crc| n to r' and so
    2 r (2 |crs + i crc| n) / c^2 = 5.4e-11 s the r.v-based term (measured 5.36e-11 s).
    """
    t_nodes = G01.toe + 900.0 * np.arange(-12, 13)
    b = satellite_states(G01, 1, t_nodes, apply_tgd=False)
    orbits = dataclasses.replace(
        igs, week=np.full(25, 1316), tow=t_nodes, sats=("G01",), r_e=b.r_e[:, None, :],
        clock_s=(b.clock_bias_s - b.relativistic_s)[:, None],
        clock_event=np.zeros((25, 1), bool), maneuver=np.zeros((25, 1), bool),
        predicted=np.zeros((25, 1), bool),
    )
    t = G01.toe + np.linspace(-10000.0, 10000.0, 101)
    p = orbits.states(1, t, tgd_s=G01.tgd)
    q = satellite_states(G01, 1, t, apply_tgd=True)
    assert np.abs(p.r_e - q.r_e).max() < 2e-3
    assert np.abs(p.v_e - q.v_e).max() < 1e-5
    n = np.sqrt(3.986005e14 / G01.sqrtA**6)
    harmonic = 2.0 * 26.6e6 * 2.0 * np.hypot(G01.crs, G01.crc) * n / C_LIGHT**2
    d_rel = np.abs(p.relativistic_s - q.relativistic_s).max()
    assert 0.5 * harmonic < d_rel < 1.1 * harmonic  # 5.36e-11 s of 5.4e-11 s
    # clock: af0 + af1 dt is linear, exact; what differs is the relativistic term
    assert np.abs(p.clock_bias_s - q.clock_bias_s - (p.relativistic_s - q.relativistic_s)
                  ).max() < 1e-15
    assert np.ptp(q.relativistic_s) > 1e-8  # the term tested is there: +-2.2e-8 s x e / 0.006


def _write_sp3(path: Path, ephs: list[Ephemeris], week: int, tow: np.ndarray) -> None:
    """An SP3-c file of the broadcast orbits and clocks at GPS week / times ``tow``.

    The fixed columns of the SP3-c format (positions in km, clocks in microseconds,
    6 decimals: 0.5 mm and 0.5e-12 s of rounding). The clock written is the
    broadcast one (relativistic term included, no T_GD) minus the IGS convention's
    relativistic term -2 r.v / c^2, which ``Sp3Orbits.states`` adds back: the file
    then holds what a precise product made of the broadcast records would hold.
    """
    prns = [e.prn for e in ephs]
    t0 = datetime.datetime(1980, 1, 6) + datetime.timedelta(seconds=week * 604800.0)

    def date(t: float) -> str:
        d = t0 + datetime.timedelta(seconds=float(t))
        return (f"{d.year:4d} {d.month:2d} {d.day:2d} {d.hour:2d} {d.minute:2d} "
                f"{d.second + d.microsecond * 1e-6:11.8f}")

    lines = [f"#cP{date(tow[0])} {tow.size:7d} ORBIT IGS05 BCT  TST",
             f"## {week:4d} {tow[0]:15.8f} {tow[1] - tow[0]:14.8f} 53462 0.0000000000000"]
    ids = [f"G{p:02d}" for p in prns] + ["  0"] * (85 - len(prns))
    for k in range(5):
        head = f"+  {len(prns):3d}   " if k == 0 else "+        "
        lines.append(head + "".join(ids[17 * k : 17 * k + 17]))
    lines += ["++         " + "  0" * 17] * 5
    lines += ["%c G  cc GPS ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc",
              "%c cc cc ccc ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc",
              "%f  1.2500000  1.025000000  0.00000000000  0.000000000000000",
              "%f  0.0000000  0.000000000  0.00000000000  0.000000000000000",
              "%i    0    0    0    0      0      0      0      0         0",
              "%i    0    0    0    0      0      0      0      0         0"]
    lines += ["/* BROADCAST ORBITS AND CLOCKS RESAMPLED (INSGNSS TEST)"] + ["/*"] * 3
    for t in tow:
        lines.append(f"*  {date(t)}")
        for e in ephs:
            b = satellite_states(e, e.prn, t, apply_tgd=False)
            rel_rv = -2.0 * float(b.r_e @ b.v_e) / C_LIGHT**2
            x, y, z = b.r_e * 1e-3
            lines.append(f"PG{e.prn:02d}{x:14.6f}{y:14.6f}{z:14.6f}"
                         f"{(float(b.clock_bias_s) - rel_rv) * 1e6:14.6f}")
    lines.append("EOF")
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.slow
@pytest.mark.parametrize("ionosphere", ["iono-free", "klobuchar"])
def test_station_positions_from_an_sp3_file_equal_the_broadcast_ones(tmp_path: Path,
                                                                     ionosphere: str) -> None:
    """The SP3 path end to end on real observations: file, reader, interpolation, solution.

    No precise product of the GEONET day (2005-04-02) and no broadcast ephemeris of
    the days of the shipped SP3 products (2021-12) are available offline, so the
    precise-against-broadcast comparison on real data cannot be made here; instead
    the broadcast orbits of 0759 (one record per satellite) are written as an SP3-c
    file at 15 min, read back, interpolated (10 points) and used as a state source
    for the single-point solution of the real observations. The two solutions agree
    to the file's rounding (0.5 mm in position, 0.15 mm in clock) and the 15-min
    interpolation (about 1 mm, ``test_held_out_epochs_of_a_15_min_grid``) times the
    dilution of precision (PDOP up to 2.7 here): 4.6 mm, 5 mm allowed; measured
    1.7 mm in position and 1.1 mm in clock bias, iono-free and Klobuchar alike
    (T_GD passed to ``states`` for the L1 solution).
    """
    stn = load_geonet("0759")
    mid = stn.obs.tow[0] + 1800.0
    ephs = []
    for p in sorted({e.prn for e in stn.ephemerides}):
        cand = [e for e in stn.ephemerides if e.prn == p]
        ephs.append(min(cand, key=lambda e: abs(e.toe - mid)))
    tow = stn.obs.tow[0] - 7200.0 + 900.0 * np.arange(21)  # 22:00 to 03:00
    path = tmp_path / "brdc0759.sp3"
    _write_sp3(path, ephs, 1316, tow)
    orbits = read_sp3(path)
    assert orbits.version == "c" and len(orbits) == 21 and len(orbits.sats) == len(ephs)
    tgd = {e.prn: e.tgd for e in ephs}
    use_tgd = ionosphere == "klobuchar"

    def source(prn: np.ndarray, t_tx: np.ndarray):
        g = np.vectorize(tgd.get)(prn) if use_tgd else 0.0
        return orbits.states(prn, t_tx, tgd_s=g)

    obs = from_rinex(stn.obs, sigma_pr_m=0.5)
    kw = dict(ionosphere=ionosphere, klobuchar=stn.klobuchar, troposphere="saastamoinen",
              elevation_mask_deg=10.0, weighting="elevation")
    a = single_point(obs, source, **kw)
    b = single_point(obs, ephs, **kw)
    assert a.valid_r.all() and b.valid_r.all()
    np.testing.assert_array_equal(a.used, b.used)
    d = np.linalg.norm(a.r_e - b.r_e, axis=1)
    assert d.max() < 5e-3
    assert np.abs(a.clock_bias_m - b.clock_bias_m).max() < 5e-3


# ---------------------------------------------------------------- arguments


def test_no_extrapolation(igs: Sp3Orbits) -> None:
    last = igs.tow[-1]
    assert igs.states(1, last).r_e == pytest.approx(igs.r_e[-1, 0], abs=1e-6)
    with pytest.raises(ValueError, match=r"`t_tx_gps`.*igr21882_12h.*1 s from|never extrapol"):
        igs.states(1, igs.tow[0] - 1.0)
    with pytest.raises(ValueError, match="`t_tx_gps` within the span"):
        igs.states([1, 2], [last, last + 0.01])


def test_continuous_gps_time_and_broadcasting(igs: Sp3Orbits) -> None:
    t = igs.tow[3] + 450.0
    a = igs.states([[1], [2]], [t, t + 10.0])
    b = igs.states([[1], [2]], 2188 * 604800.0 + np.array([t, t + 10.0]))
    assert a.r_e.shape == (2, 2, 3) and a.clock_bias_s.shape == (2, 2)
    np.testing.assert_allclose(a.r_e, b.r_e, rtol=0, atol=1e-3)  # 2.4e-7 s resolution of t


def test_missing_values(igs: Sp3Orbits) -> None:
    with pytest.raises(ValueError, match="missing clock of G11"):
        igs.states(11, igs.tow[5])
    s = igs.states([10, 11], igs.tow[5] + 100.0, missing="nan")
    assert np.isfinite(s.r_e).all() and np.isfinite(s.clock_bias_s[0])
    assert np.isnan(s.clock_bias_s[1]) and np.isnan(s.clock_drift_s_per_s[1])
    gap = igs.r_e.copy()
    gap[20, 3] = np.nan  # G04 absent at one epoch: the windows that hold it
    holed = dataclasses.replace(igs, r_e=gap)
    with pytest.raises(ValueError, match="missing position of G04"):
        holed.states(4, igs.tow[22])
    assert np.isfinite(holed.states(4, igs.tow[40]).r_e).all()  # a window without it


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"prn": 33}, ValueError, "no satellite G33"),
        ({"prn": 1, "system": "E"}, ValueError, "no satellite E01"),
        ({"prn": "1"}, TypeError, "`prn`"),
        ({"prn": 1.5}, TypeError, "`prn`"),
        ({"t_tx_gps": "172800"}, TypeError, "`t_tx_gps`"),
        ({"t_tx_gps": np.nan}, ValueError, "`t_tx_gps` to be finite"),
        ({"points": 1}, ValueError, r"`points` in \[2, 48\]"),
        ({"points": 49}, ValueError, r"`points` in \[2, 48\]"),
        ({"points": 9.0}, TypeError, "`points`"),
        ({"missing": "skip"}, ValueError, "`missing`"),
        ({"system": "GPS"}, TypeError, "`system`"),
        ({"prn": [1, 2, 3], "t_tx_gps": [172800.0, 172900.0]}, ValueError, "broadcast"),
    ],
)
def test_bad_arguments(igs: Sp3Orbits, kwargs: dict, error: type, match: str) -> None:
    args = {"prn": 1, "t_tx_gps": 173000.0} | kwargs
    with pytest.raises(error, match=match):
        igs.states(args.pop("prn"), args.pop("t_tx_gps"), **args)


def test_default_points() -> None:
    assert DEFAULT_POINTS == 10


# ---------------------------------------------------------------- bad files

_LINES = gzip.decompress(IGS.read_bytes()).decode("ascii").splitlines()
# line numbers (1-based) in the IGS excerpt: header 1-22, first epoch 23, G01 24 ... G32 55,
# second epoch 56


def _edit(lineno: int, text: str | None) -> list[str]:
    lines = list(_LINES)
    if text is None:
        del lines[lineno - 1]
    else:
        lines[lineno - 1] = text
    return lines


def _sub(lineno: int, old: str, new: str) -> list[str]:
    assert old in _LINES[lineno - 1]
    return _edit(lineno, _LINES[lineno - 1].replace(old, new, 1))


BAD_FILES = [
    ("wrong version", _sub(1, "#cP", "#aP"), 1, "version 'c' or 'd'"),
    ("version 'e'", _sub(1, "#cP", "#eP"), 1, "got 'e'"),
    ("flag not P/V", _sub(1, "#cP", "#cX"), 1, "'P' or 'V'"),
    ("not SP3", _edit(1, "     2.10           N: GPS NAV DATA"), 1, "starting with '#c'"),
    ("garbage epoch count", _sub(1, "     48 ", "     4x "), 1, "number of epochs"),
    ("line 2 week contradicts", _sub(2, "## 2188", "## 2187"), 2, "contradict"),
    ("garbage interval", _sub(2, "900.00000000", "900.0000000x"), 2, "interval"),
    ("garbage satellite count", _sub(3, "+   32", "+   3x"), 3, "number of satellites"),
    ("satellite count wrong", _sub(3, "+   32", "+   31"), 3, "announces 31 satellites"),
    ("time system UTC", _sub(13, "GPS", "UTC"), 13, "time system 'UTC'"),
    ("unknown header line", _edit(17, "xx unknown"), 17, "unexpected header line"),
    ("truncated record", _edit(24, _LINES[23][:40]), 24, "truncated position record: 40"),
    ("garbage coordinate", _sub(24, "12439.850240", "12439.85x240"), 24, "x coordinate of G01"),
    ("garbage clock", _sub(24, "484.801109", "484.80110x"), 24, "clock of G01"),
    ("nan coordinate", _sub(25, "-19993.909093", "          nan"), 25, "not finite"),
    ("unknown satellite", _sub(24, "PG01", "PG33"), 24, "'G33' is not in the header"),
    ("satellite twice", _sub(25, "PG02", "PG01"), 25, "G01 appears twice"),
    ("position beyond 1e5 km", _sub(24, "  12439.850240", "1112439.850240"), 24, "100 000 km"),
    ("epoch repeats", _sub(56, " 0 15 ", " 0  0 "), 56, "repeats the epoch of line 23"),
    ("time goes back", _sub(89, " 0 30 ", " 0 10 "), 89, "goes back from the epoch of line 56"),
    ("epoch not a date", _sub(56, "2021 12 14", "2021 13 14"), 56, "not a date"),
    ("epoch not a time", _sub(56, " 0 15  0.0", " 0 75  0.0"), 56, "not a time of day"),
    ("garbage epoch", _sub(56, "2021", "20x1"), 56, "cannot read the epoch"),
    ("unknown record", _edit(57, "XG01 1 2 3"), 57, "unexpected record 'XG01'"),
    ("text after EOF", _LINES + ["PG01 junk"], len(_LINES) + 1, "after the 'EOF'"),
]


@pytest.mark.parametrize(("what", "lines", "lineno", "match"), BAD_FILES,
                         ids=[b[0] for b in BAD_FILES])
def test_bad_file(tmp_path: Path, what: str, lines: list[str], lineno: int, match: str) -> None:
    path = tmp_path / "bad.sp3"
    path.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=re.escape(f"{path}, line {lineno}: ") + ".*" + match):
        read_sp3(path)


def test_truncated_file(tmp_path: Path) -> None:
    path = tmp_path / "cut.sp3"
    path.write_text("\n".join(_LINES[: 22 + 33 * 10]))  # 10 of the 48 epochs, no EOF
    with pytest.raises(ValueError, match=re.escape(str(path)) + ": the header announces 48 "
                       "epochs, the file holds 10 .a truncated file"):
        read_sp3(path)
    path.write_text("\n".join(_LINES[:22]))
    with pytest.raises(ValueError, match="header but no epochs"):
        read_sp3(path)
    path.write_text("")
    with pytest.raises(ValueError, match="empty file"):
        read_sp3(path)
    with pytest.raises(FileNotFoundError):
        read_sp3(tmp_path / "absent.sp3")


def test_stripped_trailing_blanks_accepted(tmp_path: Path, igs: Sp3Orbits) -> None:
    path = tmp_path / "stripped.sp3"
    path.write_text("\n".join(line.rstrip() for line in _LINES))
    o = read_sp3(path)
    np.testing.assert_array_equal(o.r_e, igs.r_e)
    np.testing.assert_array_equal(o.clock_s, igs.clock_s)


# ---------------------------------------------------------------- damaged files at random

_SEED = "\n".join(_LINES[: 22 + 33 * 12]).replace("      48 ORBIT", "      12 ORBIT") + "\nEOF\n"


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_damaged_file_refused_or_consistent(tmp_path: Path, data: st.DataObject) -> None:
    """Truncated, byte-flipped or line-shuffled copies: a ValueError naming the file, or a
    result that keeps the format's invariants (no other exception, no warning)."""
    text = bytearray(_SEED.encode())
    kind = data.draw(st.sampled_from(["truncate", "flip", "delete line", "swap lines"]))
    if kind == "truncate":
        text = text[: data.draw(st.integers(0, len(text) - 1))]
    elif kind == "flip":
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(text) - 1))
            text[i] = data.draw(st.sampled_from(b" 0123456789.-+xE*PG#%\t\n"))
    else:
        lines = bytes(text).split(b"\n")
        i = data.draw(st.integers(0, len(lines) - 1))
        j = data.draw(st.integers(0, len(lines) - 1))
        if kind == "delete line":
            del lines[i]
        else:
            lines[i], lines[j] = lines[j], lines[i]
        text = bytearray(b"\n".join(lines))
    path = tmp_path / "damaged.sp3"
    path.write_bytes(bytes(text))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            o = read_sp3(path)
        except ValueError as exc:
            assert str(path) in str(exc)
            return
    assert np.all(np.diff(o.elapsed_s) > 0)
    assert o.r_e.shape == (len(o), len(o.sats), 3) and o.clock_s.shape == (len(o), len(o.sats))
    r = np.linalg.norm(o.r_e, axis=-1)
    assert np.all(np.isnan(r) | (r <= 1e8))
    assert np.all(np.isnan(o.clock_s) | (np.abs(o.clock_s) < 1.0))


def test_damage_seed_is_valid(tmp_path: Path, igs: Sp3Orbits) -> None:
    path = tmp_path / "seed.sp3"
    path.write_text(_SEED)
    o = read_sp3(path)
    assert len(o) == 12
    np.testing.assert_array_equal(o.r_e, igs.r_e[:12])
