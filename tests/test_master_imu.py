"""The master's IMU driver (firmware/master/imu.py, docs/imu.md) against the part's model
on a real wire: start-up, the paired bursts and what they let through, recovery after
the part loses its settings, an absent part, and corruption on CS6 booked by the ledger."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa.bus.faults import FaultChain, parse_faults
from mrowa.bus.ledger import FrameClass
from mrowa.bus.spi import SpiWire
from mrowa.cluster.runsetup import CS_MODES
from mrowa.cluster.worldloop import IMU_GAP_NS
from mrowa.config import Where
from mrowa.firmware.master import imu as imu_mod
from mrowa.firmware.master.imu import IMU_CS, ImuDriver
from mrowa.firmware.protocol import adis16405 as P
from mrowa.plant.imu.adis16405 import Adis16405
from mrowa.plant.imu.truth import G_M_S2, TruthLog

TICK_NS = 20_000_000


def tilted_truth(seconds, roll_deg=3.0, pitch_deg=-2.0):
    """A body standing still, tilted: gravity's specific force seen in its axes."""
    r, p = math.radians(roll_deg), math.radians(pitch_deg)
    # R = Rx(pitch)·Ry(roll) maps body to level; "up" in the body is R^T e_z
    up = np.array([-math.sin(r) * math.cos(p), math.sin(p), math.cos(r) * math.cos(p)])
    log = TruthLog(capacity=int(seconds * 1000) + 10)
    for k in range(int(seconds * 1000)):
        log.append(k * 1_000_000, tuple(G_M_S2 * up), (0.0, 0.0, 0.0), (0.0, 0.19e-4, -0.46e-4))
    return log, up


class Bench:
    """The driver's frames go out on CS6 as the world sends them, the answers come back
    at the next tick, as in the cluster (the driver judges each tick's frames a tick on)."""

    def __init__(self, seconds=4.0, faults=(), seed=1, part=True):
        self.truth, self.up = tilted_truth(seconds)
        self.wire = SpiWire(18, cs_modes=CS_MODES,
                            faults=FaultChain(parse_faults(list(faults), Where("t.toml", "bus.faults")), seed),
                            judge=lambda leg, miso: self._judge(miso))
        self.part = Adis16405(self.truth, seed, bit_rate_hz=self.wire.rate_of(IMU_CS)) if part else None
        if part:
            self.wire.attach(IMU_CS, self.part)
        self.driver = ImuDriver()
        self.readings = []
        self.verdicts = []
        self._back = []
        self.tick = 0

    def _judge(self, miso):
        from mrowa.cluster.worldloop import Deferred
        d = Deferred()
        self._pending.append(d)
        return d

    def run(self, ticks):
        for _ in range(ticks):
            t = self.tick * TICK_NS
            self.tick += 1
            verdicts = self.driver.judge(self._back)
            for d, v in zip(self._deferred, verdicts):
                d.resolve(v, "" if v else "rejected")
            self.verdicts += verdicts
            if self.driver.reading is not None and (not self.readings or self.readings[-1] is not self.driver.reading):
                self.readings.append(self.driver.reading)
            self._back, self._pending = [], []
            t_x = t + 1_000_000
            for frame in self.driver.queue(t):
                r = self.wire.transfer(IMU_CS, frame, t_x)
                self._back.append((r.t_ns, r.miso))
                t_x = r.end_ns + IMU_GAP_NS
            self._deferred = self._pending
        return self

    def finish(self):
        """The last tick's frames judged (as the world's final empty quantum does)."""
        for d, v in zip(self._deferred, self.driver.judge(self._back)):
            d.resolve(v, "" if v else "rejected")
        self._back, self._deferred = [], []
        self.wire.ledger.check()
        return self

    _deferred: list = []
    _pending: list = []


def test_start_up_configures_the_part_and_reads_it_back():
    b = Bench().run(40)
    d = b.driver
    assert d.state == "run" and d.stats["configures"] == 1
    assert b.part.regs[P.SMPL_PRD] == d.settings.smpl_prd and b.part.regs[P.SENS_AVG] == d.settings.sens_avg
    assert d.ready_ns is not None and d.ready_ns < 400_000_000        # probe, configure, settle
    assert all(b.verdicts) and d.stats["pairs_rejected"] == 0


