"""Confidence intervals for a Monte Carlo encounter campaign.

An ACAS X-style evaluation flies a set of encounters with the avoidance logic on and the same encounters again with
it off, and reports the rate of an event (NMAC, loss of separation) in each arm and the risk ratio
``P(event | on) / P(event | off)``. A rate from a finite campaign needs an interval that behaves at the extremes
(zero events, every encounter an event), so the single proportions use the Wilson score interval or the exact
Clopper-Pearson interval. The risk ratio uses MOVER-R with Wilson components and the correlation of the paired arms:
the two arms share their encounters, so treating them as independent samples would misstate the interval.

All rates are dimensionless fractions of encounters; intervals are two-sided at ``confidence`` (0.95 = 95 %).

References:
    Wilson (1927), J. Am. Stat. Assoc. 22, 209-212 (score interval).
    Clopper & Pearson (1934), Biometrika 26, 404-413 (exact interval).
    Donner & Zou (2012), Stat. Methods Med. Res. 21, 347-359 (MOVER for ratios).
    Tang, Li & Tang (2012), Stat. Methods Med. Res. 21, 331-345 (MOVER for paired proportions).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["Interval", "clopper_pearson", "paired_counts", "risk_ratio_paired", "wilson"]


@dataclass(frozen=True)
class Interval:
    """A point estimate with its two-sided confidence interval.

    ``estimate``, ``low`` and ``high`` are None when the quantity is undefined (a proportion of 0 trials, a ratio
    whose reference arm has no events). ``high`` may be ``math.inf`` when the data do not bound the quantity above.
    """

    estimate: float | None
    """The point estimate (a proportion, or a ratio of proportions), or None when undefined."""
    low: float | None
    """The lower confidence limit, or None when undefined."""
    high: float | None
    """The upper confidence limit (possibly ``math.inf``), or None when undefined."""
    method: str
    """How the interval was computed: ``"wilson"``, ``"clopper-pearson"``, ``"mover-wilson-paired"``."""
    confidence: float
    """The two-sided confidence level, a fraction (0.95 = 95 %)."""

    def to_dict(self) -> dict:
        """The interval as a plain dict, for a JSON campaign summary.

        Floats are kept at full precision (no rounding); None stays None, an unbounded ``high`` stays ``math.inf``.

        Returns:
            ``{"estimate", "low", "high", "method", "confidence"}``.
        """
        return {"estimate": self.estimate, "low": self.low, "high": self.high, "method": self.method,
                "confidence": self.confidence}


def _check_confidence(confidence: float) -> float:
    """``confidence`` as a float, checked to lie in the open interval (0, 1)."""
    try:
        c = float(confidence)
    except (TypeError, ValueError):
        raise ValueError(f"confidence must be a number in (0, 1), got {confidence!r}") from None
    if not 0.0 < c < 1.0:  # also rejects NaN
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    return c


def _check_counts(k: int, n: int) -> tuple[int, int]:
    """``(k, n)`` as ints, checked to be integers with ``0 <= k <= n``."""
    try:
        k, n = operator.index(k), operator.index(n)
    except TypeError:
        raise ValueError(f"k and n must be integers, got k={k!r}, n={n!r}") from None
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    if k > n:
        raise ValueError(f"k must be <= n, got k={k}, n={n}")
    return k, n


@lru_cache(maxsize=64)
def _z(confidence: float) -> float:
    """The standard normal quantile of a two-sided interval at ``confidence`` (1.959963984540054 for 0.95)."""
    from scipy.stats import norm  # here, not at import: 0.7 s that a campaign's workers never need

    return float(norm.ppf(0.5 + 0.5 * confidence))


def _wilson_bounds(k: int, n: int, z: float) -> tuple[float, float]:
    """Wilson score limits of ``k / n`` for ``n > 0`` (Newcombe 1998's form); exactly 0 at k = 0, 1 at k = n."""
    p = k / n
    denom = 2.0 * (n + z * z)
    center = (2.0 * k + z * z) / denom
    delta = z / denom * math.sqrt(4.0 * n * p * (1.0 - p) + z * z)
    low = 0.0 if k == 0 else max(0.0, center - delta)
    high = 1.0 if k == n else min(1.0, center + delta)
    return low, high


def wilson(k: int, n: int, confidence: float = 0.95) -> Interval:
    """Wilson score interval for a binomial proportion ``k / n``.

    The interval inverts the score test, so unlike the Wald interval it stays inside [0, 1] and does not collapse
    to a point at ``k = 0`` or ``k = n``; its coverage is close to nominal for the small rates of a campaign.
    ``low`` is exactly 0 when ``k == 0`` and ``high`` exactly 1 when ``k == n``.

    Args:
        k: number of events (encounters with the event), ``0 <= k <= n``.
        n: number of trials (encounters flown), ``n >= 0``.
        confidence: two-sided confidence level in (0, 1).

    Returns:
        The :class:`Interval` (method ``"wilson"``); estimate, low and high are None when ``n == 0``.

    Raises:
        ValueError: ``k`` or ``n`` not integers, ``n < 0``, ``k < 0``, ``k > n``, or ``confidence`` not in (0, 1).
    """
    c = _check_confidence(confidence)
    k, n = _check_counts(k, n)
    if n == 0:
        return Interval(None, None, None, "wilson", c)
    low, high = _wilson_bounds(k, n, _z(c))
    return Interval(k / n, low, high, "wilson", c)


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> Interval:
    """Clopper-Pearson ("exact") interval for a binomial proportion ``k / n``.

    The limits are the beta quantiles ``Beta(alpha/2; k, n-k+1)`` and ``Beta(1-alpha/2; k+1, n-k)`` with
    ``alpha = 1 - confidence``: the interval is guaranteed to cover at least at the nominal level (it is
    conservative), which is why certification-style analyses quote it. ``low`` is 0 when ``k == 0`` and ``high`` is
    1 when ``k == n``.

    Args:
        k: number of events, ``0 <= k <= n``.
        n: number of trials, ``n >= 0``.
        confidence: two-sided confidence level in (0, 1).

    Returns:
        The :class:`Interval` (method ``"clopper-pearson"``); estimate, low and high are None when ``n == 0``.

    Raises:
        ValueError: ``k`` or ``n`` not integers, ``n < 0``, ``k < 0``, ``k > n``, or ``confidence`` not in (0, 1).
    """
    c = _check_confidence(confidence)
    k, n = _check_counts(k, n)
    if n == 0:
        return Interval(None, None, None, "clopper-pearson", c)
    from scipy.stats import beta  # see _z

    alpha = 1.0 - c
    low = 0.0 if k == 0 else float(beta.ppf(alpha / 2.0, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1.0 - alpha / 2.0, k + 1, n - k))
    return Interval(k / n, low, high, "clopper-pearson", c)


def _as_indicators(x: Sequence[bool], name: str) -> np.ndarray:
    """``x`` as a 1-D bool array; values must be bools or 0/1."""
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D sequence of bools, got shape {arr.shape}")
    if arr.dtype != np.bool_:
        if arr.size and not (np.issubdtype(arr.dtype, np.number) and np.isin(arr, (0, 1)).all()):
            raise ValueError(f"{name} must hold bools (or 0/1)")
        arr = arr.astype(bool)
    return arr


def paired_counts(on: Sequence[bool], off: Sequence[bool]) -> tuple[int, int, int, int]:
    """The 2x2 table of paired binary outcomes: the same encounters flown with avoidance on and off.

    Args:
        on: per encounter, whether the event happened with avoidance on (bools or 0/1).
        off: per encounter, whether it happened with avoidance off; same length and order as ``on``.

    Returns:
        ``(a, b, c, d)``: ``a`` encounters with the event in both arms, ``b`` in the on arm only, ``c`` in the off
        arm only, ``d`` in neither.

    Raises:
        ValueError: the lengths differ, or an input is not a 1-D sequence of bools / 0-1 values.
    """
    x1 = _as_indicators(on, "on")
    x0 = _as_indicators(off, "off")
    if x1.shape != x0.shape:
        raise ValueError(f"on and off must have the same length, got {x1.size} and {x0.size}")
    a = int(np.count_nonzero(x1 & x0))
    b = int(np.count_nonzero(x1 & ~x0))
    c = int(np.count_nonzero(~x1 & x0))
    d = x1.size - a - b - c
    return a, b, c, d


def _phi(a: int, b: int, c: int, d: int) -> float:
    """Phi coefficient (Pearson correlation of the paired indicators); 0 when an arm is constant."""
    den = float(a + b) * float(c + d) * float(a + c) * float(b + d)
    if den <= 0.0:
        return 0.0
    return (float(a) * d - float(b) * c) / math.sqrt(den)


def _mover_ratio_bounds(a: int, b: int, c: int, d: int, z: float) -> tuple[float, float]:
    """MOVER-R limits (L, U) of p1 / p0 from the paired table, for a + c > 0 (see :func:`risk_ratio_paired`)."""
    n = a + b + c + d
    p1, p0 = (a + b) / n, (a + c) / n
    l1, u1 = _wilson_bounds(a + b, n, z)
    l0, u0 = _wilson_bounds(a + c, n, z)
    r = _phi(a, b, c, d)

    # lower limit: (p0^2 - B^2) L^2 - 2 (p1 p0 - r A B) L + (p1^2 - A^2) = 0, A = p1 - l1, B = u0 - p0
    A, B = p1 - l1, u0 - p0
    half_b = p1 * p0 - r * A * B
    c_lo = p1 * p1 - A * A  # = l1 (2 p1 - l1) >= 0, zero iff l1 == 0 (no on-arm events)
    a_lo = p0 * p0 - B * B
    if c_lo <= 0.0:
        low = 0.0
    else:
        disc = max(half_b * half_b - a_lo * c_lo, 0.0)  # >= 0 in exact arithmetic: a root lies in [0, p1/p0]
        s = math.sqrt(disc)
        # (half_b - s) / a_lo, rationalised: the root in [0, p1/p0] for either sign of a_lo, and for a_lo == 0
        den = half_b + s
        low = c_lo / den if den > 0.0 else 0.0
    low = min(max(low, 0.0), p1 / p0)

    # upper limit: (p0^2 - D^2) U^2 - 2 (p1 p0 - r C D) U + (p1^2 - C^2) = 0, C = u1 - p1, D = p0 - l0
    C, D = u1 - p1, p0 - l0
    half_b = p1 * p0 - r * C * D
    c_hi = p1 * p1 - C * C
    a_hi = p0 * p0 - D * D  # = l0 (2 p0 - l0) > 0 whenever l0 > 0
    disc = half_b * half_b - a_hi * c_hi
    if a_hi <= 0.0 or disc < 0.0:
        high = math.inf
    else:
        high = max((half_b + math.sqrt(disc)) / a_hi, p1 / p0)
    return low, high


def risk_ratio_paired(on: Sequence[bool], off: Sequence[bool], confidence: float = 0.95) -> Interval:
    """Risk ratio ``P(event | avoidance on) / P(event | avoidance off)`` from paired encounters, by MOVER-R.

    The same ``n`` encounters are flown twice, so the outcomes form the paired table ``(a, b, c, d)`` of
    :func:`paired_counts` and the two rates ``p1 = (a + b) / n`` (on) and ``p0 = (a + c) / n`` (off) are
    correlated. MOVER-R (method of variance estimates recovery: Donner & Zou 2012; Tang, Li & Tang 2012 for paired
    proportions) builds the ratio's interval from each rate's own interval, here the Wilson intervals ``(l1, u1)``
    and ``(l0, u0)``, and the correlation ``r`` of the paired estimates, taken as the phi coefficient of the
    indicators ``r = (a d - b c) / sqrt((a + b)(c + d)(a + c)(b + d))`` (0 when the denominator is 0).

    Derivation. Fieller's argument applied to ``p1 - R p0``: with the variance of each rate recovered from the
    distance between its estimate and the relevant Wilson limit, the lower limit ``L`` satisfies::

        (p1 - L p0)^2 = (p1 - l1)^2 + L^2 (u0 - p0)^2 - 2 r L (p1 - l1)(u0 - p0)

    and the upper limit ``U``::

        (p1 - U p0)^2 = (u1 - p1)^2 + U^2 (p0 - l0)^2 - 2 r U (u1 - p1)(p0 - l0)

    With ``A = p1 - l1, B = u0 - p0`` (lower) or ``A = u1 - p1, B = p0 - l0`` (upper) both are the quadratic
    ``(p0^2 - B^2) R^2 - 2 (p1 p0 - r A B) R + (p1^2 - A^2) = 0``, with roots
    ``R = [(p1 p0 - r A B) -+ sqrt((p1 p0 - r A B)^2 - (p0^2 - B^2)(p1^2 - A^2))] / (p0^2 - B^2)``.
    At ``R = p1/p0`` the left side minus the right side is ``<= 0`` (the right side is a non-negative form for
    ``|r| <= 1``), so a root lies on each side of the estimate. ``L`` is the minus root, evaluated in the
    rationalised form ``(p1^2 - A^2) / ((p1 p0 - r A B) + sqrt(...))``: since ``p1^2 - A^2 = l1 (2 p1 - l1) >= 0``
    this is the root in ``[0, p1/p0]`` whatever the sign of ``p0^2 - B^2`` (which is negative when ``u0 > 2 p0``,
    i.e. few off-arm events). ``U`` is the plus root over ``p0^2 - (p0 - l0)^2 = l0 (2 p0 - l0)``. For ``r = 0``
    this reduces to Donner & Zou's independent-sample formula.

    Edge cases:
        * off-arm count ``a + c == 0`` (including ``n == 0``): the ratio is undefined; estimate, low and high are
          None.
        * on-arm count ``a + b == 0``: estimate 0 and low 0 (``l1 = 0``); high is finite and positive, from the
          same quadratic with ``p1 = 0``.
        * upper quadratic without a real root, or ``p0^2 - (p0 - l0)^2 <= 0``: high is ``math.inf`` (the data do
          not bound the ratio above). With Wilson components and ``a + c > 0`` this does not arise in exact
          arithmetic; it is a guard.
        * ``L`` is clamped to ``[0, p1/p0]`` and ``U`` to ``>= p1/p0`` against rounding.

    Args:
        on: per encounter, whether the event happened with avoidance on (bools or 0/1).
        off: per encounter, whether it happened with avoidance off, same encounters in the same order.
        confidence: two-sided confidence level in (0, 1).

    Returns:
        The :class:`Interval` of the ratio (method ``"mover-wilson-paired"``); estimate ``(a + b) / (a + c)``.

    Raises:
        ValueError: ``on`` and ``off`` differ in length or are not bool sequences, or ``confidence`` not in (0, 1).
    """
    conf = _check_confidence(confidence)
    a, b, c, d = paired_counts(on, off)
    method = "mover-wilson-paired"
    if a + c == 0:
        return Interval(None, None, None, method, conf)
    low, high = _mover_ratio_bounds(a, b, c, d, _z(conf))
    return Interval((a + b) / (a + c), low, high, method, conf)
