"""The innovation gate: which measurements the filter applies, and how.

A measurement of kind ``k`` and dimension ``m`` with normalised innovation
squared ``NIS = nu^T S^-1 nu`` (``S = H P H^T + R``) is judged against two
chi-square quantiles of its dimension: the gate ``k_g = chi2_m(p_k)`` (its
kind's gate probability ``p_k``; ``p_k = 1``: no gate) and the outlier bound
``k_o = chi2_m(1 - outlier_tail)``:

- ``NIS <= k_g``: the ordinary update (``"update"``);
- ``k_g < NIS <= k_o``: a *fading* update (``"fade"``): the filter is taken to
  be overconfident, the navigation blocks of ``P`` are inflated by the smallest
  factor that lets the measurement pass the gate (:func:`fading_scale`), then
  the measurement is applied (unless that takes more than the filter's
  ``gate_max_inflation``: then the innovation is mostly the measurement's own
  noise, and it is rejected);
- ``NIS > k_o``: an outlier, rejected (``"reject"``), unless the last
  ``recover_after`` measurements of the kind were rejected too and agree with
  each other (their innovations, whitened by ``R``, scatter by less than
  ``persistence`` times their mean): then it is the filter that is wrong and the
  measurement is applied with a fading update regardless of its NIS
  (``"recover"``).

:class:`Gate` holds this policy, counts every verdict per kind
(:meth:`Gate.health`), and issues one :class:`GateWarning` per kind when the
kind's rejections pile up (:data:`WARN_RUN` in a row, or more than
:data:`WARN_RATE` of the last :data:`WARN_WINDOW`) and, from :meth:`Gate.finish`,
when more than half of a kind's measurements were rejected over a run.
``docs/reliability.md`` derives the policy and gives its measured effect.
"""

from __future__ import annotations

import warnings
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from ._validate import NumericalWarning
from .measurements import Measurement

__all__ = [
    "DEFAULT_GATES",
    "GateWarning",
    "Action",
    "KindHealth",
    "Gate",
    "fading_scale",
    "known_kinds",
    "WARN_RUN",
    "WARN_WINDOW",
    "WARN_RATE",
]


class GateWarning(NumericalWarning):
    """Issued when the gate rejects many measurements of a kind (or each one, if asked)."""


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
        "odometer": 0.99999,
        "body_vel": 0.99999,
        "gnss_vel_h": 0.9999,
        "pseudorange": 0.9999,
        "range_rate": 0.9999,
        "discriminators": 0.9999,  # workflows.deep: one epoch's code and rate rows
    }
)

WARN_RUN = 10  #: consecutive rejections of one kind that raise a GateWarning
WARN_WINDOW = 20  #: the window of the rejection rate [measurements of the kind]
WARN_RATE = 0.5  #: rejection rate over the window that raises a GateWarning

Action = Literal["update", "fade", "reject", "recover"]


@dataclass(frozen=True)
class KindHealth:
    """What the gate did with the measurements of one kind over a run.

    Attributes
    ----------
    n : int
        Measurements judged.
    updated, faded, recovered, rejected : int
        Verdicts (they add up to ``n``): ordinary updates, fading updates, recoveries
        after a run of consistent rejections, outliers rejected.
    nis_mean : float
        Mean NIS per degree of freedom times the mean dimension, i.e. the mean NIS
        of the measurements before any fading (``m`` for a consistent filter).
    nis_interval : (float, float)
        Two-sided 95 % interval of ``nis_mean`` for a consistent filter:
        ``chi2_{N}(0.025) / n``, ``chi2_{N}(0.975) / n`` with ``N`` the summed dimensions.
    warned : bool
        A :class:`GateWarning` was issued for the kind.
    """

    n: int
    updated: int
    faded: int
    recovered: int
    rejected: int
    nis_mean: float
    nis_interval: tuple[float, float]
    warned: bool

    @property
    def used(self) -> int:
        """Measurements applied (updated, faded or recovered)."""
        return self.updated + self.faded + self.recovered

    @property
    def consistent(self) -> bool:
        """The mean NIS lies inside its 95 % interval."""
        return self.nis_interval[0] <= self.nis_mean <= self.nis_interval[1]


