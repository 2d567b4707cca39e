"""The leg board's sensors, quantised as the hardware gives them:
- the magnetic encoder behind each servo: AS5045, 12-bit absolute (0.088°/count);
- the bidirectional current-sense amplifier (LMP8601-like: gain 20 V/V over a 0.1 Ω
  shunt in series with the winding, VS/2 = 2.5 V at zero current, the output clamped to
  its rails 0..5 V) into the HCS12's 10-bit ATD at a 5 V reference;
- the foot switch, which bounces for a few ms on make and break.
Random draws (ATD noise, switch bounce) come from a generator seeded from the run seed
and the sensor's user name through SHA-256 (DESIGN §3).
"""

from __future__ import annotations

import hashlib
import math
import random
from dataclasses import dataclass

ENCODER_BITS = 12
ENCODER_COUNTS = 1 << ENCODER_BITS
ATD_BITS = 10
ATD_MAX = (1 << ATD_BITS) - 1
COUNTS_PER_RAD = ENCODER_COUNTS / (2.0 * math.pi)


def seeded_rng(seed: int | str, user: str) -> random.Random:
    digest = hashlib.sha256(f"{seed}/{user}".encode("utf-8")).digest()
    return random.Random(int.from_bytes(digest[:8], "big"))


@dataclass(frozen=True)
class EncoderParams:
    zero_counts: int = 2048     # the magnet is mounted so joint angle 0 reads mid-scale
    direction: int = 1          # +1: counts grow with the DH joint angle

    def counts(self, q_rad: float) -> int:
        return (math.floor(self.direction * q_rad * COUNTS_PER_RAD) + self.zero_counts) % ENCODER_COUNTS


@dataclass(frozen=True)
class CurrentSenseParams:
    gain_v_per_v: float = 20.0      # LMP8601
    shunt_ohm: float = 0.1
    zero_v: float = 2.5             # VS/2 at zero current
    rail_low_v: float = 0.0
    rail_high_v: float = 5.0
    vref_v: float = 5.0             # ATD reference
    noise_lsb: float = 0.5          # rms, amplifier + ATD, in ATD counts

    def volts(self, current_a: float) -> float:
        v = self.zero_v + self.gain_v_per_v * self.shunt_ohm * current_a
        if v < self.rail_low_v:
            return self.rail_low_v
        if v > self.rail_high_v:
            return self.rail_high_v
        return v

    def counts(self, volts: float) -> int:
        c = math.floor(volts * ((1 << ATD_BITS) / self.vref_v))
        if c < 0:
            return 0
        if c > ATD_MAX:
            return ATD_MAX
        return c


class CurrentSense:
    """Amplifier + ATD for one joint; noise added at the ATD input."""

    __slots__ = ("p", "_k", "_v0", "_counts_per_v", "_noise_v", "_random", "_spare", "_lo", "_hi")

    def __init__(self, params: CurrentSenseParams, rng: random.Random):
        self.p = params
        self._k = params.gain_v_per_v * params.shunt_ohm
        self._v0 = params.zero_v
        self._counts_per_v = (1 << ATD_BITS) / params.vref_v
        self._noise_v = params.noise_lsb / self._counts_per_v
        self._random = rng.random
        self._spare: float | None = None    # the pair's second normal draw, kept for the next read
        self._lo, self._hi = params.rail_low_v, params.rail_high_v

    def read(self, current_a: float) -> int:
        v = self._v0 + self._k * current_a
        if v < self._lo:
            v = self._lo
        elif v > self._hi:
            v = self._hi
        if self._noise_v:
            # rng.gauss(0, noise) inline, draw for draw (its Box–Muller pair: one normal
            # per read, the second kept for the next); this runs 3000 times a simulated
            # second per leg (tests/test_plant_electronics.py holds it to rng.gauss)
            z = self._spare
            if z is None:
                random = self._random
                x2pi = random() * math.tau
                g2rad = math.sqrt(-2.0 * math.log(1.0 - random()))
                z = math.cos(x2pi) * g2rad
                self._spare = math.sin(x2pi) * g2rad
            else:
                self._spare = None
            v += 0.0 + z * self._noise_v
        c = int(v * self._counts_per_v)       # v >= 0 less noise: int() floors there
        if c < 0:
            return 0
        if c > ATD_MAX:
            return ATD_MAX
        return c


class FootSwitch:
    """The switch as the GPIO pin sees it: the mechanical state, but for `bounce_ns`
    after each change the pin reads at random."""

    __slots__ = ("bounce_ns", "state", "_until_ns", "_random")

    def __init__(self, bounce_ns: int, rng: random.Random, state: bool = False):
        self.bounce_ns = bounce_ns
        self.state = state
        self._until_ns = -1
        self._random = rng.random

    def set(self, pressed: bool, now_ns: int) -> None:
        if pressed != self.state:
            self.state = pressed
            self._until_ns = now_ns + self.bounce_ns

    def read(self, now_ns: int) -> bool:
        if now_ns < self._until_ns:
            return self._random() < 0.5
        return self.state
