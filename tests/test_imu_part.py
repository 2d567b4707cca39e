"""The ADIS16405 model at register level (plant/imu/adis16405.py, docs/imu.md): the SPI
word protocol, the burst, ND/EA/DIAG_STAT, the stall, start-up and reset, sampling and
its filter, and the sensor errors against the datasheet's figures."""

import math

import numpy as np
import pytest

from mrowa.firmware.protocol import adis16405 as P
from mrowa.plant.imu.adis16405 import Adis16405
from mrowa.plant.imu.errors import GYRO, SensorErrors
from mrowa.plant.imu.truth import G_M_S2, TruthLog

FIELD_T = (0.0, 0.19e-4, -0.46e-4)
RATE = 1_000_000                         # the bus rate the master clocks the part at


def still_truth(seconds=4.0, rate_rad_s=(0.0, 0.0, 0.0)):
    log = TruthLog(capacity=int(seconds * 1000) + 10)
    for k in range(int(seconds * 1000)):
        log.append(k * 1_000_000, (0.0, 0.0, G_M_S2), rate_rad_s, FIELD_T)
    return log


class Bench:
    """The part on a wire of its own: transactions at chosen times."""

    def __init__(self, seed=1, truth=None):
        self.part = Adis16405(truth or still_truth(), seed, bit_rate_hz=RATE)
        self.t = 0

    def xfer(self, words, t_ns=None, cut_bytes=None):
        t = self.t + 10_000 if t_ns is None else t_ns
        mosi = b"".join(w.to_bytes(2, "big") for w in words)
        if cut_bytes is not None:
            mosi = mosi[:cut_bytes]
        miso = self.part.respond(mosi, t)
        end = t + len(mosi) * 8 * 1_000_000_000 // RATE
        verdict = self.part.receive(mosi, end)
        self.t = end
        out = [int.from_bytes(miso[i:i + 2], "big") for i in range(0, len(miso) - 1, 2)]
        return out, verdict

    def read(self, addr, t_ns=None):
        """A register by the pipelined pair of single-word transactions."""
        self.xfer([P.read_word(addr)], t_ns)
        words, _ = self.xfer([P.read_word(P.PRODUCT_ID)])
        return words[0]

    def burst(self, t_ns=None):
        words, verdict = self.xfer([P.BURST_CMD] + [0] * 12, t_ns)
        assert verdict.accepted, verdict
        return words[1:]


def test_nothing_answers_before_the_start_up_time():
    b = Bench()
    words, v = b.xfer([P.read_word(P.PRODUCT_ID)], t_ns=P.STARTUP_NS - 20_000)
    assert words == [0xFFFF] and not v.accepted and v.result == "NOT_READY"
    assert b.read(P.PRODUCT_ID, t_ns=P.STARTUP_NS) == P.PRODUCT_ID_VALUE == 0x4015


def test_an_answer_comes_one_word_late_across_chip_select_toggles():
    b = Bench()
    w1, _ = b.xfer([P.read_word(P.SMPL_PRD)], 200_000_000)
    w2, _ = b.xfer([P.read_word(P.SENS_AVG)])
    w3, _ = b.xfer([P.read_word(P.PRODUCT_ID)])
    w4, _ = b.xfer([0x0000])
    assert w1 == [0x0000]                                   # nothing was due
    assert (w2[0], w3[0], w4[0]) == (0x0001, 0x0402, P.PRODUCT_ID_VALUE)  # the defaults


def test_a_burst_is_twelve_words_of_one_sample_in_the_datasheet_order():
    b = Bench()
    data = b.burst(300_000_000)
    assert len(data) == 12 and all(w & P.ND for w in data) and not any(w & P.EA for w in data)
    v = dict(zip(P.BURST, (P.output_value(a, w, 0x0402) for a, w in zip(P.BURST, data))))
    assert v[P.SUPPLY_OUT] == pytest.approx(5.0, abs=0.003)
    assert v[P.ZACCL_OUT] == pytest.approx(1.0, abs=0.06)          # +1 g up, ±50 mg bias
    for a in (P.XACCL_OUT, P.YACCL_OUT):
        assert abs(v[a]) < 0.06
    for a in (P.XGYRO_OUT, P.YGYRO_OUT, P.ZGYRO_OUT):
        assert abs(v[a]) < 3.0 + 1.5                                # ±3 °/s bias, noise
    assert v[P.YMAGN_OUT] == pytest.approx(0.19, abs=0.01)
    assert v[P.ZMAGN_OUT] == pytest.approx(-0.46, abs=0.01)


def test_nd_clears_when_read_and_sets_with_the_next_sample():
    b = Bench()
    a = b.burst(300_000_000)
    again = b.burst()                                        # ~0.22 ms later: the same sample
    assert not any(w & P.ND for w in again)
    assert [w & 0x7FFF for w in again] == [w & 0x7FFF for w in a]
    later = b.burst(b.t + 1_300_000)                          # past one 1.22 ms sample period
    assert all(w & P.ND for w in later)


def test_a_second_word_in_one_chip_select_low_is_not_taken_the_stall():
    b = Bench()
    b.xfer([0x0000], 200_000_000)
    words, v = b.xfer([P.read_word(P.PRODUCT_ID), P.read_word(P.SMPL_PRD), 0x0000])
    assert v.result == "STALL" and not v.accepted
    assert words[1:] == [P.PRODUCT_ID_VALUE, 0x0000]          # the second read never ran
    b.xfer([0x0000], b.t + P.STALL_NS - 1_000)                # CS high for too short a time
    assert b.part.stats["stall_violations"] == 3


