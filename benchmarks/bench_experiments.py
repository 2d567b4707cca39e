"""Experiments (issue 7): vectorised Monte Carlo vs the crcmod per-frame loop, exact P_ud time.

Targets: vectorised engine >= 10 M frames/s on one core at BER 1e-3 and 1e-2 and >= 10x
the crcmod loop, side by side in one run (1e-1 reported); exact P_ud for a 16-bit CRC at
128 data bits in < 1 s.
"""

from __future__ import annotations

import time

import numpy as np

from mrowa.firmware.protocol import codec as codec_mod
from mrowa.firmware.protocol.crc import Crc, lookup
from mrowa.tools.experiments import channels, montecarlo as mc
from mrowa.tools.experiments.pud import pud
from mrowa.tools.experiments import weights

CRC = "CRC-16/EN-13757"


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _crcmod_loop_rate(ber: float, frames: int) -> float:
    """Frames/s of the per-frame loop: XOR the error in, crcmod CRC, compare. Frames and
    errors are prepared outside the timed part, so only the loop is measured."""
    rng = np.random.default_rng(1)
    crc = Crc(lookup(CRC))
    nb = codec_mod.DATA_BYTES
    data = [rng.integers(0, 256, nb, dtype=np.uint8).tobytes() for _ in range(frames)]
    leg = 1
    fr = [d + crc.field(crc.compute(bytes((codec_mod.request_data_id(leg),)) + d)) for d in data]
    errs = [e.tobytes() for e in channels.bsc_packed(rng, frames, 8 * len(fr[0]), ber)]
    dt = _best(lambda: mc.crcmod_loop_count(CRC, fr, errs, codec_mod.request_data_id(leg), nb), 2)
    return frames / dt


def run():
    rows = []
    eng = mc.Engine(CRC, mc.PROTOCOL_DATA_BITS)
    rng = np.random.default_rng(0)
    eng.run_bsc(rng, 1_000_000, 1e-2)                   # warm the allocator
    for ber in (1e-3, 1e-2):
        n = 20_000_000
        vec = n / _best(lambda: eng.run_bsc(rng, n, ber))
        loop = _crcmod_loop_rate(ber, 50_000)
        rows.append((f"vectorised MC, {CRC}, BER {ber:g}", vec / 1e6, "M frames/s",
                     "target >= 10, one core"))
        rows.append((f"crcmod per-frame loop, BER {ber:g}", loop / 1e6, "M frames/s", ""))
        rows.append((f"speed-up at BER {ber:g}", vec / loop, "x", "target >= 10"))
    # high BER, reported (no target): the sparse engine's cost grows with the flips
    n = 2_000_000
    rows.append((f"vectorised MC, {CRC}, BER 0.1", n / _best(lambda: eng.run_bsc(rng, n, 0.1)) / 1e6,
                 "M frames/s", "reported; 13.6 flips a frame"))
    dense = 2_000_000
    e = channels.bsc_packed(rng, dense, eng.n, 0.5)
    rows.append(("vectorised syndrome tables, packed patterns", dense / _best(
        lambda: eng.count_packed(e)) / 1e6, "M frames/s", "patterns given (GE, high BER)"))
    codec_rate = 5000 / _best(lambda: mc.crcmod_path(
        CRC, mc.PROTOCOL_DATA_BITS, channels.bsc_packed(rng, 5000, eng.n, 1e-2), rng), 1)
    rows.append(("full codec path (encode, flip, decode)", codec_rate / 1e3, "k frames/s", ""))

    def exact():
        weights.weight_distribution.cache_clear()
        w = weights.weight_distribution("CRC-16/XMODEM", 128)
        pud(w.A, 1e-3)
    rows.append(("exact P_ud, 16-bit CRC at 128 data bits", _best(exact), "s", "target < 1"))
    return rows
