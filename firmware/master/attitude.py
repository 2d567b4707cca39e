"""The master's attitude estimate from the IMU: a Mahony complementary filter (Mahony,
Hamel & Pflimlin, IEEE TAC 2008) with the gyro's bias estimated, in the MC332.

The gyro's rate, less the bias estimate, turns the attitude; the accelerometer's "up"
pulls roll and pitch toward gravity (kp), its slow disagreement feeds the bias (ki); the
magnetometer's horizontal field pulls the heading toward the one it had at the start
(k_mag, about the vertical only, so a disturbed field never tilts the estimate).

Frames: the body O_R (X lateral, Y forward, Z up, the IMU's axes) and the level frame
(Z up, yaw 0 the start's heading). R maps body to level, R = Rz(yaw)·Rx(pitch)·Ry(roll)
as the world's truth names them (docs/geometry.md). Plain floats: this runs every gait
tick on a microcontroller's budget.

Calibration while the robot stands at the start (the leg odometry's assumption too: the
start is level): the gyro's mean is its bias; the accelerometer's mean less the "up" that
the standing feet imply (a plane through them, from the measured joint angles) is its
bias; the magnetometer gives the start's heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

DEG = math.pi / 180.0


@dataclass(frozen=True)
class AttitudeSettings:
    kp: float = 1.0                 # 1/s: accelerometer pull on roll and pitch
    ki: float = 0.02                # 1/s²: bias learning from the same error
    k_mag: float = 0.2              # 1/s: magnetometer pull on the heading
    accel_gate_g: float = 0.08      # use the accelerometer only while | |a| - 1 g | < this
    calibration_min: int = 50       # readings standing (1 s at 50/s): the biases' means to
                                    # ~0.05 °/s and ~0.5 mg (the noise densities over √1 s)
    max_accel_bias_g: float = 0.06  # beyond the part's ±50 mg: the start is not level


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(v):
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """q = qz(yaw)·qx(pitch)·qy(roll)."""
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    cx, sx = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(roll / 2), math.sin(roll / 2)
    # qz·qx
    w, x, y, z = cz * cx, cz * sx, sz * sx, sz * cx
    # ·qy
    return (w * cy - y * sy, x * cy - z * sy, w * sy + y * cy, z * cy + x * sy)


def rot_of(q) -> tuple[tuple[float, ...], ...]:
    w, x, y, z = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def rpy_of_rot(r) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of R = Rz(yaw)·Rx(pitch)·Ry(roll)."""
    pitch = math.asin(max(-1.0, min(1.0, r[2][1])))
    return math.atan2(-r[2][0], r[2][2]), pitch, math.atan2(-r[0][1], r[1][1])


