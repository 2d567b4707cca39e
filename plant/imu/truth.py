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
    """Each record is written twice, at i and i + capacity, so the last `capacity`
    records always lie in one slice, in order (no copying to look them up)."""

    def __init__(self, capacity: int = 1024):
        self.capacity = capacity
        self.t_ns = np.zeros(2 * capacity, dtype=np.int64)
        self.values = np.zeros((2 * capacity, CHANNELS))
        self.count = 0                      # records appended so far
        self._latest_ns = 0                 # the last record's time (a Python int: read every timestep)
        # a reader behind the physics (the world's bus trails it by a window) sets the
        # physics' time as it was then: records from it on are not yet written for it
        self.horizon_ns: int | None = None

    def append(self, t_ns: int, accel_m_s2, gyro_rad_s, magn_tesla) -> None:
        if self.count and t_ns <= self._latest_ns:
            raise ValueError(f"truth at {t_ns} ns is not after the last record")
        i = self.count % self.capacity
        v = self.values[i]
        v[0:3] = accel_m_s2
        v[3:6] = gyro_rad_s
        v[6:9] = magn_tesla
        v[6:9] *= GAUSS_PER_TESLA
        self.values[i + self.capacity] = v
        self.t_ns[i] = self.t_ns[i + self.capacity] = t_ns
        self._latest_ns = t_ns
        self.count += 1

    def _window(self) -> slice:
        n = min(self.count, self.capacity)
        start = (self.count - n) % self.capacity
        return slice(start, start + n)

    @property
    def oldest_ns(self) -> int:
        if self.count == 0:
            raise LookupError("no truth recorded yet")
        return int(self.t_ns[self._window().start])

    @property
    def latest_ns(self) -> int:
        if self.count == 0:
            raise LookupError("no truth recorded yet")
        return self._latest_ns

    def at(self, times_ns: np.ndarray) -> np.ndarray:
        """(k, 9): the latest record at or before each time (sorted, within the ring), and
        before the horizon if one is set."""
        w = self._window()
        ts = self.t_ns[w]
        idx = np.searchsorted(ts, times_ns, side="right") - 1
        if self.horizon_ns is not None:
            idx = np.minimum(idx, np.searchsorted(ts, self.horizon_ns, side="left") - 1)
        if len(idx) and idx[0] < 0:
            raise LookupError(f"truth at {int(times_ns[0])} ns is older than the ring "
                              f"({int(ts[0]) if len(ts) else None} ns)")
        return self.values[w][idx]
