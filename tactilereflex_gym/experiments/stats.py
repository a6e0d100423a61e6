"""Small exact statistics for success counts: Wilson score intervals and Fisher's exact test.

Written out with exact hypergeometric sums (``math.comb``) so that no SciPy is needed; the numbers
match ``scipy.stats.fisher_exact`` and ``statsmodels`` ``proportion_confint(method="wilson")``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

ERR_COUNTS = "success counts must satisfy 0 <= k <= n with n >= 1, got k={k}, n={n}"
ERR_ALTERNATIVE = "alternative must be one of {choices}, got {alternative!r}"
ERR_CONFIDENCE = "confidence must be in (0, 1), got {confidence!r}"

ALTERNATIVES = ("two-sided", "greater", "less")

# Relative tolerance when comparing table probabilities in the two-sided test: tables whose
# probability equals the observed one up to rounding must count as "as extreme" (as SciPy does).
_REL_TOL = 1e-7


def _check_counts(k: int, n: int) -> None:
    if isinstance(k, bool) or isinstance(n, bool) or not (
        isinstance(k, numbers.Integral) and isinstance(n, numbers.Integral)
    ):
        raise ValueError(ERR_COUNTS.format(k=k, n=n))
    if n < 1 or not 0 <= k <= n:
        raise ValueError(ERR_COUNTS.format(k=k, n=n))


def _normal_quantile(p: float) -> float:
    """Inverse standard normal CDF by bisection on ``math.erf`` (exact to ~1e-12, no SciPy)."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n``."""
    _check_counts(k, n)
    k, n = int(k), int(n)
    if not 0.0 < confidence < 1.0:
        raise ValueError(ERR_CONFIDENCE.format(confidence=confidence))
    z = _normal_quantile(0.5 + confidence / 2.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


@dataclass(frozen=True)
class FisherResult:
    """Result of :func:`fisher_exact` on the 2x2 table [[k1, n1-k1], [k2, n2-k2]]."""

    p_value: float
    odds_ratio: float
    alternative: str


def _hypergeom_pmf(x: int, n1: int, n2: int, total_success: int) -> float:
    return math.comb(n1, x) * math.comb(n2, total_success - x) / math.comb(n1 + n2, total_success)


def fisher_exact(k1: int, n1: int, k2: int, n2: int, alternative: str = "two-sided") -> FisherResult:
    """Fisher's exact test of success ``k1/n1`` (group 1) against ``k2/n2`` (group 2).

    ``alternative="greater"`` tests whether group 1 succeeds more often than group 2. The
    two-sided p-value sums every table at most as probable as the observed one (SciPy's rule).
    """
    _check_counts(k1, n1)
    _check_counts(k2, n2)
    k1, n1, k2, n2 = int(k1), int(n1), int(k2), int(n2)
    if alternative not in ALTERNATIVES:
        raise ValueError(ERR_ALTERNATIVE.format(choices=ALTERNATIVES, alternative=alternative))
    total = k1 + k2
    lo, hi = max(0, total - n2), min(n1, total)
    pmf = {x: _hypergeom_pmf(x, n1, n2, total) for x in range(lo, hi + 1)}
    if alternative == "greater":
        p = sum(v for x, v in pmf.items() if x >= k1)
    elif alternative == "less":
        p = sum(v for x, v in pmf.items() if x <= k1)
    else:
        observed = pmf[k1]
        p = sum(v for v in pmf.values() if v <= observed * (1 + _REL_TOL))
    f1, f2 = n1 - k1, n2 - k2
    if f1 * k2 == 0:
        odds = math.inf if k1 * f2 > 0 else math.nan
    else:
        odds = (k1 * f2) / (f1 * k2)
    return FisherResult(p_value=min(1.0, p), odds_ratio=odds, alternative=alternative)


def mean_sd(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof=1; 0 for a single value) ignoring NaNs."""
    clean = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not clean:
        return math.nan, math.nan
    m = sum(clean) / len(clean)
    if len(clean) < 2:
        return m, 0.0
    var = sum((v - m) ** 2 for v in clean) / (len(clean) - 1)
    return m, math.sqrt(var)


def format_mean_sd(values: Sequence[float], digits: int = 1, scale: float = 1.0, suffix: str = "") -> str:
    """``"m ± s"`` with ``digits`` decimals (``"—"`` when there is no finite value)."""
    m, s = mean_sd([v * scale for v in values if v is not None])
    if not math.isfinite(m):
        return "—"
    return f"{m:.{digits}f} ± {s:.{digits}f}{suffix}"


def format_count(k: int, n: int, wilson: bool = True) -> str:
    """``"k/n [lo, hi]"`` with the 95 % Wilson interval in per cent."""
    if n == 0:
        return "—"
    if not wilson:
        return f"{k}/{n}"
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} [{100 * lo:.0f}–{100 * hi:.0f} %]"


def format_p(p: float) -> str:
    """A p-value as a paper would print it."""
    if not math.isfinite(p):
        return "n/a"
    if p < 0.001:
        return f"{p:.1e}"
    return f"{p:.3f}"