class _Tally:
    """Running counts of one kind."""

    def __init__(self) -> None:
        self.counts = {"update": 0, "fade": 0, "recover": 0, "reject": 0}
        self.nis_sum = 0.0
        self.dof = 0
        self.run = 0  # consecutive rejections
        self.window: deque[bool] = deque(maxlen=WARN_WINDOW)
        self.rejected: deque[NDArray[np.float64]] = deque()  # whitened innovations
        self.warned = False


class Gate:
    """Chi-square gate with fading updates and recovery, per measurement kind.

    Parameters
    ----------
    probabilities : mapping of str to float
        Gate probability per kind, in (0, 1]; they update :data:`DEFAULT_GATES`.
    outlier_tail : float
        Tail probability of the outlier bound ``k_o = chi2_m(1 - outlier_tail)``,
        in (0, 1); between the gate and this bound a measurement is faded in.
    recover_after : int
        Rejections in a row after which a consistent run is taken as the filter's
        error and the measurement is recovered (0: never).
    persistence : float
        Largest scatter of the whitened innovations of the rejected run, relative
        to the length of their mean, for the run to count as consistent (> 0).
    warn_each : bool
        Also warn for every single rejection.

    Examples
    --------
    >>> gate = Gate({"gnss_pos": 0.99})
    >>> round(gate.threshold("gnss_pos", 3), 2)
    11.34
    >>> e = np.array([40.0, 0.0, 0.0])  # whitened innovation of a 40-sigma offset
    >>> gate.decide("gnss_pos", 1600.0, e)  # beyond the outlier bound, nothing before it
    'reject'
    >>> gate.decide("gnss_pos", 20.0, e)  # between the gate and the outlier bound
    'fade'
    """

    def __init__(
        self,
        probabilities: Mapping[str, float] = DEFAULT_GATES,
        *,
        outlier_tail: float = 1e-9,
        recover_after: int = 2,
        persistence: float = 0.25,
        warn_each: bool = False,
    ) -> None:
        merged = dict(DEFAULT_GATES)
        merged.update(probabilities)
        for kind, p in merged.items():
            if isinstance(p, bool) or not isinstance(p, int | float | np.floating) \
                    or not 0.0 < float(p) <= 1.0:
                raise ValueError(
                    f"Expected the gate probability of {kind!r} in `gates` to be a number in "
                    f"(0, 1], got {p!r}"
                )
        if not (isinstance(outlier_tail, int | float) and 0.0 < outlier_tail < 1.0):
            raise ValueError(f"Expected `gate_outlier_tail` in (0, 1), got {outlier_tail!r}")
        if isinstance(recover_after, bool) or int(recover_after) != recover_after \
                or recover_after < 0:
            raise ValueError(
                f"Expected `gate_recover_after` to be an int >= 0, got {recover_after!r}"
            )
        if not (isinstance(persistence, int | float) and persistence > 0.0):
            raise ValueError(f"Expected `gate_persistence` > 0, got {persistence!r}")
        self.probabilities: Mapping[str, float] = MappingProxyType(
            {k: float(p) for k, p in merged.items()}
        )
        self.outlier_tail = float(outlier_tail)
        self.recover_after = int(recover_after)
        self.persistence = float(persistence)
        self.warn_each = bool(warn_each)
        self._thresholds: dict[tuple[str, int], tuple[float, float]] = {}
        self._tally: dict[str, _Tally] = {}

    # --- thresholds ------------------------------------------------------------------

    def _bounds(self, kind: str, dim: int) -> tuple[float, float]:
        key = (kind, dim)
        b = self._thresholds.get(key)
        if b is None:
            p = self.probabilities.get(kind, 1.0)
            if p >= 1.0:
                b = (np.inf, np.inf)
            else:
                k_g = float(chi2.ppf(p, dim))
                b = (k_g, max(k_g, float(chi2.isf(self.outlier_tail, dim))))
            self._thresholds[key] = b
        return b

    def threshold(self, kind: str, dim: int) -> float:
        """The gate ``k_g``: the largest NIS of an ordinary update (cached)."""
        return self._bounds(kind, dim)[0]

    def outlier_bound(self, kind: str, dim: int) -> float:
        """``k_o``: the largest NIS that is faded in rather than rejected (cached)."""
        return self._bounds(kind, dim)[1]

    def rejections(self, kind: str) -> int:
        """Consecutive rejections of a kind so far."""
        tally = self._tally.get(kind)
        return 0 if tally is None else tally.run

    # --- verdicts --------------------------------------------------------------------

    def decide(self, kind: str, nis: float, whitened: NDArray[np.float64]) -> Action:
        """The verdict on one measurement (nothing is counted until :meth:`record`).

        Parameters
        ----------
        kind : str
            The measurement's kind.
        nis : float
            Its normalised innovation squared.
        whitened : ndarray, shape (m,)
            Its innovation whitened by its noise, ``L^-1 nu`` with ``R = L L^T``
            (compared with the rejected ones before it for a recovery).
        """
        k_g, k_o = self._bounds(kind, len(whitened))
        if nis <= k_g:
            return "update"
        if nis <= k_o:
            return "fade"
        tally = self._tally.get(kind)
        n = self.recover_after
        if n > 0 and tally is not None and len(tally.rejected) >= n:
            run = [e for e in list(tally.rejected)[-n:] if e.shape == whitened.shape]
            if len(run) == n:
                e = np.vstack([*run, whitened])
                mean = e.mean(axis=0)
                scatter = float(np.sqrt(((e - mean) ** 2).sum(axis=1).mean()))
                if scatter <= self.persistence * float(np.linalg.norm(mean)):
                    return "recover"
        return "reject"

    def record(self, kind: str, t: float, nis: float, whitened: NDArray[np.float64],
               action: Action) -> None:
        """Count a verdict the filter carried out, and warn when rejections pile up."""
        tally = self._tally.setdefault(kind, _Tally())
        tally.counts[action] += 1
        tally.nis_sum += float(nis)
        tally.dof += len(whitened)
        rejected = action == "reject"
        tally.window.append(rejected)
        if rejected:
            tally.run += 1
            tally.rejected.append(np.asarray(whitened, dtype=float))
            while len(tally.rejected) > max(self.recover_after, 1):
                tally.rejected.popleft()
            if self.warn_each:
                warnings.warn(f"{kind} at t = {t:.3f} s rejected: NIS {nis:.3g}", GateWarning,
                              stacklevel=3)
        else:
            tally.run = 0
            tally.rejected.clear()
        if tally.warned or not rejected:
            return
        full = len(tally.window) == WARN_WINDOW
        rate = sum(tally.window) / len(tally.window)
        if tally.run >= WARN_RUN or (full and rate > WARN_RATE):
            tally.warned = True
            warnings.warn(
                f"{kind}: {tally.run} rejected in a row, {sum(tally.window)} of the last "
                f"{len(tally.window)} (t = {t:.3f} s, NIS {nis:.3g}): the filter may be "
                "locked out, or the measurements' sigmas too small (FilterResult.health)",
                GateWarning,
                stacklevel=3,
            )

    def health(self) -> dict[str, KindHealth]:
        """The counts and NIS statistics of every kind judged so far."""
        out = {}
        for kind, tally in self._tally.items():
            n = sum(tally.counts.values())
            lo = float(chi2.ppf(0.025, tally.dof)) / n
            hi = float(chi2.ppf(0.975, tally.dof)) / n
            out[kind] = KindHealth(
                n=n, updated=tally.counts["update"], faded=tally.counts["fade"],
                recovered=tally.counts["recover"], rejected=tally.counts["reject"],
                nis_mean=tally.nis_sum / n, nis_interval=(lo, hi), warned=tally.warned,
            )
        return out

    def finish(self) -> None:
        """Warn for every kind of which more than half the measurements were rejected."""
        for kind, tally in self._tally.items():
            n = sum(tally.counts.values())
            if not tally.warned and tally.counts["reject"] > 0.5 * n:
                tally.warned = True
                warnings.warn(
                    f"{kind}: {tally.counts['reject']} of {n} measurements rejected by the gate "
                    "(FilterResult.health)",
                    GateWarning,
                    stacklevel=3,
                )


