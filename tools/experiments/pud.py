"""P_ud(p) from a weight distribution, and the statistics the tables report.

P_ud(p) = Σ_{w≥1} A_w p^w (1-p)^(n-w). Terms are formed in log space (A_w is a huge
integer, p^w underflows for small p) and summed with math.fsum; `pud_fraction` gives the
exact rational value for checks.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Sequence


def pud(A: Sequence[int], p: float) -> float:
    n = len(A) - 1
    if p <= 0.0:
        return 0.0
    if p >= 1.0:
        return float(A[n]) if n else 0.0
    lp, lq = math.log(p), math.log1p(-p)
    return math.fsum(math.exp(math.log(a) + w * lp + (n - w) * lq)
                     for w, a in enumerate(A) if w and a)


def pud_fraction(A: Sequence[int], p: Fraction) -> Fraction:
    n = len(A) - 1
    return sum((a * p ** w * (1 - p) ** (n - w) for w, a in enumerate(A) if w and a),
               Fraction(0))


def binom_pmf(n: int, w: int, p: float) -> float:
    """P(W = w) for W ~ Binomial(n, p), in log space."""
    if p <= 0.0:
        return 1.0 if w == 0 else 0.0
    if p >= 1.0:
        return 1.0 if w == n else 0.0
    lc = math.lgamma(n + 1) - math.lgamma(w + 1) - math.lgamma(n - w + 1)
    return math.exp(lc + w * math.log(p) + (n - w) * math.log1p(-p))


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95% Wilson score interval for k successes in n trials."""
    if n <= 0:
        return 0.0, 1.0
    ph = k / n
    den = 1 + z * z / n
    mid = (ph + z * z / (2 * n)) / den
    half = z * math.sqrt(ph * (1 - ph) / n + z * z / (4 * n * n)) / den
    # the closed ends are exact: rounding must not invent a rate above 0 or below 1
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))


def poisson_z(observed: float, expected: float) -> float:
    """A count's z by Anscombe's root transform, 2(sqrt(x + 3/8) - sqrt(lambda + 1/8)). Its
    normal tail at a 1e-3 excess is the count's own, a little above it (within 20 % from
    30 expected, 40 % at 10), where (x - lambda)/sqrt(lambda) makes the excess 1.5 to 10
    times rarer than it is: 101 seen at 71.2 expected is 5.1e-4 one-sided by the Poisson
    sum; this z, 3.25, says 5.8e-4; the plain z, 3.53, says 2.1e-4."""
    return 2.0 * (math.sqrt(max(observed, 0.0) + 0.375) - math.sqrt(expected + 0.125))


def family_z_bound(m: int, alpha: float) -> float:
    """The |z| that m normal z-scores all stay below with probability 1 - alpha
    (Bonferroni, two-sided)."""
    from statistics import NormalDist
    return NormalDist().inv_cdf(1.0 - alpha / (2 * max(m, 1)))


def zscore(k: int, n: int, exact: float) -> float | None:
    """(measured - exact) / sqrt(exact (1 - exact) / n); None when exact is 0 or 1."""
    if n <= 0 or exact <= 0.0 or exact >= 1.0:
        return None
    return (k / n - exact) / math.sqrt(exact * (1 - exact) / n)
