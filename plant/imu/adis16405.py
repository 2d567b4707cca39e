"""The ADIS16405 (Analog Devices: triaxial gyroscope, accelerometer and magnetometer) at
register level, as an SPI slave on the master's chip-select CS6 (docs/imu.md).

SPI: mode 3 (CPOL = 1, CPHA = 1), MSB first, 16-bit words. A word with bit 15 clear reads
the register at bits 14:8; its contents come out on DOUT during the *next* word (so N
reads take N + 1 words), whether CS stays low or rises in between. A word with bit 15 set
writes its low byte to the byte address in bits 14:8 (the low byte of a 16-bit register at
its even address, the high byte at the odd one). A read of GLOB_CMD (0x3E00) starts a
burst: the next 12 words clock out SUPPLY_OUT ... AUX_ADC, one sample, while DIN is
ignored. Between words that are not a burst the part needs its stall time with SCLK idle
(the master raises CS between them); a word that comes sooner is not processed.

Output words: bit 15 ND (a sample newer than this register's last read), bit 14 EA (a
DIAG_STAT flag is set), the data in bits 13:0 (12-bit outputs in 11:0). There is no CRC,
parity or checksum on this link: what the part offers against a bad bus is ND, EA and
DIAG_STAT's SPI-failure flag (a CS-low period that is not a whole number of words).

Sampling: the part samples every (NS + 1) periods of its 1638.4 Hz time base (SMPL_PRD
bit 7 selects the slow one, 1638.4/31 Hz), each sample the world's truth plus the sensor
errors (errors.py), filtered by SENS_AVG's Bartlett window (two moving averages of
2^M taps each) and quantised. The part samples lazily, in whole batches, whenever a word
needs the registers (or `flush` is called): the same run whether it is read often or not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrowa.firmware.protocol.adis16405 import (
    ACCEL_LSB_G, ACCEL_RANGE_G, ALM_CTRL, ALM_MAG1, ALM_MAG2, ALM_SMPL1, ALM_SMPL2, AUX_ADC,
    AUX_DAC, BURST, CMD_AUTONULL, CMD_FACTORY_RESTORE, CMD_SOFTWARE_RESET, DIAG_OVER_RANGE,
    DIAG_SPI_FAILURE, DIAG_STAT, EA, GLOB_CMD, GPIO_CTRL, MAGN_LSB_GAUSS, MAGN_RANGE_GAUSS,
    MAX_BURST_SCLK_HZ, MAX_SCLK_HZ, MSC_CTRL, ND, PRODUCT_ID, PRODUCT_ID_VALUE, SENS_AVG,
    SLP_CNT, SMPL_PRD, SMPL_PRD_TIME_BASE, STALL_NS, STARTUP_NS, SUPPLY_LSB_V, SUPPLY_OUT,
    TEMP_LSB_C, TEMP_OUT, TEMP_ZERO_C, XACCL_OFF, XACCL_OUT, XGYRO_OFF, XGYRO_OUT, XMAGN_HIF,
    XMAGN_OUT, XMAGN_SIF, YACCL_OFF, YACCL_OUT, YGYRO_OFF, YGYRO_OUT, YMAGN_HIF, YMAGN_OUT,
    YMAGN_SIF, ZACCL_OFF, ZACCL_OUT, ZGYRO_OFF, ZGYRO_OUT, ZMAGN_HIF, ZMAGN_OUT, ZMAGN_SIF,
    gyro_scale, signed)
from mrowa.plant.imu import errors as errors_mod
from mrowa.plant.imu.errors import NS_PER_S
from mrowa.plant.imu.truth import G_M_S2, TruthLog

OUTPUTS = frozenset(BURST)
WRITABLE = frozenset({XGYRO_OFF, YGYRO_OFF, ZGYRO_OFF, XACCL_OFF, YACCL_OFF, ZACCL_OFF,
                      XMAGN_HIF, YMAGN_HIF, ZMAGN_HIF, XMAGN_SIF, YMAGN_SIF, ZMAGN_SIF,
                      GPIO_CTRL, MSC_CTRL, SMPL_PRD, SENS_AVG, SLP_CNT, GLOB_CMD,
                      ALM_MAG1, ALM_MAG2, ALM_SMPL1, ALM_SMPL2, ALM_CTRL, AUX_DAC})

# Defaults after power-on or reset (datasheet defaults are not in our sources: ours)
DEFAULTS = {SMPL_PRD: 0x0001,             # 819.2 samples/s
            SENS_AVG: 0x0402,             # ±300 °/s, 2^2 = 4 taps a stage
            MSC_CTRL: 0x0006}             # data ready on DIO1, active high

TIME_BASE_NS_X16384 = 10_000_000_000      # base period 10^10/16384 ns: 1638.4 Hz
SLOW_TIME_BASE = 31                       # SMPL_PRD b7: 1638.4/31 = 52.85 Hz
SUPPLY_V = 5.0                            # the board's supply, as SUPPLY_OUT reads it
TEMP_C = 27.0                             # ASSUMED: ambient 25 °C plus self-heating
GYRO_OFF_LSB, ACCL_OFF_LSB = 0.0125, 3.333e-3   # ASSUMED: the trims' scales
FLUSH_NS = 200_000_000                    # catch up with the truth at least this often


def _field(v: int, bits: int) -> int:
    """A signed count as a `bits`-wide two's-complement field."""
    return v & ((1 << bits) - 1)


