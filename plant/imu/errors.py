"""The IMU's sensor errors, from the ADIS16405 datasheet's figures (docs/imu.md): white
noise at the noise density, a bias drawn within the initial-bias figure at power-on, and a
slow bias drift of the in-run bias stability's size. Seeded per run, one generator per
kind of error, so a run's errors do not depend on when the part is read.

Units are the part's own: gyro °/s, accelerometer g, magnetometer gauss.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mrowa.bus.faults import seed_for

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class TriadErrors:
    """One sensor triad's error figures."""

    noise_density: float          # white noise, units/√Hz: per sample σ = density·√fs
    initial_bias: float           # ± this, uniform per axis, fixed from power-on
    bias_instability: float       # 1σ of the drift: first-order Gauss-Markov ...
    drift_time_s: float = 100.0   # ... with this correlation time, stepped once a second


# ADIS16400/16405 Rev B as quoted in docs/imu.md (the noise density is the datasheet's
# rate noise density; ARW 2 °/√h and VRW 0.2 m/s/√h are the same white noise seen by
# Allan variance and are not added again)
GYRO = TriadErrors(noise_density=0.05, initial_bias=3.0, bias_instability=0.007)
ACCEL = TriadErrors(noise_density=0.5e-3, initial_bias=50e-3, bias_instability=0.2e-3)
MAGN = TriadErrors(noise_density=0.066e-3, initial_bias=0.0, bias_instability=0.0)
TRIADS = (GYRO, ACCEL, MAGN)      # the order of SensorErrors' nine channels


class SensorErrors:
    """Errors for channels (gyro x, y, z, accel x, y, z, magn x, y, z)."""

    def __init__(self, run_seed: int, triads=TRIADS):
        self.triads = triads
        self._noise = np.random.default_rng(seed_for(run_seed, "imu/noise"))
        self._drift_rng = np.random.default_rng(seed_for(run_seed, "imu/bias-drift"))
        bias_rng = np.random.default_rng(seed_for(run_seed, "imu/initial-bias"))
        self.density = np.repeat([t.noise_density for t in triads], 3)
        self.initial_bias = np.concatenate(
            [bias_rng.uniform(-t.initial_bias, t.initial_bias, 3) for t in triads])
        self._phi = np.repeat([math.exp(-1.0 / t.drift_time_s) for t in triads], 3)
        self._drift_sigma = np.repeat([t.bias_instability * math.sqrt(1.0 - math.exp(-2.0 / t.drift_time_s))
                                       for t in triads], 3)
        self._drift = np.zeros(9)
        self._drift_second = 0        # the drift holds over [second, second + 1 s)

    def bias_at(self, t_ns: int) -> np.ndarray:
        """The bias (initial + drift) in force at t_ns; the drift steps at whole seconds."""
        second = t_ns // NS_PER_S
        while self._drift_second < second:
            self._drift = self._phi * self._drift + self._drift_sigma * self._drift_rng.standard_normal(9)
            self._drift_second += 1
        return self.initial_bias + self._drift

    def noise(self, k: int, rate_hz: float) -> np.ndarray:
        """(k, 9) white noise for k samples at rate_hz: σ = density·√rate per sample, so
        its integral over t has σ = density·√t (the angle random walk of the density)."""
        return self._noise.standard_normal((k, 9)) * (self.density * math.sqrt(rate_hz))