def known_kinds() -> set[str]:
    """The measurement kinds there are: of every Measurement subclass defined so far,
    and those of :data:`DEFAULT_GATES` (whose classes may not be imported yet).

    Examples
    --------
    >>> {"gnss_pos", "zupt", "pseudorange"} <= known_kinds()
    True
    """
    kinds = set(DEFAULT_GATES)
    todo: list[type] = [Measurement]
    while todo:
        cls = todo.pop()
        kinds.add(getattr(cls, "kind", ""))
        todo.extend(cls.__subclasses__())
    kinds.discard("measurement")
    return kinds


def fading_scale(
    P: NDArray[np.float64],
    H: NDArray[np.float64],
    R: NDArray[np.float64],
    nu: NDArray[np.float64],
    index: Iterable[int] | NDArray[np.intp],
    target: float,
    *,
    lambda_max: float = 1e12,
) -> tuple[float, NDArray[np.float64]] | None:
    """The smallest covariance inflation that lets a measurement pass the gate.

    With ``D = diag(d)``, ``d = sqrt(lambda)`` on ``index`` and 1 elsewhere, finds
    the smallest ``lambda >= 1`` with ``nu^T (H D P D H^T + R)^-1 nu <= target``.
    ``H D P D H^T = lambda A + sqrt(lambda) B + C`` (``A`` from the inflated
    states, ``C`` from the others, ``B`` their cross terms), so each trial is an
    ``m x m`` solve; the NIS decreases with ``lambda``, and bisection on
    ``log lambda`` finds it to 1e-3 relative.

    Parameters
    ----------
    P : ndarray, shape (n, n)
        The prior covariance.
    H, R, nu : ndarray, shapes (m, n), (m, m), (m,)
        The measurement's Jacobian, noise covariance and innovation.
    index : sequence of int
        The states to inflate (the filter uses the navigation blocks and the
        auxiliary receiver blocks).
    target : float
        The NIS to reach (the gate ``k_g``).
    lambda_max : float
        Largest inflation allowed.

    Returns
    -------
    (lambda, d) or None
        The factor and the scaling vector (``P <- d[:, None] * P * d[None, :]``),
        or None when even ``lambda_max`` does not bring the NIS to ``target``
        (the measurement hardly sees the inflated states, or its innovation is
        mostly its own noise).

    Examples
    --------
    >>> P = np.eye(2); H = np.array([[1.0, 0.0]]); R = np.array([[1.0]])
    >>> lam, d = fading_scale(P, H, R, np.array([10.0]), [0], 4.0)
    >>> round(lam, 2)  # 100 / (lam + 1) = 4
    24.0
    """
    idx = np.asarray(list(index) if not isinstance(index, np.ndarray) else index, dtype=np.intp)
    mask = np.zeros(P.shape[0], dtype=bool)
    mask[idx] = True
    Hn, Ho = H[:, mask], H[:, ~mask]
    A = Hn @ P[np.ix_(mask, mask)] @ Hn.T
    X = Hn @ P[np.ix_(mask, ~mask)] @ Ho.T
    B = X + X.T
    C = Ho @ P[np.ix_(~mask, ~mask)] @ Ho.T + R

    def nis(lam: float) -> float:
        S = lam * A + np.sqrt(lam) * B + C
        return float(nu @ np.linalg.solve(S, nu))

    if nis(lambda_max) > target * (1.0 + 1e-9):
        return None
    lo, hi = 0.0, np.log(lambda_max)  # bracket of log(lambda)
    if nis(1.0) <= target:
        hi = 0.0
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        if nis(float(np.exp(mid))) > target:
            lo = mid
        else:
            hi = mid
    lam = float(np.exp(hi))
    d = np.ones(P.shape[0])
    d[mask] = np.sqrt(lam)
    return lam, d
