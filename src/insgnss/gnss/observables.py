"""Raw GNSS observables per epoch and satellite, and their measurement weights.

:class:`GnssObservables` holds pseudoranges and range rates of one receiver on
a common epoch grid (NaN where a satellite was not observed);
:func:`sigma_from_elevation` and :func:`sigma_from_cn0` give the usual
elevation- and C/N0-dependent standard deviations; :func:`usable_columns`
selects the satellites that have an ephemeris.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_array, increasing_times
from .satellites import EphemerisTable

__all__ = [
    "GnssObservables",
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
    """

    t: NDArray[np.float64]
    tow: NDArray[np.float64]
    prn: NDArray[np.int64]
    pseudorange_m: NDArray[np.float64]
    range_rate_mps: NDArray[np.float64]
    sigma_pr_m: NDArray[np.float64]
    sigma_rr_mps: NDArray[np.float64]
    cn0_dbhz: NDArray[np.float64]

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


def usable_columns(obs: GnssObservables, table: EphemerisTable,
                    on_missing: str) -> tuple[NDArray[np.bool_], int, tuple[int, ...]]:
    """Columns with an ephemeris; count / refuse observations of those without."""
    if on_missing not in ("raise", "skip"):
        raise ValueError(f"Expected `on_missing_ephemeris` 'raise' or 'skip', got {on_missing!r}")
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