@dataclass
class Verdict:
    """What the part made of a CS-low period (the ledger's MOSI verdict)."""

    accepted: bool
    result: str


class Adis16405:
    """The part. `truth` is the world's log at the IMU site; `run_seed` seeds its errors."""

    def __init__(self, truth: TruthLog, run_seed: int, *, bit_rate_hz: int = MAX_BURST_SCLK_HZ):
        self.truth = truth
        self.errors = errors_mod.SensorErrors(run_seed)
        self.bit_rate_hz = bit_rate_hz
        self.stats = {"transactions": 0, "words": 0, "bursts": 0, "writes": 0,
                      "stall_violations": 0, "spi_failures": 0, "ignored_not_ready": 0,
                      "resets": 0, "overclocked": 0}
        self._power_on(0)
        self.last_cs_rise_ns = -STALL_NS

    # -- power, reset, configuration --------------------------------------------------
    def _power_on(self, t_ns: int) -> None:
        self.regs = dict.fromkeys(WRITABLE, 0)
        self.regs.update(DEFAULTS)
        self.regs[DIAG_STAT] = 0
        self.out = dict.fromkeys(OUTPUTS, 0)      # raw data fields, flags added on read
        self.nd: set[int] = set()
        self.ready_ns = t_ns + STARTUP_NS
        self.shift_out = 0x0000                   # what DOUT clocks out in the next word
        self.sleep_until_ns = -1
        self._configure_sampling(t_ns)

    def _configure_sampling(self, t_ns: int) -> None:
        """(Re)start the sample clock at t_ns (power-on, reset, a SMPL_PRD write) and the
        filter (also on a SENS_AVG write): the history is refilled at the next sample."""
        p = self.regs[SMPL_PRD]
        base = TIME_BASE_NS_X16384 * (SLOW_TIME_BASE if p & SMPL_PRD_TIME_BASE else 1)
        self._period_x16384 = base * ((p & 0x7F) + 1)
        self._clock0_ns = max(t_ns, getattr(self, "ready_ns", t_ns))
        self._next_k = 1                          # sample k at clock0 + k·period
        self._set_filter(self.regs[SENS_AVG])

    @property
    def sample_rate_hz(self) -> float:
        return 16384 * 1e9 / self._period_x16384

    def _sample_time(self, k: int) -> int:
        return self._clock0_ns + k * self._period_x16384 // 16384

    # -- sampling -------------------------------------------------------------------
    def flush(self, t_ns: int) -> None:
        """Catch up with the truth to t_ns if the last sample is older than FLUSH_NS (the
        world calls this every quantum, so the truth's ring never runs past the part)."""
        if t_ns - self._sample_time(self._next_k - 1) >= FLUSH_NS:
            self._sample_to(t_ns)

    def _sample_to(self, t_ns: int) -> None:
        if t_ns < self.ready_ns or t_ns < self.sleep_until_ns:
            return
        times = []
        while self._sample_time(self._next_k) <= t_ns:
            times.append(self._sample_time(self._next_k))
            self._next_k += 1
        if not times:
            return
        t = np.array(times, dtype=np.int64)
        raw = self.truth.at(t)                                   # (k, 9) SI and gauss
        x = np.empty_like(raw)
        x[:, 0:3] = np.degrees(raw[:, 3:6])                      # gyro °/s
        x[:, 3:6] = raw[:, 0:3] / G_M_S2                         # accel g
        x[:, 6:9] = raw[:, 6:9]                                  # magn gauss
        s0, s1 = int(t[0]) // NS_PER_S, int(t[-1]) // NS_PER_S
        if s0 == s1:                                             # the drift steps at seconds
            x += self.errors.bias_at(int(t[0]))
        else:
            x += np.array([self.errors.bias_at(int(tk)) for tk in t])
        x += self.errors.noise(len(t), self.sample_rate_hz)
        self._quantise(self._filter(x))
        self.nd = set(OUTPUTS)

    def _set_filter(self, sens_avg: int) -> None:
        """SENS_AVG[2:0] = M: two moving averages of 2^M taps, i.e. one triangular
        (Bartlett) window of 2^(M+1) - 1 taps, weights (N - |k|)/N²."""
        n = 1 << min(sens_avg & 0x7, 6)
        self._taps = n
        self._weights = (n - np.abs(np.arange(-(n - 1), n))) / (n * n)   # oldest first
        self._hist_x: np.ndarray | None = None

    def _filter(self, x: np.ndarray) -> np.ndarray:
        """The newest output of the Bartlett window (the registers hold only that): one
        weighted sum over the last 2N - 1 inputs, so it does not depend on how the
        samples were batched. The history starts full of the first input."""
        w = self._weights
        if len(w) == 1:
            return x[-1]
        if self._hist_x is None:
            self._hist_x = np.repeat(x[:1], len(w) - 1, axis=0)
        xs = np.concatenate([self._hist_x, x])
        self._hist_x = xs[-(len(w) - 1):]
        return w @ xs[-len(w):]

    def _quantise(self, y: np.ndarray) -> None:
        gyro_range, gyro_lsb = gyro_scale(self.regs[SENS_AVG])
        over = False
        for i, addr in enumerate((XGYRO_OUT, YGYRO_OUT, ZGYRO_OUT)):
            v = y[i] + signed(self.regs[XGYRO_OFF + 2 * i], 13) * GYRO_OFF_LSB
            over |= abs(v) > gyro_range
            self.out[addr] = _field(int(round(max(-gyro_range, min(gyro_range, v)) / gyro_lsb)), 14)
        for i, addr in enumerate((XACCL_OUT, YACCL_OUT, ZACCL_OUT)):
            v = y[3 + i] + signed(self.regs[XACCL_OFF + 2 * i], 12) * ACCL_OFF_LSB
            over |= abs(v) > ACCEL_RANGE_G
            self.out[addr] = _field(int(round(max(-ACCEL_RANGE_G, min(ACCEL_RANGE_G, v)) / ACCEL_LSB_G)), 14)
        for i, addr in enumerate((XMAGN_OUT, YMAGN_OUT, ZMAGN_OUT)):
            v = y[6 + i]
            over |= abs(v) > MAGN_RANGE_GAUSS
            self.out[addr] = _field(int(round(max(-MAGN_RANGE_GAUSS, min(MAGN_RANGE_GAUSS, v)) / MAGN_LSB_GAUSS)), 14)
        self.out[SUPPLY_OUT] = int(round(SUPPLY_V / SUPPLY_LSB_V)) & 0x3FFF
        self.out[TEMP_OUT] = _field(int(round((TEMP_C - TEMP_ZERO_C) / TEMP_LSB_C)), 12)
        self.out[AUX_ADC] = 0                                    # AUX input not wired
        if over:
            self.regs[DIAG_STAT] |= DIAG_OVER_RANGE

    # -- registers ------------------------------------------------------------------
    def _read(self, addr: int, state) -> int:
        regs, nd = state
        addr &= 0x7E
        if addr in OUTPUTS:
            word = self.out[addr] | (ND if addr in nd else 0) | (EA if regs[DIAG_STAT] else 0)
            nd.discard(addr)
            return word
        if addr == PRODUCT_ID:
            return PRODUCT_ID_VALUE
        if addr == DIAG_STAT:
            word = regs[DIAG_STAT]
            regs[DIAG_STAT] = 0                   # the flags clear when read
            return word
        if addr == GLOB_CMD:                      # never reached: a read of it is a burst
            return 0
        return regs.get(addr, 0)

    def _write(self, byte_addr: int, value: int, t_ns: int, regs) -> None:
        addr, high = byte_addr & 0x7E, byte_addr & 1
        if addr not in WRITABLE:
            return
        old = regs[addr]
        new = (old & 0x00FF) | (value << 8) if high else (old & 0xFF00) | value
        if addr == GLOB_CMD:
            self._command(new, t_ns, regs)
            return
        regs[addr] = new
        if addr == SMPL_PRD and new != old:
            self._configure_sampling(t_ns)
        elif addr == SENS_AVG and new != old:
            self._set_filter(new)
        elif addr == SLP_CNT and new & 0x1FF:
            # b7:0 sleep for that many 0.5 s; b8 power down: with no RST line wired, off
            # until the world restarts (docs/imu.md)
            self.sleep_until_ns = (2**63 - 1 if new & 0x100
                                   else t_ns + (new & 0xFF) * 500_000_000)
            self._clock0_ns, self._next_k = self.sleep_until_ns, 1
            regs[SLP_CNT] = 0

    def _command(self, cmd: int, t_ns: int, regs) -> None:
        if cmd & CMD_SOFTWARE_RESET:
            self.stats["resets"] += 1
            self._power_on(t_ns)
            return
        if cmd & CMD_FACTORY_RESTORE:
            for a in (XGYRO_OFF, YGYRO_OFF, ZGYRO_OFF, XACCL_OFF, YACCL_OFF, ZACCL_OFF):
                regs[a] = 0
        if cmd & CMD_AUTONULL:                    # the gyro trims null the present output
            lsb = gyro_scale(regs[SENS_AVG])[1]
            for i, a in enumerate((XGYRO_OUT, YGYRO_OUT, ZGYRO_OUT)):
                rate = signed(self.out[a], 14) * lsb
                trim = signed(regs[XGYRO_OFF + 2 * i], 13) - int(round(rate / GYRO_OFF_LSB))
                regs[XGYRO_OFF + 2 * i] = _field(max(-4096, min(4095, trim)), 13)

    # -- the SPI slave (bus/spi.py) -----------------------------------------------------
    def respond(self, mosi: bytes, t_ns: int) -> bytes:
        """What DOUT clocks out while `mosi` clocks in from t_ns (nothing changes)."""
        return self._transact(mosi, t_ns, commit=False)

    def receive(self, mosi: bytes, end_ns: int) -> Verdict:
        """The CS-low period as it was clocked (`mosi`, possibly cut short), ending at
        end_ns: the part acts on it."""
        t_ns = end_ns - len(mosi) * 8 * 1_000_000_000 // self.bit_rate_hz
        self._transact(mosi, t_ns, commit=True)
        if self._verdict.result != "NOT_READY":
            self.last_cs_rise_ns = end_ns
        return self._verdict

    def _transact(self, mosi: bytes, t_ns: int, *, commit: bool) -> bytes:
        word_ns = 16 * 1_000_000_000 // self.bit_rate_hz
        if t_ns < self.ready_ns or t_ns < self.sleep_until_ns:
            if commit:                            # not up, or asleep: DOUT undriven
                self.stats["ignored_not_ready"] += 1
                self._verdict = Verdict(False, "NOT_READY")
            return b"\xff" * len(mosi)
        # only the first word of a CS-low period can be a command (the stall rule), and
        # it acts at its end: the registers hold the samples up to then
        self._sample_to(t_ns + word_ns)
        regs = self.regs if commit else dict(self.regs)
        state = (regs, self.nd if commit else set(self.nd))
        shift_out = self.shift_out
        out = bytearray()
        burst: list[int] = []
        result = "OK"
        # the last CS-low period ended too recently: the part is still busy with it
        ready = t_ns - self.last_cs_rise_ns >= STALL_NS
        for k in range(len(mosi) // 2):
            w = mosi[2 * k] << 8 | mosi[2 * k + 1]
            out += shift_out.to_bytes(2, "big")
            if burst:                             # DIN is ignored during a burst
                shift_out = burst.pop(0)
                continue
            if not ready:                         # no stall before this word: not taken
                shift_out = 0x0000
                result = "STALL"
                if commit:
                    self.stats["stall_violations"] += 1
                continue
            ready = False                         # busy until SCLK idles a stall time
            t_end = t_ns + (k + 1) * word_ns
            if w & 0x8000:                        # write one byte
                if commit:
                    self.stats["writes"] += 1
                    self._write((w >> 8) & 0x7F, w & 0xFF, t_end, regs)
                shift_out = 0x0000
            elif (w >> 8) & 0x7E == GLOB_CMD:     # burst: one sample, 12 words
                if commit:
                    self.stats["bursts"] += 1
                    if self.bit_rate_hz > MAX_BURST_SCLK_HZ:
                        self.stats["overclocked"] += 1
                words = [self._read(a, state) for a in BURST]
                shift_out, burst = words[0], words[1:] + [0x0000]
            else:
                shift_out = self._read((w >> 8) & 0x7F, state)
        if len(mosi) % 2:                         # CS rose mid-word: the word is lost
            out += shift_out.to_bytes(2, "big")[:1]
            result = "SPI_FAILURE"
        if burst or len(mosi) % 2:                # CS rose early: what was due is gone
            shift_out = 0x0000
        if commit:
            if result == "SPI_FAILURE":
                self.regs[DIAG_STAT] |= DIAG_SPI_FAILURE
                self.stats["spi_failures"] += 1
            if self.bit_rate_hz > MAX_SCLK_HZ:
                self.stats["overclocked"] += 1
            self.shift_out = shift_out
            self.stats["transactions"] += 1
            self.stats["words"] += len(mosi) // 2
            self._verdict = Verdict(result == "OK", result)
        return bytes(out)

    # the wire asks a slave for its frame only when it has no `respond`
    def miso_frame(self) -> bytes:
        return self.shift_out.to_bytes(2, "big")


__all__ = ["Adis16405", "Verdict"]
