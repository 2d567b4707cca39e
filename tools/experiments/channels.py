"""Error-pattern samplers for the Monte Carlo engines, and the channels' exact model.

Patterns cover the transmitted bits only (data + CRC field), in wire order. Each frame is
independent; a Gilbert–Elliott frame starts in the stationary state, which is the
per-frame marginal of the bus's injector (bus/faults.py, the same channel,
GilbertElliottParams, whose injector keeps its state across frames).
"""

from __future__ import annotations

import numpy as np

from mrowa.bus.faults import GilbertElliottParams
from mrowa.errors import InputError


def ge_channel(**params: float) -> GilbertElliottParams:
    """The channel of an experiment point's `ge` table, its values checked."""
    ch = GilbertElliottParams(**params)
    for k in ("p_good_to_bad", "p_bad_to_good", "ber_good", "ber_bad"):
        v = getattr(ch, k)
        if not 0.0 <= v <= 1.0:
            raise InputError(f"--{k.replace('_', '-')} must be in [0, 1], got {v}")
    for k in ("p_good_to_bad", "p_bad_to_good"):
        if getattr(ch, k) == 0.0:
            raise InputError(f"--{k.replace('_', '-')} must be > 0 (a state never left)")
    return ch


def bsc_sparse(rng: np.random.Generator, frames: int, n: int, p: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Flipped bits of `frames` frames on a binary symmetric channel, as sorted
    (frame, bit) arrays. Gaps between successive flips in the frames x n bit stream are
    geometric, so the cost is O(flips), not O(bits): the engine's speed at low BER."""
    total = frames * n
    if p <= 0.0 or total == 0:
        e = np.empty(0, dtype=np.int64)
        return e, e
    if p >= 1.0:
        pos = np.arange(total, dtype=np.int64)
    else:
        mean = total * p
        chunks, last, need = [], -1, int(mean + 6 * np.sqrt(mean) + 16)
        while last < total:
            c = last + np.cumsum(rng.geometric(p, size=need), dtype=np.int64)
            chunks.append(c)
            last = int(c[-1])
            need = max(16, need // 8)
        pos = np.concatenate(chunks)
        pos = pos[:np.searchsorted(pos, total)]
    return np.divmod(pos, n)          # frame and bit in one pass (// and % are two)


def sparse_to_packed(frames_idx: np.ndarray, bits: np.ndarray, frames: int, n: int
                     ) -> np.ndarray:
    out = np.zeros((frames, n), dtype=np.uint8)
    out[frames_idx, bits] = 1
    return np.packbits(out, axis=1)


def bsc_packed(rng: np.random.Generator, frames: int, n: int, p: float) -> np.ndarray:
    """Packed error patterns (frames x ceil(n/8) uint8, wire order, padding zero)."""
    if p == 0.5 and n % 8 == 0:
        return rng.integers(0, 256, size=(frames, n // 8), dtype=np.uint8)
    return np.packbits(rng.random((frames, n)) < p, axis=1)


def ge_packed(rng: np.random.Generator, frames: int, n: int, ch: GilbertElliottParams
              ) -> np.ndarray:
    """Packed Gilbert–Elliott error patterns, one Markov step per bit, each frame from the
    stationary state."""
    bad = rng.random(frames) < ch.pi_bad
    hits = np.empty((frames, n), dtype=bool)
    for j in range(n):
        hits[:, j] = rng.random(frames) < np.where(bad, ch.ber_bad, ch.ber_good)
        u = rng.random(frames)
        bad = np.where(bad, u >= ch.p_bad_to_good, u < ch.p_good_to_bad)
    return np.packbits(hits, axis=1)


def exact_markov_pud(cols: np.ndarray, width: int, channel: GilbertElliottParams | float
                     ) -> float | None:
    """Exact P_ud on a BSC (a float BER) or a Gilbert–Elliott channel by dynamic
    programming over (channel state, syndrome): 2 x 2^r probabilities stepped bit by bit.
    Mass that has seen no error yet is kept apart, so P_ud is read off directly, not as
    a difference of two numbers near 1. None above r = 20 (2^r states too many)."""
    if width > 20:
        return None
    if isinstance(channel, GilbertElliottParams):
        eps = np.array([channel.ber_good, channel.ber_bad])
        T = np.array([[1 - channel.p_good_to_bad, channel.p_good_to_bad],
                      [channel.p_bad_to_good, 1 - channel.p_bad_to_good]])
        start = np.array([1 - channel.pi_bad, channel.pi_bad])
    else:
        eps, T, start = np.array([float(channel)]), np.ones((1, 1)), np.ones(1)
    m = 1 << width
    idx = np.arange(m, dtype=np.uint64)
    clean = start.copy()
    dirty = np.zeros((len(eps), m))
    for v in cols:
        flip = (idx ^ v).astype(np.int64)
        d = (1 - eps)[:, None] * dirty + eps[:, None] * dirty[:, flip]
        d[:, int(v)] += eps * clean
        clean = clean * (1 - eps)
        dirty = T.T @ d
        clean = T.T @ clean
    return float(dirty[:, 0].sum())
