"""uavcosim.campaign.stats: campaign confidence intervals checked against independent numbers.

Single proportions are compared with SciPy's own ``binomtest(...).proportion_ci`` (a separate implementation: its
exact interval is found by root finding, not beta quantiles). The paired risk ratio is checked by substituting its
limits back into the Fieller-type conditions (with the correlation from ``np.corrcoef`` and the Wilson limits from
SciPy), against Donner & Zou's closed form when the correlation is 0, and by simulated coverage.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from uavcosim.campaign.stats import Interval, clopper_pearson, paired_counts, risk_ratio_paired, wilson

Z95 = 1.959963984540054

CASES = [(0, 1), (1, 1), (0, 2), (1, 2), (0, 10), (3, 10), (10, 10), (0, 2000), (1, 2000), (17, 2000), (1000, 2000),
         (1999, 2000), (2000, 2000), (5, 37)]


def _table(a: int, b: int, c: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """(on, off) indicator arrays realising the paired table (a, b, c, d), in a shuffled order."""
    on = np.array([True] * a + [True] * b + [False] * c + [False] * d)
    off = np.array([True] * a + [False] * b + [True] * c + [False] * d)
    perm = np.random.default_rng(7).permutation(on.size)
    return on[perm], off[perm]


def _scipy_wilson(k: int, n: int) -> tuple[float, float]:
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return ci.low, ci.high


def _fieller_residuals(on: np.ndarray, off: np.ndarray, L: float, U: float) -> tuple[float, float]:
    """LHS - RHS of the lower and upper MOVER conditions, from independently computed ingredients."""
    n = on.size
    p1, p0 = on.mean(), off.mean()
    l1, u1 = _scipy_wilson(int(on.sum()), n)
    l0, u0 = _scipy_wilson(int(off.sum()), n)
    if on.all() or not on.any() or off.all() or not off.any():
        r = 0.0
    else:
        r = np.corrcoef(on.astype(float), off.astype(float))[0, 1]
    res_lo = (p1 - L * p0) ** 2 - ((p1 - l1) ** 2 + L**2 * (u0 - p0) ** 2 - 2 * r * L * (p1 - l1) * (u0 - p0))
    res_hi = (p1 - U * p0) ** 2 - ((u1 - p1) ** 2 + U**2 * (p0 - l0) ** 2 - 2 * r * U * (u1 - p1) * (p0 - l0))
    return res_lo, res_hi


# ---------------------------------------------------------------- single proportions


@pytest.mark.parametrize(("k", "n"), CASES)
def test_wilson_matches_scipy(k, n):
    iv = wilson(k, n)
    lo, hi = _scipy_wilson(k, n)
    assert iv.estimate == k / n
    assert iv.low == pytest.approx(lo, abs=1e-12, rel=0)
    assert iv.high == pytest.approx(hi, abs=1e-12, rel=0)
    assert (iv.method, iv.confidence) == ("wilson", 0.95)


@pytest.mark.parametrize(("k", "n"), CASES)
def test_clopper_pearson_matches_scipy_exact(k, n):
    iv = clopper_pearson(k, n)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert iv.estimate == k / n
    assert iv.low == pytest.approx(ci.low, abs=1e-12, rel=0)
    assert iv.high == pytest.approx(ci.high, abs=1e-12, rel=0)
    assert iv.method == "clopper-pearson"


def test_other_confidence_levels_match_scipy():
    for conf in (0.8, 0.9, 0.99):
        w = wilson(7, 50, conf)
        e = clopper_pearson(7, 50, conf)
        sw = binomtest(7, 50).proportion_ci(confidence_level=conf, method="wilson")
        se = binomtest(7, 50).proportion_ci(confidence_level=conf, method="exact")
        assert (w.low, w.high) == pytest.approx((sw.low, sw.high), abs=1e-12, rel=0)
        assert (e.low, e.high) == pytest.approx((se.low, se.high), abs=1e-12, rel=0)
        assert w.confidence == conf


def test_wilson_zero_events_hand_computed():
    # k = 0: centre z^2 / (2 (n + z^2)) and half-width equal, so low = 0 and high = z^2 / (n + z^2)
    iv = wilson(0, 10)
    assert iv.low == 0.0
    assert iv.high == pytest.approx(Z95**2 / (10 + Z95**2), abs=1e-15, rel=0)
    assert iv.high == pytest.approx(0.277533, abs=1e-6)


def test_extremes_are_exact_bounds():
    for fn in (wilson, clopper_pearson):
        assert fn(0, 25).low == 0.0
        assert fn(25, 25).high == 1.0
        iv = fn(3, 25)
        assert 0.0 < iv.low < 3 / 25 < iv.high < 1.0
    # the exact interval is wider than Wilson's here (it is conservative)
    assert clopper_pearson(3, 25).high > wilson(3, 25).high


def test_zero_trials_is_undefined():
    for fn, method in ((wilson, "wilson"), (clopper_pearson, "clopper-pearson")):
        iv = fn(0, 0)
        assert (iv.estimate, iv.low, iv.high, iv.method) == (None, None, None, method)


@pytest.mark.parametrize(("k", "n"), [(3, 2), (-1, 5), (0, -1), (1.5, 3), (1, 3.0)])
def test_bad_counts_raise(k, n):
    with pytest.raises(ValueError):
        wilson(k, n)
    with pytest.raises(ValueError):
        clopper_pearson(k, n)


@pytest.mark.parametrize("conf", [0.0, 1.0, -0.5, 1.5, 95, float("nan")])
def test_bad_confidence_raises(conf):
    with pytest.raises(ValueError):
        wilson(1, 10, conf)
    with pytest.raises(ValueError):
        clopper_pearson(1, 10, conf)
    with pytest.raises(ValueError):
        risk_ratio_paired([True, False], [True, True], conf)


def test_to_dict_keeps_full_floats_and_none():
    iv = wilson(1, 3)
    d = iv.to_dict()
    assert d == {"estimate": 1 / 3, "low": iv.low, "high": iv.high, "method": "wilson", "confidence": 0.95}
    assert d["estimate"] == 1 / 3  # not rounded
    assert wilson(0, 0).to_dict() == {"estimate": None, "low": None, "high": None, "method": "wilson",
                                      "confidence": 0.95}


# ---------------------------------------------------------------- paired counts


def test_paired_counts():
    on = [True, True, False, False, True, False, False]
    off = [True, False, True, False, True, True, False]
    assert paired_counts(on, off) == (2, 1, 2, 2)
    assert paired_counts(np.array([1, 0, 1]), np.array([0, 0, 1])) == (1, 1, 0, 1)
    assert paired_counts([], []) == (0, 0, 0, 0)
    assert all(type(x) is int for x in paired_counts(on, off))


def test_paired_counts_rejects_bad_input():
    with pytest.raises(ValueError):
        paired_counts([True, False], [True])
    with pytest.raises(ValueError):
        risk_ratio_paired([True, False, True], [True, False])
    with pytest.raises(ValueError):
        paired_counts([0, 2], [1, 0])
    with pytest.raises(ValueError):
        paired_counts([[True]], [[False]])


# ---------------------------------------------------------------- risk ratio


TABLES = [(2, 8, 18, 72), (5, 3, 20, 272), (20, 2, 40, 238), (0, 6, 30, 264), (1, 0, 1, 298), (3, 1, 0, 296),
          (40, 10, 5, 45), (1, 1, 0, 0), (0, 1, 3, 0), (60, 0, 0, 240)]


@pytest.mark.parametrize("table", [t for t in TABLES if t[0] + t[2] > 0])
def test_risk_ratio_satisfies_its_conditions(table):
    a, b, c, d = table
    on, off = _table(*table)
    assert paired_counts(on, off) == table
    iv = risk_ratio_paired(on, off)
    assert iv.method == "mover-wilson-paired" and iv.confidence == 0.95
    assert iv.estimate == (a + b) / (a + c)
    assert 0.0 <= iv.low <= iv.estimate <= iv.high < math.inf
    res_lo, res_hi = _fieller_residuals(on, off, iv.low, iv.high)
    assert abs(res_hi) < 1e-9
    if iv.low > 0.0:
        assert abs(res_lo) < 1e-9
    else:  # clamped at 0 only when there are no on-arm events (then L = 0 is the root itself)
        assert a + b == 0 and abs(res_lo) < 1e-12


def test_risk_ratio_uncorrelated_matches_donner_zou_closed_form():
    # a d = b c: phi = 0, MOVER-R reduces to Donner & Zou (2012)'s independent-sample formula
    table = (2, 8, 18, 72)
    on, off = _table(*table)
    assert np.corrcoef(on, off)[0, 1] == pytest.approx(0.0, abs=1e-12)
    iv = risk_ratio_paired(on, off)
    p1, p0 = 0.1, 0.2
    l1, u1 = _scipy_wilson(10, 100)
    l0, u0 = _scipy_wilson(20, 100)
    L = (p1 * p0 - math.sqrt((p1 * p0) ** 2 - l1 * u0 * (2 * p1 - l1) * (2 * p0 - u0))) / (u0 * (2 * p0 - u0))
    U = (p1 * p0 + math.sqrt((p1 * p0) ** 2 - u1 * l0 * (2 * p1 - u1) * (2 * p0 - l0))) / (l0 * (2 * p0 - l0))
    assert iv.estimate == 0.5
    assert iv.low == pytest.approx(L, rel=1e-10)
    assert iv.high == pytest.approx(U, rel=1e-10)


def test_positive_correlation_narrows_the_interval():
    # same margins (p1 = 0.1, p0 = 0.2, n = 100), concordant pairs: the paired interval must be narrower
    ind = risk_ratio_paired(*_table(2, 8, 18, 72))
    cor = risk_ratio_paired(*_table(9, 1, 11, 79))
    assert cor.estimate == ind.estimate == 0.5
    assert ind.low < cor.low < 0.5 < cor.high < ind.high


def test_risk_ratio_no_off_arm_events_is_undefined():
    iv = risk_ratio_paired(*_table(0, 4, 0, 96))
    assert (iv.estimate, iv.low, iv.high) == (None, None, None)
    assert risk_ratio_paired([], []).estimate is None
    assert risk_ratio_paired([False] * 5, [False] * 5).high is None


def test_risk_ratio_no_on_arm_events():
    on, off = _table(0, 0, 30, 270)
    iv = risk_ratio_paired(on, off)
    assert iv.estimate == 0.0 and iv.low == 0.0
    assert 0.0 < iv.high < math.inf
    # with p1 = 0, r = 0 the upper condition gives U = u1 / sqrt(l0 (2 p0 - l0))
    _, u1 = _scipy_wilson(0, 300)
    l0, _ = _scipy_wilson(30, 300)
    assert iv.high == pytest.approx(u1 / math.sqrt(l0 * (0.2 - l0)), rel=1e-10)
    assert abs(_fieller_residuals(on, off, iv.low, iv.high)[1]) < 1e-12


def test_risk_ratio_is_deterministic():
    on, off = _table(20, 2, 40, 238)
    first = risk_ratio_paired(on, off)
    assert risk_ratio_paired(on, off) == first
    assert risk_ratio_paired(list(on), list(off)) == first
    assert risk_ratio_paired(on, off).to_dict() == first.to_dict()
    assert wilson(17, 2000) == wilson(17, 2000)
    assert clopper_pearson(17, 2000) == clopper_pearson(17, 2000)
    assert isinstance(first, Interval)


def test_higher_confidence_is_wider():
    on, off = _table(20, 2, 40, 238)
    i90, i95, i99 = (risk_ratio_paired(on, off, c) for c in (0.90, 0.95, 0.99))
    assert i99.low < i95.low < i90.low < i90.estimate < i90.high < i95.high < i99.high


# ---------------------------------------------------------------- coverage by simulation


def test_mover_paired_coverage():
    rng = np.random.default_rng(12345)
    reps, n = 2000, 300
    p_off, p_on_given_off, p_on_given_no = 0.3, 0.2, 0.02
    true_ratio = (p_off * p_on_given_off + (1 - p_off) * p_on_given_no) / p_off
    off = rng.random((reps, n)) < p_off
    on = rng.random((reps, n)) < np.where(off, p_on_given_off, p_on_given_no)
    covered = 0
    for i in range(reps):
        iv = risk_ratio_paired(on[i], off[i])
        covered += iv.low <= true_ratio <= iv.high
    coverage = covered / reps
    assert 0.93 <= coverage <= 0.97, coverage


def test_wilson_coverage():
    rng = np.random.default_rng(12345)
    p, n, reps = 0.05, 200, 2000
    ks = rng.binomial(n, p, size=reps)
    covered = sum(iv.low <= p <= iv.high for iv in (wilson(int(k), n) for k in ks))
    coverage = covered / reps
    assert 0.93 <= coverage <= 0.975, coverage
