"""Stratified estimator of P_ud for rates far below plain Monte Carlo's reach.

P_ud = Σ_w P(W = w) q_w, with W ~ Binomial(n, p) known exactly and q_w = P(a uniform
weight-w pattern escapes) = A_w / C(n, w). Light strata (C(n, w) ≤ EXHAUSTIVE) are
enumerated, so they carry no variance; the rest are sampled, a pilot first, then the
budget shared by Neyman allocation (∝ P(W = w) sqrt(q(1-q)), q from the pilot with a
Laplace prior). Heavier strata are dropped once P(W > w) is below 1e-4 of the first
escaping stratum's contribution (or 1e-30); that mass is added to the upper bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mrowa.tools.experiments.pud import binom_pmf, poisson_z

EXHAUSTIVE = 2_000_000
TAIL = 1e-30
REL_TAIL = 1e-4
CHUNK = 1 << 20


@dataclass
class Stratum:
    w: int
    prob: float             # P(W = w)
    samples: int
    escapes: int
    exhaustive: bool

    @property
    def q(self) -> float:
        return self.escapes / self.samples if self.samples else 0.0


@dataclass
class StratifiedResult:
    estimate: float
    se: float
    ci_low: float
    ci_high: float
    samples: int
    strata: list[Stratum] = field(default_factory=list)

    def zscore(self, exact: float) -> float | None:
        return (self.estimate - exact) / self.se if self.se > 0 else None

    def _sampled(self, A) -> tuple[float, float, float]:
        """The sampled strata's part if the exact weights are right (q_w = A_w / C(n, w)):
        its mean, its variance, and what the samples made of it."""
        n = len(A) - 1
        mean = var = seen = 0.0
        for st in self.strata:
            if not st.exhaustive and st.samples:
                q = A[st.w] / math.comb(n, st.w)
                mean += st.prob * q
                var += st.prob ** 2 * q * (1 - q) / st.samples
                seen += st.prob * st.q
        return mean, var, seen

    def null_zscore(self, A, exact: float) -> float | None:
        """z against the exact value with the variance the estimator has if the exact
        weights are right, as the plain Monte Carlo z uses exact(1 - exact)/N: not swayed
        by a stratum that saw few escapes by chance."""
        _, var, _ = self._sampled(A)
        return (self.estimate - exact) / math.sqrt(var) if var > 0 else None

    def poisson_zscore(self, A, exact: float) -> float | None:
        """The same comparison as a count's: the sampled strata's part of the estimate,
        matched in mean and variance to a scaled Poisson count, then pud.poisson_z. A part
        carried by few escapes is skewed, and the normal z overstates how rare its upward
        excursions are (docs/experiments.md, --check)."""
        mean, var, seen = self._sampled(A)
        if var <= 0 or mean <= 0:
            return None
        lam = mean * mean / var                # the escapes such a count expects
        return poisson_z(lam * seen / mean, lam)


def _subset_syndromes(cols: np.ndarray, w: int) -> np.ndarray:
    """Syndromes of every w-subset, built from (w-1)-subsets by largest position."""
    n = len(cols)
    level, ends = cols.copy(), np.arange(n + 1)
    for _ in range(w - 1):
        parts = [level[:ends[j]] ^ cols[j] for j in range(n)]
        ends = np.concatenate(([0], np.cumsum([len(p) for p in parts])))
        level = np.concatenate(parts) if parts else level[:0]
    return level


def sample_weight(cols: np.ndarray, w: int, m: int, rng: np.random.Generator) -> int:
    """Escapes among m uniform weight-w patterns."""
    n = len(cols)
    escapes = 0
    while m > 0:
        k = min(m, CHUNK)
        if 4 * w <= n:              # draw positions, redraw rows with a repeat
            pos = rng.integers(0, n, size=(k, w))
            while True:
                srt = np.sort(pos, axis=1)
                dup = (srt[:, 1:] == srt[:, :-1]).any(axis=1) if w > 1 else np.zeros(k, bool)
                if not dup.any():
                    break
                pos[dup] = rng.integers(0, n, size=(int(dup.sum()), w))
        else:                       # a random w-subset: the w smallest of random keys
            pos = np.argpartition(rng.random((k, n)), w - 1, axis=1)[:, :w]
        s = np.bitwise_xor.reduce(cols[pos], axis=1)
        escapes += int((s == 0).sum())
        m -= k
    return escapes


def estimate(cols: np.ndarray, p: float, budget: int, rng: np.random.Generator,
             hd: int | None = None) -> StratifiedResult:
    """`hd`, when known (an exact HD search), marks strata below it as q = 0: a theorem,
    not an estimate, and it spares the budget for the strata that matter."""
    n = len(cols)
    probs = [binom_pmf(n, w, p) for w in range(n + 1)]
    pilot = max(10_000, budget // 50)
    strata: list[Stratum] = []
    first = 0.0                          # contribution of the lightest stratum that escapes
    tail = 0.0
    for w in range(1, n + 1):
        rest = math.fsum(probs[w + 1:])
        if hd is not None and w < hd:
            st = Stratum(w, probs[w], 0, 0, True)
        elif math.comb(n, w) <= EXHAUSTIVE:
            s = _subset_syndromes(cols, w)
            st = Stratum(w, probs[w], len(s), int((s == 0).sum()), True)
        else:
            st = Stratum(w, probs[w], pilot, sample_weight(cols, w, pilot, rng), False)
        strata.append(st)
        if not first and st.escapes:
            first = st.prob * st.q
        # stop once what is left cannot matter: below 1e-4 of the first contribution
        if rest <= TAIL or (first and rest <= REL_TAIL * first):
            tail = rest
            break
    sampled = [st for st in strata if not st.exhaustive]
    left = budget - pilot * len(sampled)
    if sampled and left > 0:
        q_prior = [(st.escapes + 1) / (st.samples + 2) for st in sampled]
        share = np.array([st.prob * math.sqrt(q * (1 - q)) for st, q in zip(sampled, q_prior)])
        for st, f in zip(sampled, share / share.sum()):
            extra = int(left * f)
            if extra:
                st.escapes += sample_weight(cols, st.w, extra, rng)
                st.samples += extra
    est = math.fsum(st.prob * st.q for st in strata)
    var = math.fsum(st.prob ** 2 * st.q * (1 - st.q) / st.samples for st in sampled)
    se = math.sqrt(var)
    # a sampled stratum with no escape still bounds q by 3/M (rule of three)
    zero_bound = math.fsum(st.prob * 3.0 / st.samples for st in sampled if st.escapes == 0)
    lo = max(0.0, est - 1.959963984540054 * se)
    hi = est + 1.959963984540054 * se + zero_bound + tail
    return StratifiedResult(est, se, lo, hi, sum(st.samples for st in strata), strata)
