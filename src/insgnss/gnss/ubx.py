"""u-blox raw measurements: UBX ``RXM-RAWX`` and ``RXM-SFRBX`` logs through pyubx2.

:func:`read_ubx` reads a binary UBX log (as a receiver or u-center records it,
NMEA and RTCM 3 frames in between allowed) into :class:`UbxRaw`: every
``RXM-RAWX`` measurement with its flags, one row per measurement, and the GPS
LNAV ephemerides decoded from the ``RXM-SFRBX`` subframes 1-3
(:class:`insgnss.gnss.satellites.Ephemeris`). Each measurement keeps its
signal (``sigId``, named by :func:`signal_name`); :meth:`UbxRaw.gps_signal`
lays one GPS signal (L1 C/A, L2 CL, L2 CM, L5 I, L5 Q) out on an epoch x
satellite grid, :meth:`UbxRaw.gps_l1` the L1 C/A one, and
:meth:`UbxRaw.to_observables` turns them into the
:class:`insgnss.gnss.observables.GnssObservables` that the single-point
solution and the tight coupling consume, with the L2C pseudoranges of a
dual-frequency receiver (u-blox F9) for the ionosphere-free combination.
:func:`decode_lnav_subframe` decodes one subframe.

pyubx2 is an optional dependency (``pip install insgnss[ubx]``), imported when a
file is read. The framing (sync characters, length, the 8-bit Fletcher
checksum of the UBX protocol) is checked here, so that a failure names the
message index and its byte offset; pyubx2 decodes the payloads.

Conventions
-----------
* ``rcvTow`` / ``week`` are the receiver's time tag: GPS time plus the receiver
  clock error (RINEX's "receiver time"). ``leapS`` (GPS - UTC) is reported with
  its validity flag.
* Signals (``sigId`` within each ``gnssId``, u-blox F9 interface description,
  "signal identifiers", as pyubx2 1.4 tabulates them): GPS 0 L1 C/A, 3 L2 CL,
  4 L2 CM, 6 L5 I, 7 L5 Q; SBAS 0 L1 C/A; Galileo 0 E1 C, 1 E1 B, 3 E5a I,
  4 E5a Q, 5 E5b I, 6 E5b Q, 8 E6 B, 9 E6 C; BeiDou 0 B1I D1, 1 B1I D2,
  2 B2I D1, 3 B2I D2, 4 B3I D1, 5 B1C pilot, 6 B1C data, 7 B2a pilot,
  8 B2a data, 10 B3I D2; QZSS 0 L1 C/A, 1 L1S, 4 L2 CM, 5 L2 CL, 8 L5 I,
  9 L5 Q, 12 L1C/B; GLONASS 0 L1 OF, 2 L2 OF; NavIC 0 L5 A. Every
  measurement is read whatever its signal; a pair not in this list keeps its
  numbers (``signal_name`` says "sigId n").
* L2C and the broadcast clock: the LNAV clock refers to the P(Y) codes' L1/L2
  ionosphere-free combination, so L1 C/A with L2C carries the inter-signal
  biases of those codes (CNAV's ISC_L1C/A and ISC_L2C, decimetres; not in LNAV,
  not applied).
* Doppler: u-blox reports it positive for an approaching satellite, as RINEX
  does, so the pseudorange rate is ``-wavelength * doppler_hz``.
* Carrier phase: in cycles, growing with the range (the RINEX sign), valid only
  where ``cp_valid``; ``half_cycle_valid`` false means the phase may still be
  off by half a cycle, ``half_cycle_subtracted`` that the receiver has
  corrected it by half a cycle.
* Standard deviations as the receiver estimates them: pseudorange
  ``0.01 * 2**n`` m, carrier phase ``0.004 * n`` cycles (NaN for n = 15,
  "invalid"), Doppler ``0.002 * 2**n`` Hz (u-blox M8/F9 interface descriptions,
  UBX-RXM-RAWX).
* Subframes: each of the ten 32-bit words holds a 30-bit GPS word right
  aligned (24 data bits, 6 parity bits) and in its two upper bits the last two
  parity bits D29*, D30* of the word before; the data bits are complemented
  where D30* is set and the parity is checked (IS-GPS-200 20.3.5.2, table
  20-XIV). Scale factors and bit positions: IS-GPS-200 20.3.3.3 (subframe 1,
  table 20-I) and 20.3.3.4 (subframes 2 and 3, table 20-III); angles in
  semicircles are converted to radians. A subframe whose parity, preamble or
  subframe ID fails is counted in ``UbxRaw.n_bad_subframes`` and skipped (a
  radio error, not a file error). An ephemeris is formed when subframes 1, 2
  and 3 of one satellite agree on their issue of data (IODC's low 8 bits =
  IODE of subframes 2 and 3); the 10-bit week number is resolved with the
  week of the log's ``RXM-RAWX`` epochs (or ``gps_week``).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._text import PathLike, read_bytes
from .._validate import as_array, num, readonly
from .observables import GnssObservables
from .satellites import L1_HZ, L1_WAVELENGTH, L2_HZ, L5_HZ, Ephemeris
from .time import SECONDS_PER_WEEK

__all__ = [
    "GNSS_IDS",
    "GPS_SIGNALS",
    "signal_name",
    "UbxRaw",
    "GpsL1Epochs",
    "LnavSubframe",
    "read_ubx",
    "decode_lnav_subframe",
]


#: u-blox ``gnssId`` of each system (UBX protocol, "GNSS identifiers").
GNSS_IDS = {"GPS": 0, "SBAS": 1, "Galileo": 2, "BeiDou": 3, "IMES": 4, "QZSS": 5,
            "GLONASS": 6, "NavIC": 7}


#: u-blox ``sigId`` and carrier frequency [Hz] of each GPS signal.
GPS_SIGNALS: dict[str, tuple[int, float]] = {
    "L1C/A": (0, L1_HZ), "L2CL": (3, L2_HZ), "L2CM": (4, L2_HZ), "L5I": (6, L5_HZ),
    "L5Q": (7, L5_HZ),
}

# (gnssId, sigId) -> signal (see the module notes)
_SIGNALS: dict[tuple[int, int], str] = {
    (0, 0): "L1C/A", (0, 3): "L2CL", (0, 4): "L2CM", (0, 6): "L5I", (0, 7): "L5Q",
    (1, 0): "L1C/A",
    (2, 0): "E1C", (2, 1): "E1B", (2, 3): "E5aI", (2, 4): "E5aQ", (2, 5): "E5bI",
    (2, 6): "E5bQ", (2, 8): "E6B", (2, 9): "E6C",
    (3, 0): "B1I D1", (3, 1): "B1I D2", (3, 2): "B2I D1", (3, 3): "B2I D2", (3, 4): "B3I D1",
    (3, 5): "B1C pilot", (3, 6): "B1C data", (3, 7): "B2a pilot", (3, 8): "B2a data",
    (3, 10): "B3I D2",
    (5, 0): "L1C/A", (5, 1): "L1S", (5, 4): "L2CM", (5, 5): "L2CL", (5, 8): "L5I",
    (5, 9): "L5Q", (5, 12): "L1C/B",
    (6, 0): "L1OF", (6, 2): "L2OF",
    (7, 0): "L5A",
}


def signal_name(gnss_id: int, sig_id: int) -> str:
    """The name of a u-blox (gnssId, sigId) pair, e.g. ``"GPS L2CL"``.

    Parameters
    ----------
    gnss_id, sig_id : int
        As in ``RXM-RAWX`` (:data:`GNSS_IDS`; the signal within the system).

    Returns
    -------
    str
        System and signal; ``"<system> sigId <n>"`` for a pair not in the
        u-blox table (module notes), ``"gnssId <g> sigId <n>"`` for an unknown
        system.

    Examples
    --------
    >>> signal_name(0, 3), signal_name(2, 5), signal_name(0, 9)
    ('GPS L2CL', 'Galileo E5bI', 'GPS sigId 9')
    """
    systems = {v: k for k, v in GNSS_IDS.items()}
    g, sig = int(gnss_id), int(sig_id)
    system = systems.get(g, f"gnssId {g}")
    return f"{system} {_SIGNALS.get((g, sig), f'sigId {sig}')}"


_SYNC = b"\xb5\x62"
_RXM = 0x02
_RAWX = 0x15
_SFRBX = 0x13


@dataclass(frozen=True, repr=False)
class UbxRaw:
    """The raw measurements and broadcast ephemerides of a UBX log.

    Epoch arrays have shape (n,), one entry per ``RXM-RAWX`` message;
    measurement arrays have shape (k,), one entry per measurement of all
    epochs, in file order.

    Attributes
    ----------
    name : str
        The file read.
    week : ndarray of int, shape (n,)
        GPS week of the receiver time tag.
    rcv_tow : ndarray, shape (n,)
        Receiver time tag, seconds of week [s] (GPS time plus the receiver
        clock error).
    leap_s : ndarray of int, shape (n,)
        GPS - UTC leap seconds [s] as the receiver reports them.
    leap_s_valid : ndarray of bool, shape (n,)
        Whether ``leap_s`` is known (``recStat`` bit 0).
    clock_reset : ndarray of bool, shape (n,)
        ``recStat`` bit 1: the receiver clock was reset (a jump in the time tag
        and in every pseudorange).
    epoch : ndarray of int, shape (k,)
        Index into the epoch arrays of each measurement.
    gnss_id, sv_id, sig_id, freq_id : ndarray of int, shape (k,)
        u-blox system (:data:`GNSS_IDS`), satellite number in the system,
        signal (0 = GPS L1 C/A, 3 = L2 CL, 4 = L2 CM, ...: :func:`signal_name`)
        and GLONASS frequency slot + 7.
    pseudorange_m : ndarray, shape (k,)
        Pseudorange [m]; NaN where the receiver flags it invalid.
    carrier_phase_cycles : ndarray, shape (k,)
        Carrier phase [cycles]; NaN where not valid.
    doppler_hz : ndarray, shape (k,)
        Doppler [Hz], positive for an approaching satellite.
    cn0_dbhz : ndarray, shape (k,)
        Carrier-to-noise density [dB-Hz].
    lock_time_s : ndarray, shape (k,)
        Carrier phase lock time [s] (saturates at 64.5 s).
    pr_std_m, cp_std_cycles, doppler_std_hz : ndarray, shape (k,)
        The receiver's standard deviation estimates (see the module notes).
    pr_valid, cp_valid, half_cycle_valid, half_cycle_subtracted : ndarray of bool, shape (k,)
        The ``trkStat`` flags.
    ephemerides : tuple of Ephemeris
        GPS LNAV ephemerides decoded from ``RXM-SFRBX``, in the order they
        were completed (one per satellite and issue of data).
    n_bad_subframes : int
        GPS L1 C/A subframes skipped for a failed parity, preamble or ID.
    message_counts : dict of str to int
        Messages read, by kind (``"RXM-RAWX"``, ``"RXM-SFRBX"``, other UBX
        class/id pairs as ``"0x01-0x07"``, ``"NMEA"``, ``"RTCM3"``).
    skipped_bytes : int
        Bytes outside any recognised frame (skipped).
    """

    name: str
    week: NDArray[np.int64]
    rcv_tow: NDArray[np.float64]
    leap_s: NDArray[np.int64]
    leap_s_valid: NDArray[np.bool_]
    clock_reset: NDArray[np.bool_]
    epoch: NDArray[np.int64]
    gnss_id: NDArray[np.int64]
    sv_id: NDArray[np.int64]
    sig_id: NDArray[np.int64]
    freq_id: NDArray[np.int64]
    pseudorange_m: NDArray[np.float64]
    carrier_phase_cycles: NDArray[np.float64]
    doppler_hz: NDArray[np.float64]
    cn0_dbhz: NDArray[np.float64]
    lock_time_s: NDArray[np.float64]
    pr_std_m: NDArray[np.float64]
    cp_std_cycles: NDArray[np.float64]
    doppler_std_hz: NDArray[np.float64]
    pr_valid: NDArray[np.bool_]
    cp_valid: NDArray[np.bool_]
    half_cycle_valid: NDArray[np.bool_]
    half_cycle_subtracted: NDArray[np.bool_]
    ephemerides: tuple[Ephemeris, ...]
    n_bad_subframes: int
    message_counts: dict[str, int] = field(default_factory=dict)
    skipped_bytes: int = 0

    def __len__(self) -> int:
        return int(self.rcv_tow.size)

    def __repr__(self) -> str:
        systems = sorted({k for k, v in GNSS_IDS.items() if np.any(self.gnss_id == v)})
        when = (f"GPS week {int(self.week[0])} tow {num(self.rcv_tow[0])}-"
                f"{num(self.rcv_tow[-1])} s" if len(self) else "no epochs")
        return (f"UbxRaw({self.name!r}, {len(self)} RAWX epochs, {when}, "
                f"{self.epoch.size} measurements ({', '.join(systems) or 'none'}), "
                f"{len(self.ephemerides)} GPS ephemerides)")

    @property
    def t_gps(self) -> NDArray[np.float64]:
        """Continuous receiver time [s since the GPS epoch], shape (n,)."""
        return self.week * SECONDS_PER_WEEK + self.rcv_tow

    def signal_counts(self) -> dict[str, int]:
        """Measurements of each signal in the log, by :func:`signal_name`."""
        pairs, counts = np.unique(np.stack([self.gnss_id, self.sig_id], axis=1), axis=0,
                                  return_counts=True) if self.epoch.size else ((), ())
        return {signal_name(g, s): int(c) for (g, s), c in zip(pairs, counts, strict=True)}

    def gps_signal(self, signal: str = "L1C/A") -> GpsL1Epochs:
        """The measurements of one GPS signal on an epoch x satellite grid (NaN where absent).

        Parameters
        ----------
        signal : {"L1C/A", "L2CL", "L2CM", "L5I", "L5Q"}
            The signal (:data:`GPS_SIGNALS`).

        Returns
        -------
        GpsL1Epochs
            One column per PRN that has the signal, ``signal`` set.

        Raises
        ------
        ValueError
            A signal that is not one of those listed.
        """
        if signal not in GPS_SIGNALS:
            raise ValueError(f"Expected `signal` one of {list(GPS_SIGNALS)}, got {signal!r}")
        sel = (self.gnss_id == GNSS_IDS["GPS"]) & (self.sig_id == GPS_SIGNALS[signal][0])
        prn = np.unique(self.sv_id[sel])
        n, m = len(self), prn.size
        row, col = self.epoch[sel], np.searchsorted(prn, self.sv_id[sel])

        def grid(values: NDArray, fill: float | bool = np.nan) -> NDArray:
            out = np.full((n, m), fill, dtype=values.dtype)
            out[row, col] = values[sel]
            return readonly(out)

        return GpsL1Epochs(
            week=self.week, rcv_tow=self.rcv_tow, prn=readonly(prn.astype(np.int64)),
            pseudorange_m=grid(self.pseudorange_m),
            carrier_phase_cycles=grid(self.carrier_phase_cycles),
            doppler_hz=grid(self.doppler_hz), cn0_dbhz=grid(self.cn0_dbhz),
            lock_time_s=grid(self.lock_time_s), pr_std_m=grid(self.pr_std_m),
            doppler_std_hz=grid(self.doppler_std_hz),
            half_cycle_valid=grid(self.half_cycle_valid, False), signal=signal,
        )

    def gps_l1(self) -> GpsL1Epochs:
        """The GPS L1 C/A measurements on an epoch x satellite grid (NaN where absent)."""
        return self.gps_signal("L1C/A")

    def to_observables(
        self,
        *,
        t: ArrayLike | None = None,
        sigma_pr_m: float | None = None,
        sigma_rr_mps: float | None = None,
        l2_signal: str | None = None,
    ) -> GnssObservables:
        """GPS L1 C/A pseudoranges and range rates as :class:`GnssObservables`.

        With ``l2_signal`` the L2C pseudoranges of the same epochs and
        satellites fill ``pseudorange_l2_m`` for the ionosphere-free
        combination (``single_point(..., ionosphere="iono-free")``,
        ``build_measurements(..., ionosphere="iono-free")``).

        Parameters
        ----------
        t : array_like, shape (n,), optional
            Epoch times on the filter's time axis [s]; default the continuous
            receiver time tags :attr:`t_gps`.
        sigma_pr_m : float, optional
            Pseudorange standard deviation [m] for every observation; default
            the receiver's own estimate ``pr_std_m``.
        sigma_rr_mps : float, optional
            Range-rate standard deviation [m/s]; default the receiver's
            Doppler estimate times the L1 wavelength.
        l2_signal : {"L2CL", "L2CM", "L2C"}, optional
            The L2 pseudorange to add: the CL (pilot) or CM (data) code, or
            ``"L2C"``: CL where tracked, else CM. Default: none (single
            frequency, ``pseudorange_l2_m`` None).

        Returns
        -------
        GnssObservables
            ``tow`` = receiver time tags (``time_tag="receiver"``: GPS time
            plus the receiver clock error, as in RINEX), ``range_rate_mps`` =
            ``-L1_WAVELENGTH * doppler_hz``; NaN where a satellite was not
            tracked or its pseudorange is flagged invalid (its range rate too).

        Raises
        ------
        ValueError
            No epochs, a non-positive sigma, ``t`` of the wrong shape or not
            increasing, an ``l2_signal`` not listed, or one of which the log
            holds no measurement.
        """
        if len(self) == 0:
            raise ValueError(f"{self.name}: no RXM-RAWX epochs to make observables of")
        if l2_signal not in (None, "L2CL", "L2CM", "L2C"):
            raise ValueError(f"Expected `l2_signal` None, 'L2CL', 'L2CM' or 'L2C', got "
                             f"{l2_signal!r}")
        g = self.gps_l1()
        pr_l2 = None if l2_signal is None else self._l2_on(g.prn, l2_signal)
        pr = g.pseudorange_m
        rr = np.where(np.isfinite(pr), -L1_WAVELENGTH * g.doppler_hz, np.nan)
        spr = np.where(np.isfinite(pr), g.pr_std_m, np.nan)
        srr = np.where(np.isfinite(rr), L1_WAVELENGTH * g.doppler_std_hz, np.nan)
        for arg, value in (("sigma_pr_m", sigma_pr_m), ("sigma_rr_mps", sigma_rr_mps)):
            if value is not None and not (isinstance(value, (int, float))
                                          and math.isfinite(value) and value > 0.0):
                raise ValueError(f"Expected `{arg}` to be a positive number, got {value!r}")
        if sigma_pr_m is not None:
            spr = np.where(np.isfinite(pr), float(sigma_pr_m), np.nan)
        if sigma_rr_mps is not None:
            srr = np.where(np.isfinite(rr), float(sigma_rr_mps), np.nan)
        return GnssObservables(
            t=self.t_gps if t is None else as_array(t, "t", (None,)), tow=self.rcv_tow,
            prn=g.prn, pseudorange_m=pr, range_rate_mps=rr, sigma_pr_m=spr, sigma_rr_mps=srr,
            cn0_dbhz=g.cn0_dbhz, pseudorange_l2_m=pr_l2, time_tag="receiver",
        )

    def _l2_on(self, prn: NDArray[np.int64], l2_signal: str) -> NDArray[np.float64]:
        """L2C pseudoranges on the epochs and PRN columns ``prn`` (NaN where absent)."""
        out = np.full((len(self), prn.size), np.nan)
        for signal in ("L2CM", "L2CL") if l2_signal == "L2C" else (l2_signal,):
            g = self.gps_signal(signal)  # CL last: it wins where both are tracked
            have = np.isin(g.prn, prn)
            cols = np.searchsorted(prn, g.prn[have])
            vals = g.pseudorange_m[:, have]
            sub = out[:, cols]
            out[:, cols] = np.where(np.isfinite(vals), vals, sub)
        if not np.isfinite(out).any():
            raise ValueError(f"{self.name}: no GPS {l2_signal} pseudorange of an L1 C/A "
                             f"satellite in the log (signals: {self.signal_counts()})")
        return out


@dataclass(frozen=True)
class GpsL1Epochs:
    """GPS L1 C/A measurements of a UBX log, one row per epoch, one column per PRN.

    Attributes
    ----------
    week : ndarray of int, shape (n,)
        GPS week of the receiver time tag.
    rcv_tow : ndarray, shape (n,)
        Receiver time tag, seconds of week [s].
    prn : ndarray of int, shape (m,)
        PRNs of the columns, ascending.
    pseudorange_m, carrier_phase_cycles, doppler_hz, cn0_dbhz, lock_time_s : ndarray, shape (n, m)
        As in :class:`UbxRaw`; NaN where absent or invalid.
    pr_std_m, doppler_std_hz : ndarray, shape (n, m)
        The receiver's standard deviation estimates [m], [Hz].
    half_cycle_valid : ndarray of bool, shape (n, m)
        Whether the half-cycle ambiguity of the phase is resolved.
    signal : str
        The GPS signal of the grid (:data:`GPS_SIGNALS`; the class serves
        every GPS signal despite its name).
    """

    week: NDArray[np.int64]
    rcv_tow: NDArray[np.float64]
    prn: NDArray[np.int64]
    pseudorange_m: NDArray[np.float64]
    carrier_phase_cycles: NDArray[np.float64]
    doppler_hz: NDArray[np.float64]
    cn0_dbhz: NDArray[np.float64]
    lock_time_s: NDArray[np.float64]
    pr_std_m: NDArray[np.float64]
    doppler_std_hz: NDArray[np.float64]
    half_cycle_valid: NDArray[np.bool_]
    signal: str = "L1C/A"


@dataclass(frozen=True)
class LnavSubframe:
    """One decoded GPS LNAV subframe.

    Attributes
    ----------
    subframe_id : int
        1-5 (HOW bits 20-22).
    tow_s : float
        The HOW's time-of-week count times 6 s: GPS time of the start of the
        next subframe [s of week].
    values : dict of str to float
        The scaled parameters of subframes 1-3 in SI units and radians, named
        as the fields of :class:`Ephemeris` (subframe 1: ``week_mod_1024``,
        ``ura_index``, ``health``, ``iodc``, ``tgd``, ``toc``, ``af2``, ``af1``,
        ``af0``; subframe 2: ``iode``, ``crs``, ``delta_n``, ``M0``, ``cuc``,
        ``e``, ``cus``, ``sqrtA``, ``toe``, ``fit_interval_flag``; subframe 3:
        ``cic``, ``omega0``, ``cis``, ``i0``, ``crc``, ``omega``, ``omega_dot``,
        ``iode``, ``idot``); empty for subframes 4 and 5.
    """

    subframe_id: int
    tow_s: float
    values: dict[str, float]


# IS-GPS-200 tables 20-I and 20-III: name, word, first bit (1 = MSB of the word's 24
# data bits), width, signed, scale (powers of two; semicircles -> radians by pi).
# Fields that continue into the next word are contiguous in the data-bit stream.
_PI = math.pi
_FIELDS: dict[int, tuple[tuple[str, int, int, int, bool, float], ...]] = {
    1: (
        ("week_mod_1024", 3, 1, 10, False, 1.0),
        ("ura_index", 3, 13, 4, False, 1.0),
        ("health", 3, 17, 6, False, 1.0),
        ("tgd", 7, 17, 8, True, 2.0**-31),
        ("toc", 8, 9, 16, False, 2.0**4),
        ("af2", 9, 1, 8, True, 2.0**-55),
        ("af1", 9, 9, 16, True, 2.0**-43),
        ("af0", 10, 1, 22, True, 2.0**-31),
    ),
    2: (
        ("iode", 3, 1, 8, False, 1.0),
        ("crs", 3, 9, 16, True, 2.0**-5),
        ("delta_n", 4, 1, 16, True, 2.0**-43 * _PI),
        ("M0", 4, 17, 32, True, 2.0**-31 * _PI),
        ("cuc", 6, 1, 16, True, 2.0**-29),
        ("e", 6, 17, 32, False, 2.0**-33),
        ("cus", 8, 1, 16, True, 2.0**-29),
        ("sqrtA", 8, 17, 32, False, 2.0**-19),
        ("toe", 10, 1, 16, False, 2.0**4),
        ("fit_interval_flag", 10, 17, 1, False, 1.0),
    ),
    3: (
        ("cic", 3, 1, 16, True, 2.0**-29),
        ("omega0", 3, 17, 32, True, 2.0**-31 * _PI),
        ("cis", 5, 1, 16, True, 2.0**-29),
        ("i0", 5, 17, 32, True, 2.0**-31 * _PI),
        ("crc", 7, 1, 16, True, 2.0**-5),
        ("omega", 7, 17, 32, True, 2.0**-31 * _PI),
        ("omega_dot", 9, 1, 24, True, 2.0**-43 * _PI),
        ("iode", 10, 1, 8, False, 1.0),
        ("idot", 10, 9, 14, True, 2.0**-43 * _PI),
    ),
}


# IS-GPS-200 table 20-XIV: (D29* or D30*, data bits d1..d24 summed) for D25..D30
_PARITY = (
    (29, (1, 2, 3, 5, 6, 10, 11, 12, 13, 14, 17, 18, 20, 23)),
    (30, (2, 3, 4, 6, 7, 11, 12, 13, 14, 15, 18, 19, 21, 24)),
    (29, (1, 3, 4, 5, 7, 8, 12, 13, 14, 15, 16, 19, 20, 22)),
    (30, (2, 4, 5, 6, 8, 9, 13, 14, 15, 16, 17, 20, 21, 23)),
    (30, (1, 3, 5, 6, 7, 9, 10, 14, 15, 16, 17, 18, 21, 22, 24)),
    (29, (3, 5, 6, 8, 9, 10, 11, 13, 15, 19, 22, 23, 24)),
)
_PARITY_MASKS = tuple((star, sum(1 << (24 - b) for b in bits)) for star, bits in _PARITY)


def _word_data(dword: int) -> tuple[int, bool]:
    """The 24 source data bits of a u-blox SFRBX word and whether its parity holds."""
    d29s, d30s = (dword >> 31) & 1, (dword >> 30) & 1
    word = dword & 0x3FFFFFFF
    data = (word >> 6) ^ (0xFFFFFF if d30s else 0)
    parity = 0
    for star, mask in _PARITY_MASKS:
        bit = (d29s if star == 29 else d30s) ^ (bin(data & mask).count("1") & 1)
        parity = (parity << 1) | bit
    return data, parity == (word & 0x3F)


def decode_lnav_subframe(dwords: Sequence[int]) -> LnavSubframe:
    """Decode one GPS LNAV subframe from the ten words of a u-blox ``RXM-SFRBX``.

    Parameters
    ----------
    dwords : sequence of 10 int
        The ``dwrd`` fields of the message (30-bit GPS words right aligned,
        D29*/D30* of the previous word in bits 31-30).

    Returns
    -------
    LnavSubframe

    Raises
    ------
    ValueError
        Not ten words, a word that is not a 32-bit unsigned integer, a failed
        parity check (naming the word), a telemetry word without the preamble
        0x8B, a subframe ID outside 1-5.

    Examples
    --------
    A subframe 1 with every parameter zero but the week number (80) and
    ``toc`` (16 s), its parity computed as a satellite would:

    >>> def word(data, prev=0):
    ...     d29, d30 = (prev >> 1) & 1, prev & 1
    ...     par = 0
    ...     for star, bits in ((29, (1, 2, 3, 5, 6, 10, 11, 12, 13, 14, 17, 18, 20, 23)),
    ...                        (30, (2, 3, 4, 6, 7, 11, 12, 13, 14, 15, 18, 19, 21, 24)),
    ...                        (29, (1, 3, 4, 5, 7, 8, 12, 13, 14, 15, 16, 19, 20, 22)),
    ...                        (30, (2, 4, 5, 6, 8, 9, 13, 14, 15, 16, 17, 20, 21, 23)),
    ...                        (30, (1, 3, 5, 6, 7, 9, 10, 14, 15, 16, 17, 18, 21, 22, 24)),
    ...                        (29, (3, 5, 6, 8, 9, 10, 11, 13, 15, 19, 22, 23, 24))):
    ...         p = d29 if star == 29 else d30
    ...         for b in bits:
    ...             p ^= (data >> (24 - b)) & 1
    ...         par = (par << 1) | p
    ...     w = ((data ^ (0xFFFFFF * d30)) << 6) | par
    ...     return (d29 << 31) | (d30 << 30) | w
    >>> data = [0x8B0000, 1 << 2, 80 << 14, 0, 0, 0, 0, 1, 0, 0]  # TLM, HOW (ID 1), WN ...
    >>> words, prev = [], 0
    >>> for d in data:
    ...     words.append(word(d, prev))
    ...     prev = words[-1] & 3
    >>> sf = decode_lnav_subframe(words)
    >>> sf.subframe_id, sf.values["week_mod_1024"], sf.values["toc"]
    (1, 80.0, 16.0)
    """
    words = list(dwords)
    if len(words) != 10:
        raise ValueError(f"Expected `dwords` to hold the 10 words of a subframe, got "
                         f"{len(words)}")
    stream = 0
    for k, w in enumerate(words):
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 0 <= w < 2**32:
            raise ValueError(f"Expected `dwords[{k}]` to be a 32-bit unsigned integer, got "
                             f"{w!r}")
        data, ok = _word_data(int(w))
        if not ok:
            raise ValueError(f"GPS subframe word {k + 1} fails its parity check "
                             "(IS-GPS-200 table 20-XIV)")
        stream = (stream << 24) | data

    def bits(word: int, first: int, width: int, signed: bool = False) -> int:
        shift = 240 - ((word - 1) * 24 + first - 1) - width
        v = (stream >> shift) & ((1 << width) - 1)
        return v - (1 << width) if signed and v >> (width - 1) else v

    if bits(1, 1, 8) != 0x8B:
        raise ValueError(f"GPS subframe TLM word without the preamble 0x8B (got "
                         f"{bits(1, 1, 8):#04x})")
    sf_id = bits(2, 20, 3)
    if not 1 <= sf_id <= 5:
        raise ValueError(f"GPS subframe ID {sf_id} in the HOW word, expected 1-5")
    values = {name: bits(w, b, n, s) * scale for name, w, b, n, s, scale in _FIELDS.get(sf_id, ())}
    if sf_id == 1:
        values["iodc"] = float((bits(3, 23, 2) << 8) | bits(8, 1, 8))
    return LnavSubframe(subframe_id=sf_id, tow_s=bits(2, 1, 17) * 6.0, values=values)


def _ephemeris(prn: int, sf: dict[int, LnavSubframe], week_ref: int) -> Ephemeris | None:
    """An Ephemeris from subframes 1-3 of one issue of data, else None."""
    s1, s2, s3 = sf[1].values, sf[2].values, sf[3].values
    if not (s2["iode"] == s3["iode"] == int(s1["iodc"]) % 256):
        return None
    wn = int(s1["week_mod_1024"])
    week = wn + 1024 * round((week_ref - wn) / 1024)
    # WN is the week of transmission; toe may lie across the week boundary from it
    dt = s2["toe"] - sf[2].tow_s
    week += 1 if dt < -SECONDS_PER_WEEK / 2 else (-1 if dt > SECONDS_PER_WEEK / 2 else 0)
    keys = ("sqrtA", "e", "M0", "delta_n", "cuc", "cus", "crs")
    return Ephemeris(
        prn=prn, toe=s2["toe"], toc=s1["toc"], week=week,
        omega0=s3["omega0"], i0=s3["i0"], omega=s3["omega"], omega_dot=s3["omega_dot"],
        idot=s3["idot"], cic=s3["cic"], cis=s3["cis"], crc=s3["crc"],
        af0=s1["af0"], af1=s1["af1"], af2=s1["af2"], tgd=s1["tgd"], health=int(s1["health"]),
        iode=int(s2["iode"]), **{k: s2[k] for k in keys},
    )


def _pyubx2() -> Any:
    try:
        return importlib.import_module("pyubx2")
    except ImportError:
        raise ImportError(
            "reading UBX files needs the optional dependency pyubx2: "
            "pip install insgnss[ubx] (or pip install pyubx2)"
        ) from None


def _crc24q_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 16
        for _ in range(8):
            crc <<= 1
            if crc & 0x1000000:
                crc ^= 0x1864CFB  # the CRC-24Q polynomial of RTCM 10403
        table.append(crc & 0xFFFFFF)
    return tuple(table)


_CRC24Q = _crc24q_table()


def _rtcm3_end(data: bytes, pos: int) -> int:
    """End of the RTCM 3 frame starting at ``pos`` (its CRC-24Q checked), else 0."""
    if data[pos] != 0xD3 or pos + 6 > len(data) or data[pos + 1] & 0xFC:
        return 0
    end = pos + 6 + (int.from_bytes(data[pos + 1 : pos + 3], "big") & 0x3FF)
    if end > len(data):
        return 0
    crc = 0
    for b in data[pos : end - 3]:
        crc = ((crc << 8) & 0xFFFFFF) ^ _CRC24Q[(crc >> 16) ^ b]
    return end if crc == int.from_bytes(data[end - 3 : end], "big") else 0


def _checksum(frame: bytes) -> bytes:
    """The UBX 8-bit Fletcher checksum of class, id, length and payload."""
    b = np.frombuffer(frame, dtype=np.uint8).astype(np.int64)
    ck_a = int(b.sum()) & 0xFF
    ck_b = int(np.sum(b * np.arange(b.size, 0, -1))) & 0xFF
    return bytes((ck_a, ck_b))


def read_ubx(path: PathLike, *, gps_week: int | None = None) -> UbxRaw:
    """Read the ``RXM-RAWX`` measurements and ``RXM-SFRBX`` ephemerides of a UBX log.

    Parameters
    ----------
    path : str or os.PathLike
        The binary log (``*.ubx``). Other UBX messages, NMEA sentences and
        RTCM 3 frames are skipped and counted.
    gps_week : int, optional
        Full GPS week near the log, to resolve the 10-bit week number of the
        subframes; default the week of the first ``RXM-RAWX`` epoch. Needed
        when a log has complete ephemerides but no ``RXM-RAWX``.

    Returns
    -------
    UbxRaw

    Raises
    ------
    ImportError
        pyubx2 is not installed (``pip install insgnss[ubx]``).
    ValueError
        Naming the file, the message index (0-based, among the UBX messages)
        and its byte offset: a message cut short by the end of the file, a
        checksum that does not match, an ``RXM-RAWX`` or ``RXM-SFRBX`` whose
        length disagrees with its count of measurements or words, an unknown
        message version, a field outside its range (week, time of week,
        ``gnssId``, a pseudorange that is not finite and positive where flagged
        valid, C/N0 above 63 dB-Hz), an epoch that repeats or goes back in time.
        Naming the file: an empty file, no UBX message at all, ephemerides
        without a week to resolve them.
    FileNotFoundError
        The file does not exist; the exception is also a ``ValueError``.
    TypeError
        ``path`` is not a str or os.PathLike, ``gps_week`` not an int.

    Examples
    --------
    >>> from pathlib import Path
    >>> import insgnss
    >>> tests = Path(insgnss.__file__).parents[2] / "tests"  # a source checkout
    >>> log = read_ubx(tests / "data/ubx/pyubx2_rxm_rawx.ubx")
    >>> len(log), log.gps_l1().prn.tolist()
    (14, [6, 7, 11, 29])
    """
    pyubx2 = _pyubx2()
    if gps_week is not None and (isinstance(gps_week, bool) or not isinstance(gps_week, int)
                                 or gps_week < 0):
        raise TypeError(f"Expected `gps_week` to be a non-negative int, got {gps_week!r}")
    name, data = read_bytes(path)
    if not data:
        raise ValueError(f"{name}: empty file, expected UBX messages")

    counts: dict[str, int] = {}
    epochs: list[tuple[int, float, int, bool, bool]] = []
    meas: list[tuple] = []
    subframes: list[tuple[int, list[int], int, int]] = []  # (svId, words, index, offset)
    skipped = 0
    index = 0
    pos = 0
    t_prev, where_prev = -math.inf, ""
    size = len(data)
    while pos < size:
        if data[pos : pos + 2] == _SYNC:
            where = f"{name}: UBX message {index} at byte offset {pos}"
            if pos + 6 > size:
                raise ValueError(f"{where}: truncated header ({size - pos} of 6 bytes before "
                                 "the end of the file)")
            cls, mid = data[pos + 2], data[pos + 3]
            length = int.from_bytes(data[pos + 4 : pos + 6], "little")
            end = pos + 8 + length
            if end > size:
                raise ValueError(f"{where}: truncated message (class {cls:#04x} id {mid:#04x} "
                                 f"announces {length} payload bytes, the file ends after "
                                 f"{max(size - pos - 6, 0)} bytes)")
            ck = _checksum(data[pos + 2 : pos + 6 + length])
            if ck != data[end - 2 : end]:
                raise ValueError(f"{where}: checksum {data[end - 2:end].hex()} does not match "
                                 f"the content ({ck.hex()}; a corrupted message)")
            frame = data[pos:end]
            payload = frame[6:-2]
            if cls == _RXM and mid == _RAWX:
                key = "RXM-RAWX"
                ep, ms = _rawx(pyubx2, frame, payload, where, len(epochs))
                t = ep[0] * SECONDS_PER_WEEK + ep[1]
                if not t > t_prev:
                    word = "repeats" if t == t_prev else "goes back from"
                    raise ValueError(f"{where}: epoch week {ep[0]} tow {num(ep[1])} s {word} "
                                     f"the previous epoch ({where_prev})")
                t_prev, where_prev = t, f"message {index} at byte offset {pos}"
                epochs.append(ep)
                meas.extend(ms)
            elif cls == _RXM and mid == _SFRBX:
                key = "RXM-SFRBX"
                sub = _sfrbx(pyubx2, frame, payload, where)
                if sub is not None:
                    subframes.append((sub[0], sub[1], index, pos))
            else:
                key = f"{cls:#04x}-{mid:#04x}"
            counts[key] = counts.get(key, 0) + 1
            index += 1
            pos = end
        elif data[pos] == 0x24:  # '$': an NMEA sentence up to its line feed
            nl = data.find(b"\n", pos)
            pos = size if nl < 0 else nl + 1
            counts["NMEA"] = counts.get("NMEA", 0) + 1
        elif (end := _rtcm3_end(data, pos)) > 0:
            pos = end
            counts["RTCM3"] = counts.get("RTCM3", 0) + 1
        else:  # skip to the next byte that may start a frame
            nxt = [k for k in (data.find(m, pos + 1) for m in (_SYNC, b"$", b"\xd3")) if k > 0]
            nxt_pos = min(nxt) if nxt else size
            skipped += nxt_pos - pos
            pos = nxt_pos
    if index == 0:
        raise ValueError(f"{name}: no UBX message (sync characters 0xB5 0x62) in "
                         f"{size} bytes")

    week_ref = gps_week if gps_week is not None else (epochs[0][0] if epochs else None)
    ephs: list[Ephemeris] = []
    seen: set[tuple[int, int, float, float]] = set()
    latest: dict[int, dict[int, LnavSubframe]] = {}
    bad = 0
    for sv, words, k, offset in subframes:
        try:
            sf = decode_lnav_subframe(words)
        except ValueError:
            bad += 1
            continue
        if sf.subframe_id > 3:
            continue
        have = latest.setdefault(sv, {})
        have[sf.subframe_id] = sf
        if len(have) < 3:
            continue
        if week_ref is None:
            raise ValueError(f"{name}: GPS subframes 1-3 of G{sv:02d} (message {k} at byte "
                             f"offset {offset}) but no RXM-RAWX week to resolve their 10-bit "
                             "week number; pass `gps_week`")
        try:
            eph = _ephemeris(sv, have, week_ref)
        except ValueError as exc:
            raise ValueError(f"{name}: UBX message {k} at byte offset {offset}: the subframes "
                             f"of G{sv:02d} do not make an ephemeris ({exc})") from None
        if eph is not None and (key4 := (eph.prn, eph.iode, eph.toe, eph.toc)) not in seen:
            seen.add(key4)
            ephs.append(eph)

    def col(i: int, dtype: type) -> NDArray:
        return readonly(np.array([m[i] for m in meas], dtype=dtype))

    def ep_col(i: int, dtype: type) -> NDArray:
        return readonly(np.array([e[i] for e in epochs], dtype=dtype))

    return UbxRaw(
        name=name,
        week=ep_col(0, np.int64), rcv_tow=ep_col(1, np.float64), leap_s=ep_col(2, np.int64),
        leap_s_valid=ep_col(3, bool), clock_reset=ep_col(4, bool),
        epoch=col(0, np.int64), gnss_id=col(1, np.int64), sv_id=col(2, np.int64),
        sig_id=col(3, np.int64), freq_id=col(4, np.int64),
        pseudorange_m=col(5, np.float64), carrier_phase_cycles=col(6, np.float64),
        doppler_hz=col(7, np.float64), cn0_dbhz=col(8, np.float64),
        lock_time_s=col(9, np.float64), pr_std_m=col(10, np.float64),
        cp_std_cycles=col(11, np.float64), doppler_std_hz=col(12, np.float64),
        pr_valid=col(13, bool), cp_valid=col(14, bool), half_cycle_valid=col(15, bool),
        half_cycle_subtracted=col(16, bool),
        ephemerides=tuple(ephs), n_bad_subframes=bad, message_counts=counts,
        skipped_bytes=skipped,
    )


def _parse(pyubx2: Any, frame: bytes, where: str) -> Any:
    try:
        return pyubx2.UBXReader.parse(frame, validate=pyubx2.VALCKSUM)
    except Exception as exc:  # pyubx2's own errors: UBXParseError, UBXTypeError, ...
        raise ValueError(f"{where}: pyubx2 cannot decode the message ({exc})") from None


def _rawx(
    pyubx2: Any, frame: bytes, payload: bytes, where: str, epoch_index: int
) -> tuple[tuple[int, float, int, bool, bool], list[tuple]]:
    """One RXM-RAWX: its epoch and its measurements, checked."""
    where = f"{where} (RXM-RAWX)"
    if len(payload) < 16:
        raise ValueError(f"{where}: {len(payload)} payload bytes, fewer than the 16 of its "
                         "header")
    n = payload[11]
    if len(payload) != 16 + 32 * n:
        raise ValueError(f"{where}: {len(payload)} payload bytes, but numMeas = {n} needs "
                         f"{16 + 32 * n}")
    version = payload[13]
    if version > 1:
        raise ValueError(f"{where}: message version {version}, expected 0 or 1")
    msg = _parse(pyubx2, frame, where)
    week, tow = int(msg.week), float(msg.rcvTow)
    if not (math.isfinite(tow) and 0.0 <= tow < SECONDS_PER_WEEK):
        raise ValueError(f"{where}: rcvTow = {num(tow)} s is not a time of week")
    if not 1000 <= week <= 10000:
        raise ValueError(f"{where}: week = {week} is not a full GPS week number")
    ep = (week, tow, int(msg.leapS), bool(msg.leapSec), bool(msg.clkReset))
    rows = []
    for i in range(1, n + 1):
        def f(key: str, i: int = i) -> Any:
            return getattr(msg, f"{key}_{i:02d}")
        gnss, cno = int(f("gnssId")), int(f("cno"))
        pr, cp, dop = float(f("prMes")), float(f("cpMes")), float(f("doMes"))
        pr_ok, cp_ok = bool(f("prValid")), bool(f("cpValid"))
        what = f"{where}, measurement {i}"
        if gnss not in GNSS_IDS.values():
            raise ValueError(f"{what}: gnssId = {gnss} is not a u-blox system (0-7)")
        if cno > 63:
            raise ValueError(f"{what}: C/N0 = {cno} dB-Hz is beyond 63")
        if pr_ok and not (math.isfinite(pr) and 0.0 < pr < 1.0e9):
            raise ValueError(f"{what}: pseudorange {num(pr)} m flagged valid is not a "
                             "positive number below 1e9 m")
        if not math.isfinite(dop):
            raise ValueError(f"{what}: Doppler {num(dop)} Hz is not finite")
        cp_n = int(f("cpStd"))
        rows.append((
            epoch_index, gnss, int(f("svId")), int(f("sigId")), int(f("freqId")),
            pr if pr_ok else math.nan, cp if cp_ok and math.isfinite(cp) else math.nan,
            dop, float(cno), int(f("locktime")) * 1e-3,
            0.01 * 2.0 ** int(f("prStd")), math.nan if cp_n == 15 else 0.004 * cp_n,
            0.002 * 2.0 ** int(f("doStd")),
            pr_ok, cp_ok, bool(f("halfCyc")), bool(f("subHalfCyc")),
        ))
    return ep, rows


def _sfrbx(pyubx2: Any, frame: bytes, payload: bytes, where: str) -> tuple[int, list[int]] | None:
    """(svId, words) of a GPS L1 C/A RXM-SFRBX, None for other signals; checked."""
    where = f"{where} (RXM-SFRBX)"
    if len(payload) < 8:
        raise ValueError(f"{where}: {len(payload)} payload bytes, fewer than the 8 of its "
                         "header")
    n = payload[4]
    if len(payload) != 8 + 4 * n:
        raise ValueError(f"{where}: {len(payload)} payload bytes, but numWords = {n} needs "
                         f"{8 + 4 * n}")
    version = payload[6]
    if version not in (1, 2):
        raise ValueError(f"{where}: message version {version}, expected 1 or 2")
    msg = _parse(pyubx2, frame, where)
    if int(msg.gnssId) != GNSS_IDS["GPS"] or int(msg.sigId) not in (0,):
        return None
    if n != 10:
        raise ValueError(f"{where}: a GPS L1 C/A subframe of {n} words, expected 10")
    sv = int(msg.svId)
    if not 1 <= sv <= 32:
        raise ValueError(f"{where}: GPS svId = {sv}, expected 1-32")
    return sv, [int(getattr(msg, f"dwrd_{i:02d}")) for i in range(1, 11)]
