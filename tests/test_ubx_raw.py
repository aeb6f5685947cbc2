"""u-blox raw measurements: RXM-RAWX of a real receiver, RXM-SFRBX subframes, bad logs.

``tests/data/ubx/`` holds real messages of a u-blox receiver (pyubx2's test logs,
re-encoded from the values pyubx2's own test suite prints; README there): 14
epochs of multi-GNSS RXM-RAWX and one GPS RXM-SFRBX subframe (a subframe 4). No
real log with subframes 1-3 was found, so the ephemeris decoding is checked by
encoding a real broadcast record (GEONET, 2005) into subframe words with
parity, wrapping them in RXM-SFRBX with pyubx2's UBXMessage, and decoding them.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pyrtcm  # installed with pyubx2
import pytest
import pyubx2  # the test extra holds it: no skip when it is missing
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from insgnss.earth import ecef_to_geodetic
from insgnss.gnss import ubx
from insgnss.gnss.atmosphere import klobuchar_delay_m, tropo_delay_m
from insgnss.gnss.observables import GnssObservables
from insgnss.gnss.satellites import (
    C_LIGHT,
    L1_HZ,
    L1_WAVELENGTH,
    L2_HZ,
    Ephemeris,
    pseudorange_model,
    satellite_states,
    signal_geometry,
)
from insgnss.gnss.spp import single_point
from insgnss.gnss.tight import build_measurements
from insgnss.gnss.ubx import decode_lnav_subframe, read_ubx
from insgnss.io.stations import load_geonet

DATA = Path(__file__).parent / "data" / "ubx"
RAWX = DATA / "pyubx2_rxm_rawx.ubx"
SFRBX = DATA / "pyubx2_rxm_sfrbx.ubx"


def _frames(data: bytes) -> list[tuple[int, bytes]]:
    """(offset, frame) of each UBX message of a log holding UBX only."""
    out, pos = [], 0
    while pos < len(data):
        assert data[pos : pos + 2] == b"\xb5\x62"
        n = int.from_bytes(data[pos + 4 : pos + 6], "little")
        out.append((pos, data[pos : pos + 8 + n]))
        pos += 8 + n
    return out


def _fix_checksum(frame: bytes) -> bytes:
    a = b = 0
    for x in frame[2:-2]:
        a = (a + x) & 0xFF
        b = (b + a) & 0xFF
    return frame[:-2] + bytes((a, b))


@pytest.fixture(scope="module")
def log() -> ubx.UbxRaw:
    return read_ubx(RAWX)


# ---------------------------------------------------------------- the real RAWX log


def test_rawx_epochs_and_flags(log: ubx.UbxRaw) -> None:
    assert len(log) == 14 and log.message_counts == {"RXM-RAWX": 14} and log.skipped_bytes == 0
    np.testing.assert_array_equal(log.week, 2327)
    np.testing.assert_array_equal(log.rcv_tow, 223793.0 + np.arange(14))
    np.testing.assert_array_equal(log.leap_s, 18)
    assert log.leap_s_valid.all() and not log.clock_reset.any()
    # numMeas per epoch as the messages announce them (pyubx2's test expectations)
    np.testing.assert_array_equal(np.bincount(log.epoch),
                                  [23] * 9 + [22, 22, 22, 20, 21])
    # first measurement of the file: G11 L1 C/A
    i = 0
    assert (log.gnss_id[i], log.sv_id[i], log.sig_id[i]) == (0, 11, 0)
    assert log.pseudorange_m[i] == 21431659.961167824
    assert log.carrier_phase_cycles[i] == 112624126.09217028
    assert log.doppler_hz[i] == 366.0107421875
    assert (log.cn0_dbhz[i], log.lock_time_s[i]) == (43.0, 64.5)
    # receiver sigmas: prStd 4 -> 0.01 * 2^4 m, cpStd 1 -> 0.004 cycles, doStd 6 -> 0.128 Hz
    assert (log.pr_std_m[i], log.cp_std_cycles[i], log.doppler_std_hz[i]) == (0.16, 0.004,
                                                                               0.128)
    assert log.pr_valid[i] and log.cp_valid[i] and log.half_cycle_valid[i]
    assert not log.half_cycle_subtracted[i]
    # phases flagged invalid (GLONASS without lock, cpStd 15) are NaN, their sigma too
    bad = ~log.cp_valid
    assert bad.sum() > 0 and np.isnan(log.carrier_phase_cycles[bad]).all()
    assert np.isfinite(log.carrier_phase_cycles[~bad]).all()
    assert np.isnan(log.cp_std_cycles[bad & (log.lock_time_s == 0)]).all()
    assert log.half_cycle_subtracted.sum() > 0  # the flag is read, not constant
    systems = {k: int(np.sum(log.gnss_id[log.epoch == 0] == v)) for k, v in ubx.GNSS_IDS.items()}
    assert systems == {"GPS": 4, "SBAS": 0, "Galileo": 5, "BeiDou": 6, "IMES": 0, "QZSS": 0,
                       "GLONASS": 8, "NavIC": 0}
    assert "14 RAWX epochs" in repr(log) and "GLONASS" in repr(log)


def test_doppler_sign_against_the_carrier_phase(log: ubx.UbxRaw) -> None:
    """Doppler is the negative phase rate (positive while the satellite approaches).

    The phase difference over 1 s is precise to millimetres, so the residual
    ``dphi/dt + mean Doppler`` is the Doppler noise, which the receiver
    estimates (doStd: 0.128-0.512 Hz here). Measured: RMS 0.75 and maximum 1.96
    of those estimates over 52 differences. With the opposite sign the
    residual would be twice the Doppler, 140-2600 Hz.
    """
    g = log.gps_l1()
    assert g.prn.tolist() == [6, 7, 11, 29]
    rate = np.diff(g.carrier_phase_cycles, axis=0) / np.diff(g.rcv_tow)[:, None]
    mean_doppler = 0.5 * (g.doppler_hz[1:] + g.doppler_hz[:-1])
    sigma = 0.5 * np.hypot(g.doppler_std_hz[1:], g.doppler_std_hz[:-1])
    z = (rate + mean_doppler) / sigma
    assert np.abs(z).max() < 4.0 and 0.3 < np.sqrt(np.mean(z**2)) < 1.5
    # pseudorange rate: -lambda D within the code noise (prStd 0.16-1.28 m over 1 s)
    pr_rate = np.diff(g.pseudorange_m, axis=0)
    code_sigma = np.hypot(g.pr_std_m[1:], g.pr_std_m[:-1])
    assert np.abs((pr_rate + L1_WAVELENGTH * mean_doppler) / code_sigma).max() < 4.0


def test_to_observables(log: ubx.UbxRaw) -> None:
    obs = log.to_observables()
    assert isinstance(obs, GnssObservables)
    g = log.gps_l1()
    np.testing.assert_array_equal(obs.t, 2327 * 604800.0 + log.rcv_tow)
    np.testing.assert_array_equal(obs.tow, log.rcv_tow)
    assert obs.time_tag == "receiver" and obs.pseudorange_l2_m is None
    np.testing.assert_array_equal(obs.pseudorange_m, g.pseudorange_m)
    np.testing.assert_array_equal(obs.range_rate_mps, -L1_WAVELENGTH * g.doppler_hz)
    np.testing.assert_array_equal(obs.sigma_pr_m, g.pr_std_m)
    np.testing.assert_array_equal(obs.sigma_rr_mps, L1_WAVELENGTH * g.doppler_std_hz)
    # G11 approaches: pseudorange falls by 69.6 m/s, Doppler +366 Hz
    assert obs.range_rate_mps[0, 2] == pytest.approx(-69.65, abs=0.01)
    chosen = log.to_observables(t=np.arange(14.0), sigma_pr_m=3.0, sigma_rr_mps=0.1)
    assert np.all(chosen.sigma_pr_m == 3.0) and np.all(chosen.sigma_rr_mps == 0.1)
    np.testing.assert_array_equal(chosen.t, np.arange(14.0))
    with pytest.raises(ValueError, match="`sigma_pr_m` to be a positive number"):
        log.to_observables(sigma_pr_m=0.0)
    with pytest.raises(ValueError, match="`sigma_rr_mps`"):
        log.to_observables(sigma_rr_mps=math.nan)
    with pytest.raises(ValueError, match="`t`"):
        log.to_observables(t=np.zeros(14))
    # a pseudorange flagged invalid drops out of the observables, its range rate too
    pr_valid = log.pr_valid.copy()
    pr_valid[0] = False
    invalid = dataclasses.replace(log, pseudorange_m=np.where(pr_valid, log.pseudorange_m,
                                                              np.nan), pr_valid=pr_valid)
    o = invalid.to_observables()
    assert np.isnan(o.pseudorange_m[0, 2]) and np.isnan(o.range_rate_mps[0, 2])
    assert np.isnan(o.sigma_pr_m[0, 2]) and o.n_visible[0] == 3


# ---------------------------------------------------------------- dual frequency (L2C)


def _rawx_message(week: int, tow: float, meas: list[tuple[int, int, int, float]]) -> bytes:
    """An RXM-RAWX (version 1) of (gnssId, svId, sigId, pseudorange) rows, by pyubx2."""
    kw: dict[str, float | int] = dict(rcvTow=tow, week=week, leapS=13, numMeas=len(meas),
                                      leapSec=1, version=1)
    for i, (gnss, sv, sig, pr) in enumerate(meas, start=1):
        kw.update({f"prMes_{i:02d}": pr, f"cpMes_{i:02d}": 0.0, f"doMes_{i:02d}": 0.0,
                   f"gnssId_{i:02d}": gnss, f"svId_{i:02d}": sv, f"sigId_{i:02d}": sig,
                   f"locktime_{i:02d}": 64500, f"cno_{i:02d}": 42, f"prStd_{i:02d}": 5,
                   f"cpStd_{i:02d}": 15, f"doStd_{i:02d}": 6, f"prValid_{i:02d}": 1})
    return pyubx2.UBXMessage("RXM", "RXM-RAWX", pyubx2.GET, **kw).serialize()


@pytest.fixture(scope="module")
def f9_log(tmp_path_factory) -> tuple[ubx.UbxRaw, object, np.ndarray]:
    """A dual-frequency u-blox F9 log as the receiver would write it, built with pyubx2.

    No real RAWX log with L2C is available, so this one is synthesised: the receiver
    at GEONET 0759's header position (2005-04-02 00:00 GPST, 5 epochs at 30 s), its
    real broadcast ephemerides, a clock 0.2 ms + 0.1 ppm off (time tags = GPS time +
    that error), and per satellite above 10 deg the L1 C/A and L2C pseudoranges of
    IS-GPS-200 (``P1 = rho + c dt - c (dt_sv - T_GD) + I + T``,
    ``P2 = rho + c dt - c (dt_sv - gamma T_GD) + gamma I + T``, gamma = (f1/f2)^2) with
    an ionosphere 1.5 times the broadcast Klobuchar model and the Saastamoinen
    troposphere. G07 has L2 CM only (no CL), G11 no L2; Galileo E5b and GLONASS L2 OF
    rows with the same svIds are decoys.
    """
    st = load_geonet("0759")
    r = st.reference_r_e
    lla = ecef_to_geodetic(r)
    prn = np.array([1, 4, 7, 8, 11, 19, 20, 24, 28])
    t_gps = st.obs.tow[0] + 30.0 * np.arange(5)
    dt_rx = 2.0e-4 + 1.0e-7 * (t_gps - t_gps[0])
    rr = np.broadcast_to(r, (t_gps.size, 3))
    geo = signal_geometry(rr, t_gps, st.ephemerides, prn, apply_tgd=False)
    tgd = np.array([next(e.tgd for e in st.ephemerides if e.prn == p) for p in prn])
    iono = 1.5 * klobuchar_delay_m(st.klobuchar, lla.lat, lla.lon, geo.elevation,
                                   geo.azimuth, t_gps[:, None])
    tropo = tropo_delay_m(lla.lat, lla.h, geo.elevation)
    base = pseudorange_model(rr, C_LIGHT * dt_rx, geo) + tropo
    gamma = (L1_HZ / L2_HZ) ** 2
    p1 = base + C_LIGHT * tgd + iono
    p2 = base + gamma * C_LIGHT * tgd + gamma * iono
    up = np.degrees(geo.elevation) >= 10.0
    log = b""
    for k in range(t_gps.size):
        rows: list[tuple[int, int, int, float]] = []
        for j, p in enumerate(prn):
            if not up[k, j]:
                continue
            rows.append((0, int(p), 0, float(p1[k, j])))
            if p == 7:
                rows.append((0, 7, 4, float(p2[k, j])))  # L2 CM only
            elif p != 11:
                rows += [(0, int(p), 3, float(p2[k, j])), (0, int(p), 4, float(p2[k, j]) + 0.3)]
            rows.append((2, int(p), 5, float(p1[k, j]) + 1.0e3))  # Galileo E5b decoy
        rows.append((6, 8, 2, 2.1e7))  # GLONASS L2 OF decoy
        log += _rawx_message(1316, float(t_gps[k] + dt_rx[k]), rows)
    path = tmp_path_factory.mktemp("f9") / "f9_l2c.ubx"
    path.write_bytes(log)
    return read_ubx(path), st, up


def test_l2c_from_rawx_gives_the_iono_free_solution(f9_log) -> None:
    """The L2C pseudoranges of a (synthetic) F9 log make the ionosphere-free fix exact.

    Noise-free pseudoranges in the message's float64: the iono-free solution is at the
    station to the solver's 0.1 mm step, while L1 with the broadcast model keeps the
    0.5 Klobuchar the model lacks (metres).
    """
    raw, st, up = f9_log
    counts = raw.signal_counts()
    n_cm_only, n_no_l2 = up[:, 2].sum(), up[:, 4].sum()
    n_l1 = int(up.sum())
    assert counts["GPS L1C/A"] == n_l1 and counts["Galileo E5bI"] == n_l1
    assert counts["GPS L2CL"] == n_l1 - n_cm_only - n_no_l2
    assert counts["GPS L2CM"] == n_l1 - n_no_l2 and counts["GLONASS L2OF"] == 5
    cl, cm = raw.gps_signal("L2CL"), raw.gps_signal("L2CM")
    assert cl.signal == "L2CL" and 7 not in cl.prn and 11 not in cm.prn
    obs = raw.to_observables(sigma_pr_m=0.5, l2_signal="L2C")
    assert obs.pseudorange_l2_m is not None
    assert obs.prn.tolist() == [p for p, u in zip((1, 4, 7, 8, 11, 19, 20, 24, 28), up.any(0),
                                                  strict=True) if u]
    j7, j11, j20 = (int(np.flatnonzero(obs.prn == p)[0]) for p in (7, 11, 20))
    assert np.isnan(obs.pseudorange_l2_m[:, j11]).all()
    # "L2C": CL where tracked (CM is 0.3 m off here, so the choice shows), else CM
    np.testing.assert_array_equal(obs.pseudorange_l2_m[:, j20], cl.pseudorange_m[
        :, int(np.flatnonzero(cl.prn == 20)[0])])
    np.testing.assert_array_equal(obs.pseudorange_l2_m[:, j7], cm.pseudorange_m[
        :, int(np.flatnonzero(cm.prn == 7)[0])])
    kw = dict(troposphere="saastamoinen", elevation_mask_deg=10.0, weighting="elevation")
    sol = single_point(obs, st.ephemerides, ionosphere="iono-free", **kw)
    assert sol.valid_r.all()
    assert np.abs(sol.r_e - st.reference_r_e).max() < 1e-3
    assert sol.used[:, j7].any() and not sol.used[:, j11].any()
    l1 = single_point(obs, st.ephemerides, ionosphere="klobuchar", klobuchar=st.klobuchar,
                      **kw)
    assert np.linalg.norm(l1.r_e - st.reference_r_e, axis=1).min() > 1.0
    # the tight coupling takes the same combination (on GPS time through the fix's clock)
    tm = build_measurements(obs.with_gps_time(sol.clock_bias_m), st.ephemerides, sol.r_e,
                            ionosphere="iono-free", troposphere="saastamoinen",
                            elevation_mask_deg=10.0, range_rates=False)
    assert tm.n_measurements == int(sol.used.sum())
    m = tm.by_epoch[2][0]
    j = int(np.flatnonzero(obs.prn == m.prn)[0])
    assert m.corrections_m == pytest.approx(sol.tropo_delay_m[2, j], abs=1e-6)
    only_cl = raw.to_observables(l2_signal="L2CL")
    assert only_cl.pseudorange_l2_m is not None
    assert np.isnan(only_cl.pseudorange_l2_m[:, j7]).all()


def test_l2_signal_arguments(f9_log, log: ubx.UbxRaw) -> None:
    raw, _, _ = f9_log
    with pytest.raises(ValueError, match="`l2_signal` None, 'L2CL', 'L2CM' or 'L2C', got 'L5'"):
        raw.to_observables(l2_signal="L5")
    with pytest.raises(ValueError, match="`signal` one of"):
        raw.gps_signal("L2")
    # the real log tracks L1 only: asking for L2C names the file and what it holds
    with pytest.raises(ValueError, match=r"pyubx2_rxm_rawx.ubx: no GPS L2C .*GPS L1C/A': 56"):
        log.to_observables(l2_signal="L2C")
    assert ubx.signal_name(0, 3) == "GPS L2CL" and ubx.signal_name(9, 0) == "gnssId 9 sigId 0"
    assert log.signal_counts() == {"GPS L1C/A": 56, "Galileo E1C": 70, "BeiDou B1I D1": 83,
                                   "GLONASS L1OF": 105}


# ---------------------------------------------------------------- subframes


def test_real_subframe(tmp_path: Path) -> None:
    """The real GPS subframe: parity of all ten words holds, a subframe 4 at TOW 231234 s.

    The same log's RXM-MEASX reports gpsTOW = 231234000 ms (pyubx2's test
    expectations), the time of the HOW word's count.
    """
    raw = read_ubx(SFRBX)
    assert raw.message_counts == {"RXM-SFRBX": 1} and raw.n_bad_subframes == 0
    assert len(raw) == 0 and raw.ephemerides == ()
    msg = pyubx2.UBXReader.parse(SFRBX.read_bytes())
    words = [getattr(msg, f"dwrd_{i:02d}") for i in range(1, 11)]
    sf = decode_lnav_subframe(words)
    assert (sf.subframe_id, sf.tow_s, sf.values) == (4, 231234.0, {})
    flipped = list(words)
    flipped[6] ^= 1 << 20  # one data bit of word 7
    with pytest.raises(ValueError, match="word 7 fails its parity"):
        decode_lnav_subframe(flipped)
    # in a log, a subframe failing parity is counted and skipped
    frame = pyubx2.UBXMessage("RXM", "RXM-SFRBX", pyubx2.GET, gnssId=0, svId=5, numWords=10,
                              version=2, **{f"dwrd_{i + 1:02d}": w for i, w in
                                            enumerate(flipped)}).serialize()
    path = tmp_path / "parity.ubx"
    path.write_bytes(frame)
    assert read_ubx(path).n_bad_subframes == 1


# IS-GPS-200 table 20-XIV
_PARITY = (
    (29, (1, 2, 3, 5, 6, 10, 11, 12, 13, 14, 17, 18, 20, 23)),
    (30, (2, 3, 4, 6, 7, 11, 12, 13, 14, 15, 18, 19, 21, 24)),
    (29, (1, 3, 4, 5, 7, 8, 12, 13, 14, 15, 16, 19, 20, 22)),
    (30, (2, 4, 5, 6, 8, 9, 13, 14, 15, 16, 17, 20, 21, 23)),
    (30, (1, 3, 5, 6, 7, 9, 10, 14, 15, 16, 17, 18, 21, 22, 24)),
    (29, (3, 5, 6, 8, 9, 10, 11, 13, 15, 19, 22, 23, 24)),
)


def _transmit(data24: list[int], prev: int) -> tuple[list[int], int]:
    """u-blox words of ten 24-bit data words: parity and complement as a satellite sends."""
    out = []
    for d in data24:
        d29, d30 = (prev >> 1) & 1, prev & 1
        par = 0
        for star, bits in _PARITY:
            p = d29 if star == 29 else d30
            for b in bits:
                p ^= (d >> (24 - b)) & 1
            par = (par << 1) | p
        out.append((d29 << 31) | (d30 << 30) | ((d ^ (0xFFFFFF * d30)) << 6) | par)
        prev = par & 3
    return out, prev


def _put(stream: list[int], word: int, first: int, width: int, value: int) -> None:
    """Write ``value`` into the 240-bit data stream (a list of ten 24-bit words)."""
    value &= (1 << width) - 1
    for k in range(width):
        pos = (word - 1) * 24 + first - 1 + k
        bit = (value >> (width - 1 - k)) & 1
        w, b = divmod(pos, 24)
        stream[w] |= bit << (23 - b)


def _q(x: float, scale: float) -> int:
    return int(round(x / scale))


PI = math.pi


def _subframes(e: Ephemeris, iodc: int, tow_s: float) -> list[list[int]]:
    """Subframes 1-3 (data bits) of an ephemeris, IS-GPS-200 20.3.3.3 / 20.3.3.4."""
    out = []
    for sf in (1, 2, 3):
        s = [0] * 10
        _put(s, 1, 1, 8, 0x8B)
        _put(s, 2, 1, 17, int(tow_s // 6) + sf)
        _put(s, 2, 20, 3, sf)
        if sf == 1:
            _put(s, 3, 1, 10, e.week % 1024)
            _put(s, 3, 17, 6, e.health)
            _put(s, 3, 23, 2, iodc >> 8)
            _put(s, 7, 17, 8, _q(e.tgd, 2.0**-31))
            _put(s, 8, 1, 8, iodc & 0xFF)
            _put(s, 8, 9, 16, _q(e.toc, 16.0))
            _put(s, 9, 1, 8, _q(e.af2, 2.0**-55))
            _put(s, 9, 9, 16, _q(e.af1, 2.0**-43))
            _put(s, 10, 1, 22, _q(e.af0, 2.0**-31))
        elif sf == 2:
            _put(s, 3, 1, 8, e.iode)
            _put(s, 3, 9, 16, _q(e.crs, 2.0**-5))
            _put(s, 4, 1, 16, _q(e.delta_n / PI, 2.0**-43))
            _put(s, 4, 17, 32, _q(e.M0 / PI, 2.0**-31))
            _put(s, 6, 1, 16, _q(e.cuc, 2.0**-29))
            _put(s, 6, 17, 32, _q(e.e, 2.0**-33))
            _put(s, 8, 1, 16, _q(e.cus, 2.0**-29))
            _put(s, 8, 17, 32, _q(e.sqrtA, 2.0**-19))
            _put(s, 10, 1, 16, _q(e.toe, 16.0))
        else:
            _put(s, 3, 1, 16, _q(e.cic, 2.0**-29))
            _put(s, 3, 17, 32, _q(e.omega0 / PI, 2.0**-31))
            _put(s, 5, 1, 16, _q(e.cis, 2.0**-29))
            _put(s, 5, 17, 32, _q(e.i0 / PI, 2.0**-31))
            _put(s, 7, 1, 16, _q(e.crc, 2.0**-5))
            _put(s, 7, 17, 32, _q(e.omega / PI, 2.0**-31))
            _put(s, 9, 1, 24, _q(e.omega_dot / PI, 2.0**-43))
            _put(s, 10, 1, 8, e.iode)
            _put(s, 10, 9, 14, _q(e.idot / PI, 2.0**-43))
        out.append(s)
    return out


# real broadcast records of the GEONET file 07590920.05n (2005-04-02): G01 and G03
G01 = Ephemeris(
    prn=1, toe=525600.0, toc=525600.0, week=1316, sqrtA=5153.63647842, e=5.95761800651e-3,
    M0=2.87153499034, delta_n=4.02659638965e-9, omega0=-2.49318481774, i0=0.983391914449,
    omega=-1.65049681327, omega_dot=-7.88997134293e-9, idot=-8.5717856424e-12,
    cuc=-2.67662107944e-6, cus=4.17418777943e-6, crc=309.375, crs=-52.1875,
    cic=1.06170773506e-7, cis=-9.31322574615e-8, af0=3.96659597754e-4, af1=1.70530256582e-12,
    af2=0.0, tgd=-3.25962901115e-9, iode=140,
)
G03 = Ephemeris(
    prn=3, toe=518400.0, toc=518400.0, week=1316, sqrtA=5153.73074913, e=6.73579110298e-3,
    M0=2.47111681993, delta_n=5.37665245659e-9, omega0=0.535493192938, i0=0.927433799889,
    omega=0.603898968759, omega_dot=-8.27891621924e-9, idot=-1.52506354767e-10,
    cuc=1.01886689663e-6, cus=7.56420195103e-6, crc=215.875, crs=19.6875,
    cic=-1.00582838058e-7, cis=-6.51925802231e-8, af0=9.67308878899e-5,
    af1=3.06954461848e-12, af2=0.0, tgd=-4.19095158577e-9, iode=83,
)
IODC = {1: 396, 3: 595}


def _sfrbx_log(ephs: list[Ephemeris], prev: int = 0) -> bytes:
    out = bytearray()
    for e in ephs:
        for data in _subframes(e, IODC[e.prn], e.toe - 18.0):
            words, prev = _transmit(data, prev)
            out += pyubx2.UBXMessage(
                "RXM", "RXM-SFRBX", pyubx2.GET, gnssId=0, svId=e.prn, sigId=0, numWords=10,
                version=2, **{f"dwrd_{i + 1:02d}": w for i, w in enumerate(words)},
            ).serialize()
    return bytes(out)


# the LSB of each field (IS-GPS-200 tables 20-I and 20-III), radians for semicircles
LSB = {
    "af0": 2.0**-31, "af1": 2.0**-43, "af2": 2.0**-55, "tgd": 2.0**-31, "toc": 16.0,
    "crs": 2.0**-5, "crc": 2.0**-5, "delta_n": 2.0**-43 * PI, "M0": 2.0**-31 * PI,
    "cuc": 2.0**-29, "cus": 2.0**-29, "cic": 2.0**-29, "cis": 2.0**-29, "e": 2.0**-33,
    "sqrtA": 2.0**-19, "toe": 16.0, "omega0": 2.0**-31 * PI, "i0": 2.0**-31 * PI,
    "omega": 2.0**-31 * PI, "omega_dot": 2.0**-43 * PI, "idot": 2.0**-43 * PI,
}


def test_subframes_to_ephemeris(tmp_path: Path) -> None:
    """Encoded G01 and G03 come back within half an LSB of each field, and so do the orbits.

    A start state of the previous word with D30 = 1 makes the first words go out
    complemented, so both polarities are decoded.
    """
    path = tmp_path / "eph.ubx"
    path.write_bytes(_sfrbx_log([G01, G03], prev=1))
    raw = read_ubx(path, gps_week=1316)
    assert raw.message_counts == {"RXM-SFRBX": 6} and raw.n_bad_subframes == 0
    assert [e.prn for e in raw.ephemerides] == [1, 3]
    for got, want in zip(raw.ephemerides, (G01, G03), strict=True):
        assert (got.week, got.iode, got.health) == (1316, want.iode, 0)
        for name, lsb in LSB.items():
            assert abs(getattr(got, name) - getattr(want, name)) <= 0.5 * lsb, name
        # orbit: 2^-31 pi rad of M0 and OMEGA0 at 26 560 km is 4 cm, 2^-19 of sqrtA 1 cm
        t = want.toe + np.linspace(-7200.0, 7200.0, 9)
        a, b = satellite_states(got, want.prn, t), satellite_states(want, want.prn, t)
        assert np.abs(a.r_e - b.r_e).max() < 0.1
        assert np.abs(a.clock_bias_s - b.clock_bias_s).max() < 2.0**-31
    # the 10-bit week without a full week: the RAWX week of the log, or gps_week
    with pytest.raises(ValueError, match="pass `gps_week`"):
        read_ubx(path)
    assert read_ubx(path, gps_week=1316 + 1000).ephemerides[0].week == 1316 + 1024
    # an issue of data that does not match (subframe 3 of another upload) makes none
    other = dataclasses.replace(G01, iode=141)
    frames = _frames(_sfrbx_log([G01]))
    mixed = frames[0][1] + frames[1][1] + _frames(_sfrbx_log([other]))[2][1]
    path.write_bytes(mixed)
    assert read_ubx(path, gps_week=1316).ephemerides == ()


def test_subframe_arguments() -> None:
    with pytest.raises(ValueError, match="10 words"):
        decode_lnav_subframe([0] * 9)
    with pytest.raises(ValueError, match=r"`dwords\[2\]` to be a 32-bit"):
        decode_lnav_subframe([0, 0, -1] + [0] * 7)
    words, _ = _transmit([0x8A0000] + [0] * 9, 0)
    with pytest.raises(ValueError, match="preamble 0x8B"):
        decode_lnav_subframe(words)
    words, _ = _transmit([0x8B0000, 7 << 2] + [0] * 8, 0)
    with pytest.raises(ValueError, match="subframe ID 7"):
        decode_lnav_subframe(words)


# ---------------------------------------------------------------- bad logs

_REAL = RAWX.read_bytes()
_FRAMES = _frames(_REAL)


def _with(k: int, frame: bytes, fix: bool = True) -> bytes:
    frames = [f for _, f in _FRAMES]
    frames[k] = _fix_checksum(frame) if fix else frame
    return b"".join(frames)


def _patch(k: int, offset: int, new: bytes, fix: bool = True) -> bytes:
    f = bytearray(_FRAMES[k][1])
    f[6 + offset : 6 + offset + len(new)] = new
    return _with(k, bytes(f), fix)


def _at(k: int) -> str:
    return re.escape(f"UBX message {k} at byte offset {_FRAMES[k][0]}")


BAD_LOGS = [
    ("bad checksum", _patch(3, 40, b"\x00", fix=False), _at(3) + ": checksum"),
    ("truncated message", _REAL[:-100], _at(13) + ": truncated message .*announces 688"),
    ("truncated header", _REAL + b"\xb5\x62\x02", re.escape(f"UBX message 14 at byte offset "
                                                            f"{len(_REAL)}: truncated header")),
    ("wrong version", _patch(0, 13, b"\x02"), _at(0) + r" \(RXM-RAWX\): message version 2"),
    ("length vs numMeas", _patch(2, 11, b"\x16"), _at(2) + r".*numMeas = 22 needs 720"),
    ("garbage gnssId", _patch(1, 16 + 32 * 4 + 20, b"\x09"),
     _at(1) + r".*measurement 5: gnssId = 9"),
    ("garbage C/N0", _patch(1, 16 + 26, b"\x99"), _at(1) + r".*measurement 1: C/N0 = 153"),
    ("garbage time of week", _patch(4, 0, np.float64(7e5).tobytes()),
     _at(4) + r".*rcvTow = 700000 s is not a time of week"),
    ("garbage week", _patch(4, 8, (5).to_bytes(2, "little")), _at(4) + ".*week = 5"),
    ("garbage pseudorange", _patch(5, 16, np.float64(-1.0).tobytes()),
     _at(5) + r".*measurement 1: pseudorange -1 m flagged valid"),
    ("time goes back", b"".join(f for _, f in (_FRAMES[0], _FRAMES[2], _FRAMES[1])),
     re.escape(f"UBX message 2 at byte offset {len(_FRAMES[0][1]) + len(_FRAMES[2][1])}")
     + r": epoch week 2327 tow 223794 s goes back from the previous epoch \(message 1"),
    ("epoch repeats", _FRAMES[0][1] * 2, re.escape(f"UBX message 1 at byte offset "
                                                   f"{len(_FRAMES[0][1])}") + ".*repeats"),
    ("GPS subframe of 9 words",
     pyubx2.UBXMessage("RXM", "RXM-SFRBX", pyubx2.GET, gnssId=0, svId=5, numWords=9, version=2,
                       **{f"dwrd_{i:02d}": 0 for i in range(1, 10)}).serialize(),
     "UBX message 0 at byte offset 0 \\(RXM-SFRBX\\): a GPS L1 C/A subframe of 9 words"),
    ("SFRBX version", _fix_checksum(SFRBX.read_bytes()[:12] + b"\x07" + SFRBX.read_bytes()[13:]),
     "UBX message 0 at byte offset 0 \\(RXM-SFRBX\\): message version 7"),
]


@pytest.mark.parametrize(("what", "content", "match"), BAD_LOGS, ids=[b[0] for b in BAD_LOGS])
def test_bad_log(tmp_path: Path, what: str, content: bytes, match: str) -> None:
    path = tmp_path / "bad.ubx"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=re.escape(str(path)) + ": " + match):
        read_ubx(path)


def test_other_frames_skipped_and_counted(tmp_path: Path) -> None:
    nmea = b"$GNGGA,000000.00,,,,,0,00,99.99,,,,,,*56\r\n"
    rtcm = b"\xd3\x00\x02\x44\x00"  # header and 2 payload bytes, then its CRC-24Q
    rtcm += pyrtcm.calc_crc24q(rtcm).to_bytes(3, "big")
    bad_crc = rtcm[:-1] + bytes([rtcm[-1] ^ 1])  # not a frame: 8 bytes skipped
    other = pyubx2.UBXMessage("NAV", "NAV-CLOCK", pyubx2.GET, iTOW=1000, clkB=5).serialize()
    content = b"\x00\x01junk" + _FRAMES[0][1] + nmea + rtcm + other + bad_crc + _FRAMES[1][1]
    path = tmp_path / "mixed.ubx"
    path.write_bytes(content)
    raw = read_ubx(path)
    assert raw.message_counts == {"RXM-RAWX": 2, "NMEA": 1, "RTCM3": 1, "0x01-0x22": 1}
    assert raw.skipped_bytes == 6 + 8 and len(raw) == 2
    np.testing.assert_array_equal(raw.pseudorange_m, read_ubx(RAWX).pseudorange_m[:46])


def test_files_that_are_no_logs(tmp_path: Path) -> None:
    path = tmp_path / "empty.ubx"
    path.write_bytes(b"")
    with pytest.raises(ValueError, match="empty file"):
        read_ubx(path)
    path.write_bytes(b"$GPGGA,1*00\r\n" * 3)
    with pytest.raises(ValueError, match="no UBX message"):
        read_ubx(path)
    with pytest.raises(FileNotFoundError):
        read_ubx(tmp_path / "absent.ubx")
    with pytest.raises(ValueError, match="is a directory"):
        read_ubx(tmp_path)
    with pytest.raises(TypeError, match="`path`"):
        read_ubx(b"file.ubx")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="`gps_week`"):
        read_ubx(RAWX, gps_week=1316.0)  # type: ignore[arg-type]


def test_missing_pyubx2_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    real = ubx.importlib.import_module

    def fake(name: str, *args: object) -> object:
        if name == "pyubx2":
            raise ImportError("No module named 'pyubx2'")
        return real(name, *args)

    monkeypatch.setattr(ubx.importlib, "import_module", fake)
    with pytest.raises(ImportError, match=re.escape("pip install insgnss[ubx]")):
        read_ubx(RAWX)


# ---------------------------------------------------------------- damaged logs at random

_SEED = b"".join(f for _, f in _FRAMES[:4]) + _sfrbx_log([G01])


def test_damage_seed_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "seed.ubx"
    path.write_bytes(_SEED)
    raw = read_ubx(path, gps_week=2327)
    assert len(raw) == 4 and raw.message_counts == {"RXM-RAWX": 4, "RXM-SFRBX": 3}
    assert len(raw.ephemerides) == 1


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_damaged_log_refused_or_consistent(tmp_path: Path, data: st.DataObject) -> None:
    """Truncated, byte-flipped, spliced logs: a ValueError naming the file, or a result
    that keeps its invariants (no other exception, no warning)."""
    log = bytearray(_SEED)
    kind = data.draw(st.sampled_from(["truncate", "flip", "splice"]))
    if kind == "truncate":
        log = log[: data.draw(st.integers(1, len(log) - 1))]
    elif kind == "flip":
        for _ in range(data.draw(st.integers(1, 3))):
            i = data.draw(st.integers(0, len(log) - 1))
            log[i] = data.draw(st.integers(0, 255))
    else:
        i = data.draw(st.integers(0, len(log) - 1))
        j = data.draw(st.integers(i, len(log)))
        log = log[:i] + log[j:] if i else log[j:] or log
    path = tmp_path / "damaged.ubx"
    path.write_bytes(bytes(log))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            raw = read_ubx(path, gps_week=2327)
        except ValueError as exc:
            assert str(path) in str(exc)
            return
    assert np.all(np.diff(raw.t_gps) > 0)
    assert raw.epoch.size == raw.pseudorange_m.size == raw.pr_valid.size
    assert np.all((raw.epoch >= 0) & (raw.epoch < len(raw)))
    assert np.all(np.isnan(raw.pseudorange_m) | (raw.pseudorange_m > 0))
    for e in raw.ephemerides:
        assert isinstance(e, Ephemeris)
