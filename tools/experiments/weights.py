"""Exact weight distribution of a CRC code shortened to k data bits.

The code C (length n = k + r) is the null space of the r x n parity-check matrix H whose
columns are the syndrome columns. Its dual is the row space of H: 2^r words, enumerated
with numpy (each word a packed bit row, built by doubling: D <- D ∪ (D XOR h_i)). The
MacWilliams identity turns the dual's weight counts B_j into C's:
    A(z) = 2^-r Σ_j B_j (1 + z)^(n-j) (1 - z)^j,
all in Python integers, because A_w reaches ~2^k and floats would lose it.
For r = 32 the dual has 2^32 words: too many to hold. Then the code itself is enumerated
(2^k words) when k is small enough; otherwise, only when asked (`slow=True`, ~1.5 min for
CRC-32 at 120 data bits), the dual is enumerated in halves: word(u) = lo(u_lo) XOR
hi(u_hi), 2^16 x 2^16 combinations streamed through popcount. Else no exact
distribution is claimed (None).
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrowa.errors import InputError
from mrowa.firmware.protocol.crc import lookup
from mrowa.tools.experiments.linear import poly_columns

MAX_DUAL_BITS = 24          # 2^24 dual words x n bits: seconds, and memory we have
MAX_CODE_BITS = 24          # the same budget for enumerating the code directly


@dataclass(frozen=True)
class Weights:
    """A_w for w = 0..n of one code, exact integers, and how they were obtained."""

    crc: str
    data_bits: int
    width: int
    A: tuple[int, ...]
    method: str                     # "macwilliams" | "direct"

    @property
    def n(self) -> int:
        return self.data_bits + self.width

    @property
    def hd(self) -> int | None:
        """Least non-zero weight of a codeword (None: the code has only 0)."""
        return next((w for w in range(1, len(self.A)) if self.A[w]), None)

    def first_nonzero(self, count: int = 3) -> list[tuple[int, int]]:
        return [(w, a) for w, a in enumerate(self.A) if w and a][:count]


def _packed_rows(cols: np.ndarray, width: int) -> np.ndarray:
    """Row i of H (bit i of every column) packed into uint64 words, shape (width, words)."""
    n = len(cols)
    words = (n + 63) // 64
    rows = np.zeros((width, words), dtype=np.uint64)
    for i in range(width):
        bits = ((cols >> np.uint64(i)) & np.uint64(1)).astype(np.uint64)
        for w in range(words):
            chunk = bits[64 * w:64 * (w + 1)]
            rows[i, w] = np.bitwise_or.reduce(chunk << np.arange(len(chunk), dtype=np.uint64))
    return rows


def span_weight_counts(rows: np.ndarray, n: int) -> list[int]:
    """Weight counts of all 2^len(rows) XOR combinations of packed rows."""
    span = np.zeros((1, rows.shape[1]), dtype=np.uint64)
    for row in rows:
        span = np.concatenate((span, span ^ row))
    w = np.bitwise_count(span).sum(axis=1, dtype=np.int64)
    return [int(c) for c in np.bincount(w, minlength=n + 1)]


def split_weight_counts(rows: np.ndarray, n: int) -> list[int]:
    """Weight counts of the span of many rows without holding it: split the rows in two,
    span each half, and stream every (hi, lo) pair through popcount."""
    half = len(rows) // 2
    lo = np.zeros((1, rows.shape[1]), dtype=np.uint64)
    for row in rows[:half]:
        lo = np.concatenate((lo, lo ^ row))
    hi = np.zeros((1, rows.shape[1]), dtype=np.uint64)
    for row in rows[half:]:
        hi = np.concatenate((hi, hi ^ row))
    acc = np.zeros(n + 1, dtype=np.int64)
    dtype = np.uint8 if n < 256 else np.uint16
    for h in hi:
        w = np.bitwise_count(lo ^ h).sum(axis=1, dtype=dtype)
        acc += np.bincount(w, minlength=n + 1)
    return [int(c) for c in acc]


def macwilliams(B: list[int], n: int, dual_dim: int) -> list[int]:
    """A_w from the dual's weight counts B_j (Krawtchouk sums, exact).

    P_j(z) = (1+z)^(n-j)(1-z)^j is stepped from j to j+1 by multiplying by (1-z) and
    dividing exactly by (1+z), O(n) per step."""
    p = [math.comb(n, w) for w in range(n + 1)]
    acc = [0] * (n + 1)
    for j in range(n + 1):
        if B[j]:
            for w in range(n + 1):
                acc[w] += B[j] * p[w]
        if j == n:
            break
        q = [0] * n                         # p / (1 + z): q_0 = p_0, q_i = p_i - q_{i-1}
        q[0] = p[0]
        for i in range(1, n):
            q[i] = p[i] - q[i - 1]
        p = [q[0]] + [q[i] - q[i - 1] for i in range(1, n)] + [-q[n - 1]]   # times (1 - z)
    total = 1 << dual_dim
    out = []
    for a in acc:
        if a % total:
            raise ArithmeticError("MacWilliams sum not divisible by 2^r: the dual is wrong")
        out.append(a // total)
    return out


def direct_weights(cols: np.ndarray, data_bits: int, width: int) -> list[int]:
    """Enumerate the 2^k codewords: data bit i carries its unit vector plus its parity
    column, so codeword weights are counted from packed generator rows."""
    n = data_bits + width
    rows = np.zeros((data_bits, (n + 63) // 64), dtype=np.uint64)
    for i in range(data_bits):
        bits = [0] * n
        bits[i] = 1
        c = int(cols[i])
        for b in range(width):               # parity bit b sits where column bit b is 1
            bits[data_bits + width - 1 - b] = (c >> b) & 1
        for pos, v in enumerate(bits):
            if v:
                rows[i, pos // 64] |= np.uint64(1) << np.uint64(pos % 64)
    return span_weight_counts(rows, n)


def _cache_path(name: str, data_bits: int) -> Path:
    """Streamed distributions take minutes: kept on disk so pool workers and later runs
    reuse them ($MROWA_CACHE, default ~/.cache/mrowa)."""
    root = Path(os.environ.get("MROWA_CACHE") or Path.home() / ".cache" / "mrowa")
    safe = name.replace("/", "_")
    return root / "weights" / f"{safe}-k{data_bits}.json"


def _load_cached(name: str, data_bits: int) -> list[int] | None:
    path = _cache_path(name, data_bits)
    try:
        A = json.loads(path.read_text(encoding="utf-8"))["A"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    # a damaged or foreign file is recomputed, not trusted
    ok = isinstance(A, list) and all(isinstance(a, int) and not isinstance(a, bool) for a in A)
    return A if ok and sum(A) == 1 << data_bits else None


def _store_cached(name: str, data_bits: int, A: list[int]) -> None:
    path = _cache_path(name, data_bits)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"crc": name, "data_bits": data_bits, "A": A}))
        tmp.replace(path)                   # atomic: concurrent workers never read halves
    except OSError:
        pass                                # a cache, not a requirement


@functools.lru_cache(maxsize=64)
def weight_distribution(crc_name: str, data_bits: int, slow: bool = False) -> Weights | None:
    """Exact A_w of the named CRC at data_bits, or None when neither the dual (2^r) nor
    the code (2^k) is small enough to enumerate (and `slow` does not allow streaming a
    dual of up to 2^32 words)."""
    if data_bits < 1:
        raise InputError(f"--data-bits must be >= 1, got {data_bits}")
    spec = lookup(crc_name)
    r = spec.width
    n = data_bits + r
    cols = poly_columns(spec, data_bits)
    if r <= MAX_DUAL_BITS:
        B = span_weight_counts(_packed_rows(cols, r), n) if r else [1] + [0] * n
        A = macwilliams(B, n, r)
        method = "macwilliams"
    elif data_bits <= MAX_CODE_BITS:
        A = direct_weights(cols, data_bits, r)
        method = "direct"
    elif slow and r <= 32:
        A = _load_cached(spec.name, data_bits)
        if A is None:
            A = macwilliams(split_weight_counts(_packed_rows(cols, r), n), n, r)
            _store_cached(spec.name, data_bits, A)
        method = "macwilliams-streamed"
    else:
        return None
    return Weights(spec.name, data_bits, r, tuple(A), method)
