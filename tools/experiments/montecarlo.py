"""Monte Carlo of undetected errors, two ways.

* The crcmod path: real frames from the protocol's `Codec` (random JointTargets requests
  to random legs), error patterns XORed in, `decode_request` — a frame escapes when it
  was corrupted and the CRC check did not reject it (later checks, e.g. the version byte,
  may still catch it; they are not the CRC's merit and are reported apart). For other
  data lengths: random data bytes and `Crc.compute`.
* The vectorised engine: linearity makes a pattern escape iff the XOR of its bits'
  syndrome columns is zero (linear.py), whatever the frame. Sparse flips on a BSC are
  reduced per frame with `bitwise_xor.reduceat`; dense patterns (high BER, GE) by
  256-entry tables per byte. Both are checked against the crcmod path bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrowa.bus.faults import GilbertElliottParams
from mrowa.firmware.protocol import codec as codec_mod
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.crc import Crc, lookup
from mrowa.tools.experiments import channels
from mrowa.tools.experiments.linear import byte_tables, syndrome_of, syndromes_packed, wire_columns

PROTOCOL_DATA_BITS = 8 * codec_mod.DATA_BYTES       # what crosses the wire before the CRC
SPARSE_MAX_BER = 0.3                                # above: dense patterns are cheaper
CHUNK_FRAMES = 1 << 22
CHUNK_FLIPS = 1 << 20             # keeps temporaries in cache-sized tens of MB


@dataclass
class Count:
    frames: int = 0
    corrupted: int = 0
    undetected: int = 0

    def add(self, other: "Count") -> None:
        self.frames += other.frames
        self.corrupted += other.corrupted
        self.undetected += other.undetected


# ---- the crcmod path ------------------------------------------------------------------

@dataclass
class FrameVerdicts:
    """Per frame of a crcmod-path sample: corrupted?, CRC passed?, the syndrome, and
    whether the full decode accepted it."""

    corrupted: np.ndarray
    crc_passed: np.ndarray
    syndrome: np.ndarray
    decoded: np.ndarray


def _random_request(codec: codec_mod.Codec, rng: np.random.Generator) -> tuple[int, bytes]:
    leg = int(rng.integers(1, 7))
    q = rng.integers(-C.ANGLE_CDEG_MAX, C.ANGLE_CDEG_MAX + 1, size=3) / 100.0
    cmd = C.JointTargets(float(q[0]), float(q[1]), float(q[2]),
                         int(rng.integers(1, C.MOVE_MS_MAX + 1)))
    return leg, codec.encode_request(leg, int(rng.integers(0, 256)), cmd)


def crcmod_path(crc_name: str, data_bits: int, errors: np.ndarray,
                rng: np.random.Generator) -> FrameVerdicts:
    """One frame per row of packed `errors`, through the codec (protocol length) or
    crcmod (other byte-aligned lengths)."""
    protocol = data_bits == PROTOCOL_DATA_BITS
    codec = codec_mod.Codec(crc_name) if protocol else None
    crc = codec.crc if codec else Crc(lookup(crc_name))
    nb = data_bits // 8
    N = errors.shape[0]
    out = FrameVerdicts(np.zeros(N, bool), np.zeros(N, bool), np.zeros(N, np.uint64),
                        np.zeros(N, bool))
    for i in range(N):
        if codec is not None:
            leg, frame = _random_request(codec, rng)
            data_id = codec_mod.request_data_id(leg)
        else:
            leg, data_id = 0, int(rng.integers(0, 256))
            data = rng.integers(0, 256, size=nb, dtype=np.uint8).tobytes()
            frame = data + crc.field(crc.compute(bytes((data_id,)) + data))
        e = errors[i].tobytes()
        bad = bytes(a ^ b for a, b in zip(frame, e))
        out.corrupted[i] = bad != frame
        out.syndrome[i] = syndrome_of(crc, data_id, bad[:nb], bad[nb:])
        if codec is not None:
            try:
                codec.decode_request(leg, bad)
                out.crc_passed[i] = out.decoded[i] = True
            except codec_mod.CrcMismatch:
                pass
            except codec_mod.FrameError:
                out.crc_passed[i] = True          # past the CRC, stopped by a later check
        else:
            out.crc_passed[i] = out.decoded[i] = out.syndrome[i] == 0
    return out


def crcmod_loop_count(crc_name: str, frames: list[bytes], errors: list[bytes],
                      data_id: int, nb: int) -> int:
    """The per-frame crcmod loop the benchmark races: XOR, CRC, compare."""
    crc = Crc(lookup(crc_name))
    prefix = bytes((data_id,))
    undetected = 0
    for f, e in zip(frames, errors):
        bad = bytes(a ^ b for a, b in zip(f, e))
        if bad != f and crc.compute(prefix + bad[:nb]) == crc.value_of(bad[nb:]):
            undetected += 1
    return undetected


# ---- the vectorised engine ------------------------------------------------------------

class Engine:
    """Syndrome-table Monte Carlo for one CRC at one data length (wire order)."""

    def __init__(self, crc_name: str, data_bits: int):
        if data_bits % 8:
            raise ValueError("the sampled paths need whole bytes of data")
        self.spec = lookup(crc_name)
        self.data_bits = data_bits
        self.n = data_bits + self.spec.width
        self.cols = wire_columns(self.spec, data_bits // 8)
        self.tables = byte_tables(self.cols)

    def syndromes(self, errors: np.ndarray) -> np.ndarray:
        return syndromes_packed(self.tables, errors)

    def count_packed(self, errors: np.ndarray) -> Count:
        s = self.syndromes(errors)
        corrupted = errors.any(axis=1)
        return Count(len(errors), int(corrupted.sum()), int((corrupted & (s == 0)).sum()))

    def count_sparse(self, frame_idx: np.ndarray, bits: np.ndarray, frames: int) -> Count:
        if len(frame_idx) == 0:
            return Count(frames, 0, 0)
        starts = np.flatnonzero(np.r_[True, frame_idx[1:] != frame_idx[:-1]])
        s = np.bitwise_xor.reduceat(self.cols[bits], starts)
        return Count(frames, len(starts), int((s == 0).sum()))

    def run_bsc(self, rng: np.random.Generator, frames: int, p: float) -> Count:
        total = Count()
        left = frames
        step = int(min(CHUNK_FRAMES, max(1024, CHUNK_FLIPS / max(self.n * p, 1e-12))))
        while left:
            m = min(left, step)
            if p <= SPARSE_MAX_BER:
                fi, b = channels.bsc_sparse(rng, m, self.n, p)
                total.add(self.count_sparse(fi, b, m))
            else:
                total.add(self.count_packed(channels.bsc_packed(rng, m, self.n, p)))
            left -= m
        return total

    def run_ge(self, rng: np.random.Generator, frames: int, ch: GilbertElliottParams
               ) -> Count:
        total = Count()
        left = frames
        while left:
            m = min(left, 1 << 18)
            total.add(self.count_packed(channels.ge_packed(rng, m, self.n, ch)))
            left -= m
        return total


def bit_for_bit(crc_name: str, data_bits: int, errors: np.ndarray,
                rng: np.random.Generator) -> tuple[FrameVerdicts, list[int]]:
    """Run a sample through both paths; the rows where syndrome or verdict differ."""
    eng = Engine(crc_name, data_bits)
    v = crcmod_path(crc_name, data_bits, errors, rng)
    s = eng.syndromes(errors)
    bad = np.flatnonzero((s != v.syndrome) | ((s == 0) != v.crc_passed))
    return v, [int(i) for i in bad]