def test_writes_set_sample_rate_and_filter_byte_by_byte():
    b = Bench()
    for w in P.write_words(P.SMPL_PRD, 0x0007) + P.write_words(P.SENS_AVG, 0x0204):
        _, v = b.xfer([w], b.t + 200_000_000 if b.t == 0 else None)
        assert v.accepted
    assert b.read(P.SMPL_PRD) == 0x0007 and b.read(P.SENS_AVG) == 0x0204
    assert b.part.sample_rate_hz == pytest.approx(1638.4 / 8)
    # the gyro is now ±150 °/s at 0.025 °/s a count
    assert b.part._taps == 16


def test_a_cut_short_frame_sets_spi_failure_and_ea_until_diag_stat_is_read():
    b = Bench()
    b.burst(300_000_000)
    _, v = b.xfer([P.BURST_CMD] + [0] * 12, cut_bytes=9)     # CS released mid-word
    assert v.result == "SPI_FAILURE" and not v.accepted
    data = b.burst(b.t + 2_000_000)
    assert all(w & P.EA for w in data)
    diag = b.read(P.DIAG_STAT)
    assert diag & P.DIAG_SPI_FAILURE
    assert not any(w & P.EA for w in b.burst(b.t + 2_000_000))


def test_software_reset_restores_defaults_after_the_start_up_time():
    b = Bench()
    for w in P.write_words(P.SMPL_PRD, 0x0003):
        b.xfer([w], 200_000_000 if b.t == 0 else None)
    b.xfer([P.write_words(P.GLOB_CMD, P.CMD_SOFTWARE_RESET)[0]])
    t_reset = b.t
    words, v = b.xfer([P.read_word(P.SMPL_PRD)], t_reset + 100_000_000)
    assert v.result == "NOT_READY"
    assert b.read(P.SMPL_PRD, t_reset + P.STARTUP_NS + 1_000) == 0x0001
    assert b.part.stats["resets"] == 1


def test_the_registers_do_not_depend_on_how_often_the_part_was_read():
    """Sampling is lazy and batched: a part read every 20 ms and one read once end up
    with the same registers, bit for bit (the run's determinism)."""
    a, b = Bench(seed=5), Bench(seed=5)
    for k in range(1, 60):
        a.burst(200_000_000 + k * 20_000_000)
    t_end = 200_000_000 + 61 * 20_000_000
    assert [w & 0x7FFF for w in a.burst(t_end)] == [w & 0x7FFF for w in b.burst(t_end)]


def test_the_gyro_white_noise_matches_the_noise_density():
    """Unfiltered (SENS_AVG M = 0), the gyro's spread is density·√fs per sample; its
    mean is the power-on bias, inside the datasheet's ±3 °/s."""
    b = Bench(seed=3, truth=still_truth(seconds=12.0))
    for w in P.write_words(P.SENS_AVG, 0x0400):
        b.xfer([w], 200_000_000 if b.t == 0 else None)
    xs = []
    t = 300_000_000
    while t < 11_900_000_000:
        xs.append([P.output_value(a, w, 0x0400) for a, w in zip(P.BURST[1:4], b.burst(t)[1:4])])
        t += 5_000_000                                      # every sixth sample or so
    xs = np.array(xs)
    want = GYRO.noise_density * math.sqrt(1638.4 / 2)       # 819.2 samples/s
    assert np.std(xs, axis=0) == pytest.approx([want] * 3, rel=0.08)
    assert np.all(np.abs(xs.mean(axis=0)) < GYRO.initial_bias + 0.1)


def test_the_bartlett_filter_narrows_the_noise_as_its_taps_say():
    """Two moving averages of N taps: the white noise's variance falls by Σ w² of the
    triangular window, (2N² + 1)/(3N³)."""
    b = Bench(seed=4, truth=still_truth(seconds=12.0))
    for w in P.write_words(P.SENS_AVG, 0x0403):             # 2^3 = 8 taps a stage
        b.xfer([w], 200_000_000 if b.t == 0 else None)
    xs = []
    t = 300_000_000
    while t < 11_900_000_000:
        xs.append(P.output_value(P.XGYRO_OUT, b.burst(t)[1], 0x0403))
        t += 25_000_000                                     # far apart: independent
    n = 8
    want = GYRO.noise_density * math.sqrt(819.2) * math.sqrt((2 * n * n + 1) / (3 * n ** 3))
    assert np.std(xs) == pytest.approx(want, rel=0.15)


def test_a_turning_body_reads_its_rate_and_saturates_at_the_range():
    b = Bench(seed=2, truth=still_truth(rate_rad_s=(0.0, 0.0, math.radians(40.0))))
    z = P.output_value(P.ZGYRO_OUT, b.burst(400_000_000)[3], 0x0402)
    assert z == pytest.approx(40.0, abs=4.0)
    fast = Bench(seed=2, truth=still_truth(rate_rad_s=(math.radians(500.0), 0.0, 0.0)))
    x = P.output_value(P.XGYRO_OUT, fast.burst(400_000_000)[1], 0x0402)
    assert x == pytest.approx(300.0, abs=0.05)             # the ±300 °/s range, not more
    assert fast.read(P.DIAG_STAT) & P.DIAG_OVER_RANGE


def test_errors_are_seeded_per_run_and_per_kind():
    a, b, c = SensorErrors(1), SensorErrors(1), SensorErrors(2)
    assert np.array_equal(a.initial_bias, b.initial_bias)
    assert not np.array_equal(a.initial_bias, c.initial_bias)
    assert np.array_equal(a.noise(5, 819.2), b.noise(5, 819.2))
    # the noise stream does not depend on how it is drawn
    d, e = SensorErrors(7), SensorErrors(7)
    assert np.array_equal(np.concatenate([d.noise(3, 819.2), d.noise(4, 819.2)]), e.noise(7, 819.2))
