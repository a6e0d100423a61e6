"""Exact statistics: Fisher's exact test and Wilson intervals against textbook values."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tactilereflex_gym.experiments import stats


def test_fisher_lady_tasting_tea():
    # Fisher's own example: 4/4 vs 0/4, one-sided p = 1/70, two-sided 2/70
    assert stats.fisher_exact(4, 4, 0, 4, "greater").p_value == pytest.approx(1 / 70)
    assert stats.fisher_exact(4, 4, 0, 4).p_value == pytest.approx(2 / 70)


def test_fisher_paper_ablation_and_pour_claims():
    # paper: D 5/5 vs pooled A/B/C 1/15, p < 0.001 (= C(6,5)/C(20,5))
    assert stats.fisher_exact(5, 5, 1, 15).p_value == pytest.approx(6 / 15504)
    # paper: reflex 9/10 vs frozen 0/10, p < 0.001
    assert stats.fisher_exact(9, 10, 0, 10).p_value < 0.001


def test_fisher_scipy_documented_example():
    # scipy.stats.fisher_exact([[6, 2], [1, 4]]) -> statistic 12.0, pvalue 0.10256... (= 4/39)
    res = stats.fisher_exact(6, 8, 1, 5)
    assert res.odds_ratio == pytest.approx(12.0)
    assert res.p_value == pytest.approx(4 / 39)


def test_fisher_identical_groups_is_one():
    assert stats.fisher_exact(3, 6, 3, 6).p_value == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 25), st.integers(1, 25), st.data())
def test_fisher_tails_are_consistent(n1, n2, data):
    k1 = data.draw(st.integers(0, n1))
    k2 = data.draw(st.integers(0, n2))
    g = stats.fisher_exact(k1, n1, k2, n2, "greater").p_value
    le = stats.fisher_exact(k1, n1, k2, n2, "less").p_value
    two = stats.fisher_exact(k1, n1, k2, n2).p_value
    point = stats._hypergeom_pmf(k1, n1, n2, k1 + k2)
    assert g + le - point == pytest.approx(1.0, abs=1e-9)
    assert 0.0 <= two <= 1.0
    assert two >= min(g, le) - 1e-12
    assert stats.fisher_exact(k2, n2, k1, n1).p_value == pytest.approx(two, abs=1e-9)


def test_wilson_textbook_values():
    lo, hi = stats.wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = stats.wilson_interval(5, 5)
    assert lo == pytest.approx(0.5655, abs=1e-4) and hi == 1.0
    lo, hi = stats.wilson_interval(7, 50)
    assert (lo, hi) == (pytest.approx(0.0695, abs=1e-4), pytest.approx(0.2619, abs=1e-4))


def test_wilson_narrows_with_n():
    w5 = stats.wilson_interval(3, 5)
    w50 = stats.wilson_interval(30, 50)
    assert w50[1] - w50[0] < w5[1] - w5[0]


@pytest.mark.parametrize("k,n", [(-1, 5), (6, 5), (0, 0), (1.5, 3), (True, 3)])
def test_bad_counts_raise(k, n):
    with pytest.raises(ValueError, match="success counts must satisfy"):
        stats.wilson_interval(k, n)
    with pytest.raises(ValueError, match="success counts must satisfy"):
        stats.fisher_exact(k, n, 1, 2)


def test_bad_alternative_raises():
    with pytest.raises(ValueError, match="alternative must be one of"):
        stats.fisher_exact(1, 2, 1, 2, "bigger")


def test_mean_sd_and_formatting():
    m, s = stats.mean_sd([1.0, 2.0, 3.0, float("nan")])
    assert m == pytest.approx(2.0) and s == pytest.approx(1.0)
    assert stats.mean_sd([4.0]) == (4.0, 0.0)
    assert math.isnan(stats.mean_sd([])[0])
    assert stats.format_mean_sd([3800, 3800], 0) == "3800 ± 0"
    assert stats.format_count(5, 5).startswith("5/5 [57–100 %]")
    assert stats.format_p(0.0003869) == "3.9e-04"