def test_readings_carry_gravity_in_the_bodys_axes_and_the_field():
    b = Bench().run(100)
    r = b.readings[-1]
    # ±50 mg of accelerometer bias: gravity's direction within ~3°
    assert np.allclose(r.accel_g, b.up, atol=0.06)
    assert r.magn_gauss[2] == pytest.approx(-0.46 * math.cos(math.radians(3)) * math.cos(math.radians(2)), abs=0.03)
    assert all(abs(w) < 3.5 for w in r.gyro_dps)                  # standing: the ±3 °/s bias


def test_no_part_on_cs6_is_an_absent_imu_not_a_hang():
    b = Bench(part=False).run(30)
    assert b.driver.state == "absent" and not b.driver.fitted
    assert b.driver.reading is None


def test_a_reset_part_is_found_and_configured_again():
    b = Bench(seconds=6.0).run(60)
    assert b.driver.state == "run"
    b.part._command(P.CMD_SOFTWARE_RESET, 60 * TICK_NS, b.part.regs)    # the part resets itself
    b.run(120)
    d = b.driver
    assert d.stats["configures"] == 2 and d.state == "run"
    assert b.part.regs[P.SENS_AVG] == d.settings.sens_avg
    assert b.readings[-1].t_ns > 150 * TICK_NS                       # reading again


@pytest.mark.parametrize("ber", [1e-3, 1e-2])
def test_corrupted_reads_are_rejected_and_the_ledger_books_them(ber):
    """No CRC on this link: the paired bursts are the check. At BER 1e-3 a read pair is
    corrupted one time in ten; every corrupted pair is rejected but for the rare one
    that passes the checks (both bursts damaged alike, or a new sample's tolerance)."""
    b = Bench(seconds=12.0, faults=[{"kind": "ber", "ber": ber, "cs": [IMU_CS]}], seed=7).run(550).finish()
    led = b.wire.ledger.totals()[f"leg {IMU_CS + 1}"]["miso"]
    assert led[FrameClass.CORRUPTED_REJECTED.value] > 20
    escaped = led[FrameClass.CORRUPTED_ACCEPTED.value]
    assert escaped <= 0.1 * led[FrameClass.CORRUPTED_REJECTED.value]
    # what reached the readings stays physical: gravity's direction and size
    for r in b.readings:
        assert np.linalg.norm(r.accel_g) == pytest.approx(1.0, abs=0.08)
        assert np.allclose(r.accel_g, b.up, atol=0.08)


@pytest.fixture(scope="module")
def a_good_pair():
    b = Bench(seconds=4.0).run(60)
    frames = b.driver.queue(60 * TICK_NS)
    back, t_x = [], 60 * TICK_NS + 1_000_000
    for f in frames:
        r = b.wire.transfer(IMU_CS, f, t_x)
        back.append((r.t_ns, r.miso))
        t_x = r.end_ns + IMU_GAP_NS
    late = []                              # and a pair with a sample between its bursts
    t_x = 61 * TICK_NS + 1_000_000
    r = b.wire.transfer(IMU_CS, frames[0], t_x)
    late.append((r.t_ns, r.miso))
    r = b.wire.transfer(IMU_CS, frames[1], r.end_ns + 1_300_000)
    late.append((r.t_ns, r.miso))
    return b.driver, back, late


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_the_usual_ticks_short_path_judges_as_the_full_path_does(a_good_pair, data):
    """The driver checks the usual tick's pair in a few integer operations
    (imu._judge_two_bursts); whatever bits are flipped, it must agree with the full
    checks, frame for frame, and read the same sample."""
    import copy
    from mrowa.firmware.master.imu import Plan, ZERO
    driver, same, late = a_good_pair
    frames = data.draw(st.sampled_from([same, late]))
    flips = data.draw(st.lists(st.integers(0, 2 * 26 * 8 - 1), max_size=3))
    damaged = [bytearray(f) for _t, f in frames]
    for bit in flips:
        damaged[bit // 208][(bit % 208) // 8] ^= 0x80 >> (bit % 8)
    frames = [(t, bytes(f)) for (t, _), f in zip(frames, damaged)]
    short, full = copy.deepcopy(driver), copy.deepcopy(driver)
    short._plan = imu_mod._PAIR_PLAN
    full._plan = [Plan("burst", P.BURST_CMD, ZERO), Plan("burst", P.BURST_CMD, ZERO)]
    assert short.judge(frames) == full.judge(frames)
    assert short.reading == full.reading
    assert short.stats["pairs_ok"] == full.stats["pairs_ok"]
