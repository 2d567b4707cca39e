"""Monte Carlo through the codec and the vectorised engine, against exact P_ud."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mrowa.bus.faults import GilbertElliottParams
from mrowa.firmware.protocol.crc import CATALOGUE, Crc
from mrowa.tools.experiments import channels, montecarlo as mc
from mrowa.tools.experiments.crc_experiment import crc_point
from mrowa.tools.experiments.pud import pud, wilson, zscore
from mrowa.tools.experiments.weights import weight_distribution


def _undetectable_patterns(eng: mc.Engine, count: int, rng) -> np.ndarray:
    """Random data errors completed, through crcmod alone, with the CRC-field error that
    cancels them: patterns the receiver must accept, so the sample exercises the
    'escaped' verdict for every CRC (the engine is not used to build them)."""
    crc = Crc(eng.spec)
    nb = eng.data_bits // 8
    zero = crc.compute(bytes(nb + 1))
    rows = []
    for _ in range(count):
        e_d = rng.integers(0, 256, size=nb, dtype=np.uint8).tobytes()
        e_f = crc.field(crc.compute(b"\0" + e_d) ^ zero)
        rows.append(np.frombuffer(e_d + e_f, np.uint8))
    return np.array(rows, dtype=np.uint8)


@pytest.mark.parametrize("spec", CATALOGUE, ids=lambda s: s.name)
def test_engine_matches_codec_bit_for_bit(spec):
    rng = np.random.default_rng(11)
    eng = mc.Engine(spec.name, mc.PROTOCOL_DATA_BITS)
    errs = np.concatenate([channels.bsc_packed(rng, 600, eng.n, 0.02),
                           channels.bsc_packed(rng, 300, eng.n, 0.5),
                           channels.ge_packed(rng, 300, eng.n, GilbertElliottParams(0.01, 0.2)),
                           _undetectable_patterns(eng, 50, rng)])
    v, mismatches = mc.bit_for_bit(spec.name, mc.PROTOCOL_DATA_BITS, errs, rng)
    assert mismatches == []
    assert v.corrupted.sum() > 1000
    assert (v.corrupted & v.crc_passed).sum() >= 50         # escapes were exercised


def test_engine_matches_crcmod_at_another_length():
    rng = np.random.default_rng(2)
    errs = channels.bsc_packed(rng, 2000, 64 + 16, 0.05)
    _, mismatches = mc.bit_for_bit("CRC-16/MODBUS", 64, errs, rng)
    assert mismatches == []


def test_sparse_and_packed_counting_agree():
    rng = np.random.default_rng(3)
    eng = mc.Engine("CRC-8/SAE-J1850", 120)
    fi, b = channels.bsc_sparse(rng, 20000, eng.n, 0.03)
    packed = channels.sparse_to_packed(fi, b, 20000, eng.n)
    assert eng.count_sparse(fi, b, 20000) == eng.count_packed(packed)
    assert eng.count_sparse(fi, b, 20000).undetected > 0


def test_sparse_sampler_is_a_bsc():
    rng = np.random.default_rng(4)
    n, frames, p = 136, 200_000, 0.01
    fi, b = channels.bsc_sparse(rng, frames, n, p)
    per_frame = np.bincount(fi, minlength=frames)
    assert abs(per_frame.mean() - n * p) < 4 * math.sqrt(n * p / frames)
    assert abs((per_frame == 0).mean() - (1 - p) ** n) < 0.005
    per_bit = np.bincount(b, minlength=n) / frames
    assert abs(per_bit.mean() - p) < 1e-3 and per_bit.min() > 0.5 * p


# At least 5 CRCs x 3 BERs where >= 30 escapes are expected (issue 7).
PLAN = [(c, b) for c in ("CRC-8/SMBUS", "CRC-8/AUTOSAR", "CRC-8/SAE-J1850") for b in (1e-2, 3e-3, 1e-3)] + \
       [(c, b) for c in ("CRC-16/XMODEM", "CRC-16/ARC") for b in (0.05, 0.02, 0.01)]


@pytest.mark.parametrize("crc,ber", PLAN)
def test_monte_carlo_agrees_with_exact(crc, ber):
    exact = pud(weight_distribution(crc, 120).A, ber)
    frames = int(math.ceil(45 / exact))
    row = crc_point({"crc": crc, "data_bits": 120, "channel": "bsc", "ber": ber,
                     "frames": frames, "codec_frames": 0, "strat_samples": 0, "seed": 1})
    assert row["expected_count"] >= 30
    assert abs(row["z"]) < 3, row
    assert row["ci_low"] <= exact <= row["ci_high"] or abs(row["z"]) < 2


def test_ge_monte_carlo_agrees_with_exact_markov():
    ge = {"p_good_to_bad": 2e-3, "p_bad_to_good": 0.1, "ber_good": 1e-4, "ber_bad": 0.3}
    row = crc_point({"crc": "CRC-8/SAE-J1850", "data_bits": 120, "channel": "ge", "ge": ge,
                     "frames": 400_000, "codec_frames": 500, "strat_samples": 0, "seed": 1})
    assert row["exact_method"] == "markov"
    assert row["expected_count"] >= 30 and abs(row["z"]) < 3
    assert row["codec"]["bit_for_bit_mismatches"] == 0


def test_wilson_and_z():
    lo, hi = wilson(0, 100)
    assert lo == 0.0 and 0.03 < hi < 0.04
    lo, hi = wilson(50, 100)
    assert lo < 0.5 < hi and abs((lo + hi) / 2 - 0.5) < 1e-12
    assert zscore(10, 1000, 0.01) == 0.0
    assert zscore(1, 10, 0.0) is None


def test_points_are_deterministic():
    p = {"crc": "CRC-8/SMBUS", "data_bits": 120, "channel": "bsc", "ber": 0.01,
         "frames": 100_000, "codec_frames": 200, "strat_samples": 20_000, "seed": 9}
    a = crc_point(p)
    assert a == crc_point(dict(p))
    b = crc_point({**p, "seed": 10})
    assert (a["corrupted"], a["undetected"]) != (b["corrupted"], b["undetected"])


@settings(max_examples=30, deadline=None)
@given(width=st.sampled_from([8, 16, 32]), poly=st.integers(0, 2 ** 31 - 1),
       init=st.integers(0, 2 ** 32 - 1), xorout=st.integers(0, 2 ** 32 - 1),
       refin=st.booleans(), nbytes=st.integers(1, 20), seed=st.integers(0, 2 ** 32 - 1))
def test_engine_matches_crcmod_for_any_crc(width, poly, init, xorout, refin, nbytes, seed):
    """Any CRC crcmod models (custom parameters), any byte length: the engine's syndrome
    of a random error pattern is what crcmod computes on a corrupted frame."""
    top = (1 << width) - 1
    name = (f"custom:width={width},poly={(poly & top) | 1:#x},init={init & top:#x},"
            f"refin={str(refin).lower()},xorout={xorout & top:#x}")
    rng = np.random.default_rng(seed)
    eng = mc.Engine(name, 8 * nbytes)
    errs = channels.bsc_packed(rng, 40, eng.n, float(rng.uniform(0.01, 0.5)))
    v = mc.crcmod_path(name, 8 * nbytes, errs, rng)
    assert np.array_equal(eng.syndromes(errs), v.syndrome)