@dataclass
class Attitude:
    settings: AttitudeSettings = field(default_factory=AttitudeSettings)
    q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    bias_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_bias_g: tuple[float, float, float] = (0.0, 0.0, 0.0)
    valid: bool = False               # calibrated, and running on readings
    t_ns: int | None = None           # the reading the estimate is at
    heading_ref: float = 0.0          # the field's heading in the level frame at the start
    yaw_unwrapped: float = 0.0
    readings: int = 0
    accel_used: int = 0

    def __post_init__(self):
        self._cal: list = []
        self._last_yaw = 0.0

    # -- calibration ------------------------------------------------------------------
    def calibrate(self, reading, up_body: tuple[float, float, float] | None) -> None:
        """One reading while the robot stands on the start. up_body: the unit normal of
        the standing feet's plane in O_R (None if the feet are not all down)."""
        self._cal.append((reading, up_body))

    @property
    def calibrated_enough(self) -> bool:
        return sum(1 for _r, up in self._cal if up is not None) >= self.settings.calibration_min

    def finish_calibration(self) -> bool:
        """Bias and the start attitude from the standing readings; False if too few."""
        cal = [(r, up) for r, up in self._cal if up is not None]
        self._cal = []
        if len(cal) < self.settings.calibration_min:
            return False
        n = len(cal)
        g = [sum(r.gyro_dps[i] for r, _ in cal) / n * DEG for i in range(3)]
        a = [sum(r.accel_g[i] for r, _ in cal) / n for i in range(3)]
        m = [sum(r.magn_gauss[i] for r, _ in cal) / n for i in range(3)]
        up = [sum(u[i] for _, u in cal) / n for i in range(3)]
        un = _norm(up)
        up = [v / un for v in up]
        self.bias_rad_s = tuple(g)
        ab = tuple(a[i] - up[i] for i in range(3))
        if math.hypot(ab[0], ab[1]) <= self.settings.max_accel_bias_g:
            self.accel_bias_g = ab
        # the start attitude: the feet's plane is level; yaw 0
        roll = math.atan2(-up[0], up[2])
        pitch = math.asin(max(-1.0, min(1.0, up[1])))
        self.q = quat_from_rpy(roll, pitch, 0.0)
        h = self._level_field(m)
        self.heading_ref = math.atan2(h[0], h[1])
        self.t_ns = cal[-1][0].t_ns
        self.valid = True
        self.yaw_unwrapped = 0.0
        self._last_yaw = 0.0
        return True

    def _level_field(self, m):
        r = rot_of(self.q)
        return tuple(r[i][0] * m[0] + r[i][1] * m[1] + r[i][2] * m[2] for i in range(3))

    # -- the filter -------------------------------------------------------------------
    def update(self, reading, body_accel_g=None) -> None:
        """One checked reading (firmware/master/imu.Reading): turn the estimate from the
        last reading's time to this one's. body_accel_g: the body's own acceleration
        (O_R, g) as the walk planned it, if known: the accelerometer less it is gravity."""
        if not self.valid or self.t_ns is None or reading.t_ns <= self.t_ns:
            return
        s = self.settings
        kp, ki, k_mag, gate = s.kp, s.ki, s.k_mag, s.accel_gate_g
        dt = (reading.t_ns - self.t_ns) * 1e-9
        self.t_ns = reading.t_ns
        self.readings += 1
        bx, by, bz = self.bias_rad_s
        g = reading.gyro_dps
        wx, wy, wz = g[0] * DEG - bx, g[1] * DEG - by, g[2] * DEG - bz
        qw, qx, qy, qz = self.q
        # the rows of R that matter: "up" in O_R is R's third row (Rᵀ·e_z)
        ux, uy, uz = 2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)
        ab = self.accel_bias_g
        ax, ay, az = (reading.accel_g[0] - ab[0], reading.accel_g[1] - ab[1],
                      reading.accel_g[2] - ab[2])
        if body_accel_g is not None:
            ax, ay, az = ax - body_accel_g[0], ay - body_accel_g[1], az - body_accel_g[2]
        an = math.sqrt(ax * ax + ay * ay + az * az)
        if an > 0 and abs(an - 1.0) < gate:
            self.accel_used += 1
            ax, ay, az = ax / an, ay / an, az / an
            ex, ey, ez = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux   # a × up
            k = ki * dt
            bx, by, bz = bx - k * ex, by - k * ey, bz - k * ez
            wx, wy, wz = wx + kp * ex, wy + kp * ey, wz + kp * ez
        # the field in the level frame: its first two rows of R
        m = reading.magn_gauss
        hx = ((1 - 2 * (qy * qy + qz * qz)) * m[0] + 2 * (qx * qy - qw * qz) * m[1]
              + 2 * (qx * qz + qw * qy) * m[2])
        hy = (2 * (qx * qy + qw * qz) * m[0] + (1 - 2 * (qx * qx + qz * qz)) * m[1]
              + 2 * (qy * qz - qw * qx) * m[2])
        if hx * hx + hy * hy > 0.05 * 0.05:              # a usable horizontal field
            err = math.atan2(hx, hy) - self.heading_ref
            err = (err + math.pi) % (2 * math.pi) - math.pi
            # h = R̂·Rᵀ·f: a heading estimate short of the truth by δ shows the field's
            # heading δ past its reference: turn the estimate on by err about the vertical,
            # and learn the gyro's bias about it from the same error (as the accelerometer
            # does for roll and pitch)
            c = k_mag * err
            wx, wy, wz = wx + ux * c, wy + uy * c, wz + uz * c
            k = ki * err * dt
            bx, by, bz = bx - k * ux, by - k * uy, bz - k * uz
        self.bias_rad_s = (bx, by, bz)
        self._turn((wx, wy, wz), dt)
        qw, qx, qy, qz = self.q
        yaw = math.atan2(-2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz))
        self.yaw_unwrapped += (yaw - self._last_yaw + math.pi) % (2 * math.pi) - math.pi
        self._last_yaw = yaw

    def _turn(self, w, dt: float) -> None:
        """q ← q·exp(½·w·dt): a body-frame rate over dt, exactly."""
        rate = _norm(w)
        ang = rate * dt
        if ang < 1e-15:
            return
        k = math.sin(ang / 2) / rate
        dw, dx, dy, dz = math.cos(ang / 2), w[0] * k, w[1] * k, w[2] * k
        qw, qx, qy, qz = self.q
        a = qw * dw - qx * dx - qy * dy - qz * dz
        b = qw * dx + qx * dw + qy * dz - qz * dy
        c = qw * dy - qx * dz + qy * dw + qz * dx
        d = qw * dz + qx * dy - qy * dx + qz * dw
        n = math.sqrt(a * a + b * b + c * c + d * d)
        self.q = (a / n, b / n, c / n, d / n)

    def rpy(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in rad, yaw wrapped; see yaw_unwrapped."""
        return rpy_of_rot(rot_of(self.q))
