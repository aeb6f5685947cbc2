"""The innovation gate: which measurements the filter applies.

A measurement of kind ``k`` and dimension ``d`` passes when its normalised
innovation squared ``NIS = nu^T S^-1 nu`` is at most the chi-square quantile
``chi2.ppf(p_k, d)`` of its kind's gate probability ``p_k`` (``p_k = 1``: no
gate). A rejected measurement changes nothing in the filter.

An overconfident filter can lock itself out: it rejects every measurement that
would correct it. With ``reset_after = n > 0`` the gate forces the measurement
that follows ``n`` consecutive rejections of one kind through; the filter then
widens ``P`` by the innovation before it applies it (see
:meth:`insgnss.ekf.ErrorStateEKF.update`).

:class:`Gate` holds this policy and its state (the thresholds, the counts of
consecutive rejections); the filter asks it once per measurement.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from scipy.stats import chi2

from ._validate import NumericalWarning

__all__ = ["DEFAULT_GATES", "GateWarning", "GateDecision", "Gate"]


class GateWarning(NumericalWarning):
    """Issued when a measurement is rejected by the gate (if asked for) or forced through."""


#: Gate probability per measurement kind; kinds not listed are not gated.
DEFAULT_GATES: Mapping[str, float] = MappingProxyType(
    {
        "gnss_pos": 0.9999,
        "gnss_vel": 0.9999,
        "known_point": 0.9999,
        "zupt": 0.99999,
        "zaru": 0.99999,
        "heading": 0.9999,
        "nhc": 0.99999,
        "pseudorange": 0.9999,
        "range_rate": 0.9999,
    }
)


class GateDecision(NamedTuple):
    """The gate's verdict on one measurement."""

    accepted: bool  #: apply the measurement (passed, or forced)
    forced: bool  #: applied although its NIS failed the gate (``reset_after``)
    rejections: int  #: consecutive rejections of its kind before this measurement


class Gate:
    """Chi-square innovation gate per measurement kind, with an optional forced reset.

    Parameters
    ----------
    probabilities : mapping of str to float
        Gate probability per kind, in (0, 1]; they update :data:`DEFAULT_GATES`.
    reset_after : int
        If > 0: after this many consecutive rejections of one kind, the next
        measurement of that kind is accepted regardless of its NIS
        (``forced``). 0 never forces.

    Examples
    --------
    >>> gate = Gate({"gnss_pos": 0.99}, reset_after=1)
    >>> round(gate.threshold("gnss_pos", 3), 2)
    11.34
    >>> [gate.judge("gnss_pos", 50.0, 3).accepted for _ in range(3)]
    [False, True, False]
    """

    def __init__(self, probabilities: Mapping[str, float] = DEFAULT_GATES,
                 reset_after: int = 0) -> None:
        merged = dict(DEFAULT_GATES)
        merged.update(probabilities)
        for kind, p in merged.items():
            if not 0.0 < p <= 1.0:
                raise ValueError(f"Expected gate probability for {kind!r} in (0, 1], got {p!r}")
        if int(reset_after) != reset_after or reset_after < 0:
            raise ValueError(
                f"Expected `gate_reset_after` to be an int >= 0, got {reset_after!r}"
            )
        self.probabilities: Mapping[str, float] = MappingProxyType(merged)
        self.reset_after = int(reset_after)
        self._thresholds: dict[tuple[str, int], float] = {}
        self._rejections: dict[str, int] = {}

    def threshold(self, kind: str, dim: int) -> float:
        """Largest NIS that passes for a kind and measurement dimension (cached)."""
        key = (kind, dim)
        thr = self._thresholds.get(key)
        if thr is None:
            p = self.probabilities.get(kind, 1.0)
            thr = np.inf if p >= 1.0 else float(chi2.ppf(p, dim))
            self._thresholds[key] = thr
        return thr

    def rejections(self, kind: str) -> int:
        """Consecutive rejections of a kind so far."""
        return self._rejections.get(kind, 0)

    def judge(self, kind: str, nis: float, dim: int) -> GateDecision:
        """Pass, reject or force one measurement, and count it.

        Parameters
        ----------
        kind : str
            The measurement's kind.
        nis : float
            Its normalised innovation squared.
        dim : int
            Its dimension (degrees of freedom of the chi-square).
        """
        before = self.rejections(kind)
        if nis <= self.threshold(kind, dim):
            self._rejections[kind] = 0
            return GateDecision(True, False, before)
        if 0 < self.reset_after < before + 1:
            self._rejections[kind] = 0
            return GateDecision(True, True, before)
        if self.reset_after > 0:
            self._rejections[kind] = before + 1
        return GateDecision(False, False, before)
