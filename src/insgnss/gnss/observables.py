"""Raw GNSS observables per epoch and satellite, and their measurement weights.

:class:`GnssObservables` holds pseudoranges and range rates of one receiver on
a common epoch grid (NaN where a satellite was not observed);
:func:`sigma_from_elevation` and :func:`sigma_from_cn0` give the usual
elevation- and C/N0-dependent standard deviations; :func:`usable_columns`
selects the satellites that have an ephemeris; :func:`from_rinex` turns the
observations of a RINEX file (:class:`insgnss.gnss.rinex.ObsEpochs`) into
observables.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, increasing_times, positive
from .rinex import ObsEpochs
from .satellites import C_LIGHT, L1_WAVELENGTH, L2_WAVELENGTH, EphemerisTable, StateSource

__all__ = [
    "GnssObservables",
    "from_rinex",
    "hatch_filter",
    "phase_range_rate",
    "sigma_from_elevation",
    "sigma_from_cn0",
    "usable_columns",
]


def _obs_matrix(value: ArrayLike, name: str, shape: tuple[int, int]) -> NDArray[np.float64]:
    arr = as_array(value, name, shape, finite=False)
    if np.any(np.isinf(arr)):
        bad = np.argwhere(np.isinf(arr))[0]
        raise ValueError(
            f"Expected `{name}` to be finite or NaN (missing), got inf at (epoch, satellite) "
            f"index {tuple(int(i) for i in bad)}"
        )
    return arr


@dataclass(frozen=True)
class GnssObservables:
    """Pseudoranges and range rates per epoch and satellite; NaN where not observed.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Epoch times on the filter's time axis [s], strictly increasing.
    tow : ndarray, shape (n,)
        GPS time of reception of each epoch, seconds of week [s].
    prn : ndarray of int, shape (m,)
        Satellite of each column (unique).
    pseudorange_m : ndarray, shape (n, m)
        Pseudoranges [m].
    range_rate_mps : ndarray, shape (n, m)
        Pseudorange rates [m/s] (``-L1_WAVELENGTH * doppler_hz``).
    sigma_pr_m, sigma_rr_mps : ndarray, shape (n, m)
        Standard deviations of each observation (positive where observed).
    cn0_dbhz : ndarray, shape (n, m)
        Carrier-to-noise density [dB-Hz] (NaN if unknown).
    pseudorange_l2_m : ndarray, shape (n, m), optional
        Pseudoranges on L2 [m], for the ionosphere-free combination (None:
        single frequency). Taken to have the sigma of the L1 pseudorange.
    time_tag : {"gps", "receiver"}
        What ``tow`` is: ``"gps"``, the GPS time of reception; ``"receiver"``,
        the receiver's time tag, which is GPS time plus the receiver clock
        error (as in RINEX files): the single-point solution then takes the
        reception time as ``tow - b / c`` with its clock bias ``b``
        (:meth:`with_gps_time` converts).
    """

    t: NDArray[np.float64]
    tow: NDArray[np.float64]
    prn: NDArray[np.int64]
    pseudorange_m: NDArray[np.float64]
    range_rate_mps: NDArray[np.float64]
    sigma_pr_m: NDArray[np.float64]
    sigma_rr_mps: NDArray[np.float64]
    cn0_dbhz: NDArray[np.float64]
    pseudorange_l2_m: NDArray[np.float64] | None = None
    time_tag: Literal["gps", "receiver"] = "gps"

    def __post_init__(self) -> None:
        t = increasing_times(as_array(self.t, "t", (None,)), "t")
        n = len(t)
        tow = as_array(self.tow, "tow", (n,))
        prn = np.asarray(self.prn)
        if prn.ndim != 1 or prn.dtype.kind not in "iu":
            raise ValueError(f"Expected `prn` to be integers of shape (m,), got {prn!r}")
        if len(np.unique(prn)) != len(prn):
            raise ValueError(f"Expected unique PRNs in `prn`, got {prn.tolist()}")
        m = len(prn)
        pr = _obs_matrix(self.pseudorange_m, "pseudorange_m", (n, m))
        rr = _obs_matrix(self.range_rate_mps, "range_rate_mps", (n, m))
        spr = as_array(self.sigma_pr_m, "sigma_pr_m", (n, m), finite=False)
        srr = as_array(self.sigma_rr_mps, "sigma_rr_mps", (n, m), finite=False)
        for name, obs, sig in (("sigma_pr_m", pr, spr), ("sigma_rr_mps", rr, srr)):
            used = np.isfinite(obs)
            if not np.all(np.isfinite(sig[used]) & (sig[used] > 0.0)):
                raise ValueError(f"Expected `{name}` > 0 and finite wherever the observation "
                                 "is given (zero or negative standard deviation?)")
        cn0 = as_array(self.cn0_dbhz, "cn0_dbhz", (n, m), finite=False)
        for name, value in (("t", t), ("tow", tow), ("prn", prn.astype(np.int64)),
                            ("pseudorange_m", pr), ("range_rate_mps", rr), ("sigma_pr_m", spr),
                            ("sigma_rr_mps", srr), ("cn0_dbhz", cn0)):
            object.__setattr__(self, name, value)
        if self.pseudorange_l2_m is not None:
            object.__setattr__(self, "pseudorange_l2_m",
                               _obs_matrix(self.pseudorange_l2_m, "pseudorange_l2_m", (n, m)))
        if self.time_tag not in ("gps", "receiver"):
            raise ValueError(f"Expected `time_tag` 'gps' or 'receiver', got {self.time_tag!r}")

    def with_gps_time(self, clock_bias_m: ArrayLike) -> GnssObservables:
        """The same observables with ``tow`` on GPS time: ``tow - clock_bias_m / c``.

        Parameters
        ----------
        clock_bias_m : array_like, shape (n,) or ()
            Receiver clock bias times c at each epoch [m], e.g.
            :attr:`insgnss.gnss.spp.PointSolutions.clock_bias_m` (finite).

        Returns
        -------
        GnssObservables
            ``time_tag="gps"``; the observations themselves are unchanged
            (they hold the clock bias, which the filter's clock state takes).

        Raises
        ------
        ValueError
            ``time_tag`` is already "gps", or the bias is not finite.
        """
        if self.time_tag == "gps":
            raise ValueError("Expected observables with `time_tag` 'receiver', got 'gps' "
                             "(their tow is GPS time already)")
        b = np.broadcast_to(as_array(clock_bias_m, "clock_bias_m"), self.tow.shape)
        return dataclasses.replace(self, tow=self.tow - b / C_LIGHT, time_tag="gps")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def n_visible(self) -> NDArray[np.int64]:
        """Pseudoranges per epoch, shape (n,)."""
        return np.isfinite(self.pseudorange_m).sum(axis=1)


def sigma_from_elevation(sigma_zenith: ArrayLike, elevation_rad: ArrayLike,
                         min_elevation_rad: float = np.radians(5.0)) -> NDArray[np.float64]:
    """``sigma_zenith / sin(elevation)``, elevation clipped below at ``min_elevation_rad``."""
    el = np.maximum(np.asarray(elevation_rad, dtype=float), float(min_elevation_rad))
    return np.asarray(sigma_zenith, dtype=float) / np.sin(el)


def sigma_from_cn0(sigma_ref: ArrayLike, cn0_dbhz: ArrayLike,
                   cn0_ref_dbhz: float = 45.0) -> NDArray[np.float64]:
    """``sigma_ref * 10^((cn0_ref - cn0) / 20)``: the code/Doppler tracking noise grows
    as ``1 / sqrt(C/N0)`` (the variance as ``1 / (C/N0)``, e.g. Groves 2013, sec. 9.3.3)."""
    return np.asarray(sigma_ref, dtype=float) * 10.0 ** (
        (float(cn0_ref_dbhz) - np.asarray(cn0_dbhz, dtype=float)) / 20.0
    )


def usable_columns(obs: GnssObservables, table: EphemerisTable | StateSource,
                    on_missing: str) -> tuple[NDArray[np.bool_], int, tuple[int, ...]]:
    """Columns with an ephemeris; count / refuse observations of those without.

    A satellite-state source is asked for every satellite: all columns, none lacking.
    """
    if on_missing not in ("raise", "skip"):
        raise ValueError(f"Expected `on_missing_ephemeris` 'raise' or 'skip', got {on_missing!r}")
    if callable(table):
        return np.ones(obs.prn.shape, dtype=bool), 0, ()
    have = np.isin(obs.prn, table.prn)
    observed = np.isfinite(obs.pseudorange_m) | np.isfinite(obs.range_rate_mps)
    lacking = ~have & observed.any(axis=0)
    prns = tuple(int(p) for p in obs.prn[lacking])
    n_obs = int(np.isfinite(obs.pseudorange_m[:, lacking]).sum()
                + np.isfinite(obs.range_rate_mps[:, lacking]).sum())
    if prns and on_missing == "raise":
        raise ValueError(
            f"Observations of PRN(s) {list(prns)} ({n_obs} in all) have no ephemeris; pass "
            "on_missing_ephemeris='skip' to leave them out (they are counted)"
        )
    return have, n_obs, prns


def hatch_filter(
    pseudorange_m: ArrayLike,
    phase_cycles: ArrayLike,
    wavelength_m: float,
    t: ArrayLike,
    *,
    window_s: float,
    lli: ArrayLike | None = None,
    reset: ArrayLike | None = None,
    slip_threshold_m: float = 10.0,
) -> NDArray[np.float64]:
    """Carrier-smoothed pseudoranges (the Hatch filter), satellite by satellite.

    With ``Phi = wavelength_m * phase`` (RINEX phase grows with the range) and
    ``N_k = min(k, window_s / dt)`` epochs since the start of the arc::

        P_s(k) = P(k) / N_k + (N_k - 1) / N_k (P_s(k-1) + Phi(k) - Phi(k-1))

    (Hatch 1982, "The synergism of GPS code and carrier measurements", Proc.
    3rd Int. Geodetic Symposium on Satellite Doppler Positioning, 1213-1231).
    An arc starts again where the code or phase is missing, the time step
    exceeds 1.5 times the median step, ``lli`` has bit 0 set (a possible cycle
    slip), ``reset`` is true (e.g. a receiver power failure), or the code
    departs from the carrier prediction by more than ``slip_threshold_m``.
    On one frequency the ionosphere moves code and carrier in opposite
    senses, so the smoothed code diverges by about ``2 dI/dt`` times the
    window: keep single-frequency windows short (minutes). The two
    single-frequency smoothed pseudoranges on L1 and L2 combine into an
    ionosphere-free pseudorange whose divergence cancels.

    Parameters
    ----------
    pseudorange_m : array_like, shape (n, m)
        Code pseudoranges [m] (NaN: missing).
    phase_cycles : array_like, shape (n, m)
        Carrier phases [cycles] on the same frequency (NaN: missing).
    wavelength_m : float
        The carrier's wavelength [m].
    t : array_like, shape (n,)
        Epoch times [s], strictly increasing.
    window_s : float
        Smoothing time constant [s] (> 0).
    lli : array_like of int, shape (n, m), optional
        Loss-of-lock indicators of the phase.
    reset : array_like of bool, shape (n,), optional
        Epochs where every arc starts again.
    slip_threshold_m : float
        Largest accepted code-minus-predicted jump [m].

    Returns
    -------
    ndarray, shape (n, m)
        The smoothed pseudoranges (NaN where the code is missing; the raw
        code where the phase is).
    """
    P = as_array(pseudorange_m, "pseudorange_m", (None, None), finite=False)
    n, m = P.shape
    L = as_array(phase_cycles, "phase_cycles", (n, m), finite=False)
    tt = increasing_times(as_array(t, "t", (n,)), "t")
    lam = float(positive(wavelength_m, "wavelength_m"))
    window = float(positive(window_s, "window_s"))
    thr = float(positive(slip_threshold_m, "slip_threshold_m"))
    flags = np.zeros((n, m), dtype=np.int64) if lli is None else np.asarray(lli, dtype=np.int64)
    if flags.shape != (n, m):
        raise ValueError(f"Expected `lli` to have shape ({n}, {m}), got {flags.shape}")
    restart = np.zeros(n, dtype=bool) if reset is None else np.asarray(reset, dtype=bool)
    if restart.shape != (n,):
        raise ValueError(f"Expected `reset` to have shape ({n},), got {restart.shape}")
    dt = np.diff(tt)
    step = float(np.median(dt)) if dt.size else 1.0
    n_max = max(1.0, window / step)
    phi = lam * L
    out = P.copy()
    smooth = np.full(m, np.nan)
    count = np.zeros(m)
    phi_prev = np.full(m, np.nan)
    for k in range(n):
        ok = np.isfinite(P[k]) & np.isfinite(phi[k])
        cont = ok & (count > 0) & ((flags[k] & 1) == 0) & ~restart[k]
        if k > 0 and dt[k - 1] > 1.5 * step:
            cont[:] = False
        pred = smooth + (phi[k] - phi_prev)
        cont &= np.abs(np.where(cont, P[k] - pred, 0.0)) <= thr
        count = np.where(cont, np.minimum(count + 1.0, n_max), np.where(ok, 1.0, 0.0))
        c = np.maximum(count, 1.0)
        smooth = np.where(cont, P[k] / c + (c - 1.0) / c * pred,
                          np.where(ok, P[k], np.nan))
        phi_prev = np.where(ok, phi[k], np.nan)
        out[k] = np.where(ok, smooth, P[k])
    return out


def phase_range_rate(
    phase_cycles: ArrayLike,
    wavelength_m: float,
    t: ArrayLike,
    *,
    lli: ArrayLike | None = None,
    reset: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Range rates from the carrier phase by central differences, for files without Doppler.

    ``wavelength_m (L(k+1) - L(k-1)) / (t(k+1) - t(k-1))`` at epoch k (RINEX
    phase grows with the range, so this is the range rate; the equivalent
    Doppler is ``-dL/dt``). Its error is the phase noise over the interval
    (mm/s at 30 s), the third derivative of the range times ``dt^2 / 6``
    (up to about 1 cm/s at 30 s for GPS orbits), and the change of the
    ionosphere (the phase advances as the code is delayed). NaN at the first
    and last epoch, where a neighbour is missing, across a loss-of-lock flag
    (bit 0) of epoch k or k+1, across a ``reset`` epoch, and across a time
    step longer than 1.5 times the median step.

    Parameters
    ----------
    phase_cycles : array_like, shape (n, m)
        Carrier phases [cycles] (NaN: missing).
    wavelength_m : float
        The wavelength of the carrier [m].
    t : array_like, shape (n,)
        Epoch times [s], strictly increasing.
    lli : array_like of int, shape (n, m), optional
        Loss-of-lock indicators of the phase.
    reset : array_like of bool, shape (n,), optional
        Epochs after which the phase may have jumped (e.g. a power failure).

    Returns
    -------
    ndarray, shape (n, m)
        Range rates [m/s].
    """
    L = as_array(phase_cycles, "phase_cycles", (None, None), finite=False)
    n, m = L.shape
    tt = increasing_times(as_array(t, "t", (n,)), "t")
    lam = float(positive(wavelength_m, "wavelength_m"))
    flags = np.zeros((n, m), dtype=np.int64) if lli is None else np.asarray(lli, dtype=np.int64)
    if flags.shape != (n, m):
        raise ValueError(f"Expected `lli` to have shape ({n}, {m}), got {flags.shape}")
    restart = np.zeros(n, dtype=bool) if reset is None else np.asarray(reset, dtype=bool)
    if restart.shape != (n,):
        raise ValueError(f"Expected `reset` to have shape ({n},), got {restart.shape}")
    out = np.full((n, m), np.nan)
    if n < 3:
        return out
    dt = np.diff(tt)
    step = float(np.median(dt))
    slip = (flags & 1) > 0
    ok = (np.isfinite(L[2:]) & np.isfinite(L[:-2]) & ~slip[1:-1] & ~slip[2:]
          & ~restart[1:-1, None] & ~restart[2:, None]
          & (dt[1:, None] <= 1.5 * step) & (dt[:-1, None] <= 1.5 * step))
    rate = lam * (L[2:] - L[:-2]) / (tt[2:] - tt[:-2])[:, None]
    out[1:-1] = np.where(ok, rate, np.nan)
    return out


def _code_bias_row(obs: ObsEpochs, bias: Mapping[int, float]) -> NDArray[np.float64]:
    """The P1 - C1 bias of each column of ``obs`` [m] (0 where none is given), checked."""
    code = obs.signals.get("pseudorange", "")
    if code not in ("C1", "C1C"):
        raise ValueError(f"Expected `p1_c1_bias_m` only for an L1 pseudorange of C/A code "
                         f"(C1 or C1C), got one of code {code!r} (P code needs none)")
    row = np.zeros(obs.prn.size)
    for prn, value in bias.items():
        if isinstance(prn, bool) or not isinstance(prn, (int, np.integer)):
            raise ValueError(f"Expected the PRNs of `p1_c1_bias_m` to be integers, got {prn!r}")
        v = float(value)
        if not np.isfinite(v):
            raise ValueError(f"Expected a finite `p1_c1_bias_m[{prn}]` [m], got {value!r}")
        row[obs.prn == prn] = v
    return row


def from_rinex(
    obs: ObsEpochs,
    *,
    sigma_pr_m: float = 1.0,
    sigma_rr_mps: float = 0.1,
    t: ArrayLike | None = None,
    smoothing_s: float | None = None,
    range_rate: Literal["doppler", "phase"] = "doppler",
    p1_c1_bias_m: Mapping[int, float] | None = None,
) -> GnssObservables:
    """Observables of the GPS observations of a RINEX file.

    The L1 pseudorange (and the L2 one for the ionosphere-free combination),
    the range rate from the L1 Doppler, ``-L1_WAVELENGTH * doppler_hz`` (RINEX
    Doppler is positive for an approaching satellite), and the C/N0, on the
    receiver's time tags (``time_tag="receiver"``).

    Parameters
    ----------
    obs : ObsEpochs
        From :func:`insgnss.gnss.rinex.read_rinex_obs`.
    sigma_pr_m, sigma_rr_mps : float
        Standard deviation given to every pseudorange [m] and range rate [m/s]
        (the single-point solution can weight by elevation or C/N0 on top).
    t : array_like, shape (n,), optional
        Times on the filter's axis [s]; default the continuous GPS time of the
        tags, ``week * 604800 + tow``.
    smoothing_s : float, optional
        Carrier-smooth both pseudoranges with their own carrier
        (:func:`hatch_filter`, this time constant [s], arcs restarted at the
        loss-of-lock flags and power failures of the file); default: raw code.
    range_rate : {"doppler", "phase"}
        Range rates from the L1 Doppler (``-L1_WAVELENGTH * doppler_hz``) or,
        for files without Doppler, from the L1 phase by central differences
        (:func:`phase_range_rate`).
    p1_c1_bias_m : mapping of int to float, optional
        The P1 - C1 differential code bias of each PRN [m] (a code-bias
        product's value in ns times 0.299792458), added to an L1 pseudorange
        of C/A code (``C1`` / ``C1C``) so that it refers to the P code, as
        the broadcast clock and T_GD do (IS-GPS-200 20.3.3.3.3.2; RTKLIB's
        ``pntpos.c`` applies the same correction). A satellite not in the
        mapping is left as it is. Default: none, the C/A code taken for P1
        (``docs/real_gnss.md``: with the ionosphere-free combination the bias
        enters 2.55 times).

    Returns
    -------
    GnssObservables

    Raises
    ------
    ValueError
        A sigma that is not positive, a ``range_rate`` not listed, a code bias
        that is not finite or a PRN that is not an integer, or code biases for
        a file whose L1 pseudorange is not C/A code.
    TypeError
        ``obs`` that is not ObsEpochs.
    """
    if not isinstance(obs, ObsEpochs):
        raise TypeError(f"Expected `obs` to be ObsEpochs, got {type(obs).__name__}")
    spr = float(positive(sigma_pr_m, "sigma_pr_m"))
    srr = float(positive(sigma_rr_mps, "sigma_rr_mps"))
    if range_rate not in ("doppler", "phase"):
        raise ValueError(f"Expected `range_rate` 'doppler' or 'phase', got {range_rate!r}")
    pr = obs.pseudorange_m
    if p1_c1_bias_m is not None:
        pr = pr + _code_bias_row(obs, p1_c1_bias_m)
    if range_rate == "doppler":
        rr = -L1_WAVELENGTH * obs.doppler_hz
    else:
        rr = phase_range_rate(obs.phase_cycles, L1_WAVELENGTH, obs.t_gps, lli=obs.lli,
                              reset=obs.epoch_flag == 1)
    l2 = obs.pseudorange_l2_m
    if smoothing_s is not None:
        tt = obs.t_gps
        reset = obs.epoch_flag == 1
        pr = hatch_filter(pr, obs.phase_cycles, L1_WAVELENGTH, tt, window_s=smoothing_s,
                          lli=obs.lli, reset=reset)
        l2 = hatch_filter(l2, obs.phase_l2_cycles, L2_WAVELENGTH, tt, window_s=smoothing_s,
                          lli=obs.lli_l2, reset=reset)
    return GnssObservables(
        t=obs.t_gps if t is None else as_array(t, "t", (None,)),
        tow=obs.tow, prn=obs.prn, pseudorange_m=pr, range_rate_mps=rr,
        sigma_pr_m=np.where(np.isfinite(pr), spr, np.nan),
        sigma_rr_mps=np.where(np.isfinite(rr), srr, np.nan),
        cn0_dbhz=obs.cn0_dbhz,
        pseudorange_l2_m=l2 if np.isfinite(l2).any() else None,
        time_tag="receiver",
    )
