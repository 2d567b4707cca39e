"""What the IMU senses, as the physics has it: the body's specific force, angular rate
and the magnetic field at the IMU site, in the site's axes, after every MuJoCo timestep.

The world appends one record per timestep (MuJoCo's accelerometer, gyro and magnetometer
sensors); the part (adis16405.py) samples it at its own clock, holding the latest record
at or before each sample time (zero-order hold of the physics). Records are kept in a ring
long enough for the part to catch up at every read and at its periodic flush.
"""

from __future__ import annotations

import numpy as np

G_M_S2 = 9.80665          # the accelerometer's g (its scale is in mg)
GAUSS_PER_TESLA = 1e4
CHANNELS = 9              # specific force xyz (m/s²), rate xyz (rad/s), field xyz (gauss)


class TruthLog:
    def __init__(self, capacity: int = 1024):
        self.capacity = capacity
        self.t_ns = np.zeros(capacity, dtype=np.int64)
        self.values = np.zeros((capacity, CHANNELS))
        self.count = 0                      # records appended so far

    def append(self, t_ns: int, accel_m_s2, gyro_rad_s, magn_tesla) -> None:
        i = self.count % self.capacity
        if self.count and t_ns <= self.t_ns[(self.count - 1) % self.capacity]:
            raise ValueError(f"truth at {t_ns} ns is not after the last record")
        self.t_ns[i] = t_ns
        v = self.values[i]
        v[0:3] = accel_m_s2
        v[3:6] = gyro_rad_s
        v[6:9] = magn_tesla
        v[6:9] *= GAUSS_PER_TESLA
        self.count += 1

    @property
    def oldest_ns(self) -> int:
        if self.count == 0:
            raise LookupError("no truth recorded yet")
        return int(self.t_ns[0 if self.count <= self.capacity else self.count % self.capacity])

    @property
    def latest_ns(self) -> int:
        if self.count == 0:
            raise LookupError("no truth recorded yet")
        return int(self.t_ns[(self.count - 1) % self.capacity])

    def at(self, times_ns: np.ndarray) -> np.ndarray:
        """(k, 9): the latest record at or before each time (sorted, within the ring)."""
        n = min(self.count, self.capacity)
        start = self.count - n
        order = (np.arange(start, self.count) % self.capacity)
        ts = self.t_ns[order]
        idx = np.searchsorted(ts, times_ns, side="right") - 1
        if len(idx) and idx[0] < 0:
            raise LookupError(f"truth at {int(times_ns[0])} ns is older than the ring "
                              f"({int(ts[0]) if n else None} ns)")
        return self.values[order[idx]]
