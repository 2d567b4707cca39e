"""Body levelling (seed §4.3 and §5: "levelling the body over uneven ground").

Two parts. The footholds (footholds.py) are kept in the level frame: each touchdown's
height comes from the measured joints turned by the IMU's roll and pitch (to_level), so
the plan's feet stand on the ground as it is, seen from a level body; sent as they are,
they hold the body level. What that leaves (a foothold's error, a foot that slid) the
integral loop here takes out: each gait tick the correction turns by `gain` times the
attitude error against the commanded roll and pitch (level, or a scenario's pose), at
most `max_rate` a second and `limit` in all, and reaches every foot target through
T''⁻¹ of the correction's pose (Eq. (10), gait.body_from_level): the standing feet stay
where they are on the ground, and the body turns over them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mrowa.firmware import gait, kinematics
from mrowa.firmware.kinematics import LegGeometry

DEG = math.pi / 180.0


@dataclass(frozen=True)
class LevellingSettings:
    gain_per_s: float = 2.0           # correction rate per rad of error: τ = 0.5 s
    max_rate_rad_s: float = 6.0 * DEG
    limit_rad: float = 18.0 * DEG     # the body pose's range is ±20° (docs/gait.md)


@dataclass
class Levelling:
    settings: LevellingSettings = LevellingSettings()
    enabled: bool = True
    roll_rad: float = 0.0             # the correction now
    pitch_rad: float = 0.0

    def update(self, dt_s: float, est_roll: float, est_pitch: float,
               want_roll: float = 0.0, want_pitch: float = 0.0) -> None:
        if not self.enabled:
            return
        s = self.settings
        step = s.max_rate_rad_s * dt_s

        def turn(now: float, err: float) -> float:
            d = max(-step, min(step, s.gain_per_s * err * dt_s))
            return max(-s.limit_rad, min(s.limit_rad, now + d))

        self.roll_rad = turn(self.roll_rad, want_roll - est_roll)
        self.pitch_rad = turn(self.pitch_rad, want_pitch - est_pitch)
        self._rot = None

    @property
    def pose(self) -> gait.BodyPose:
        return gait.BodyPose(self.roll_rad, self.pitch_rad, 0.0)

    def to_body(self, leg: LegGeometry, p_level: np.ndarray) -> np.ndarray:
        """A planned foot position (O_i, in the level frame) as the body, turned by the
        correction, must reach it: T''⁻¹ of the correction's pose (Eq. (10)); its
        offset_z is 0, so T''⁻¹ is the rotation (Rot(X, pitch)·Rot(Y, roll))ᵀ."""
        if self.roll_rad == 0.0 and self.pitch_rad == 0.0:
            return p_level
        if getattr(self, "_rot", None) is None:
            self._rot = tilt_rotation(self.roll_rad, self.pitch_rad, inverse=True)
        return carry(leg, p_level, self._rot)


def tilt_rotation(roll_rad: float, pitch_rad: float, inverse: bool = False):
    """Rot(X, pitch)·Rot(Y, roll) (T'' of Eq. (9) without its lift), or its inverse, as
    rows of plain floats: a gait tick turns a dozen points with it."""
    r = (kinematics.rot_x(pitch_rad) @ kinematics.rot_y(roll_rad))[:3, :3]
    return tuple(map(tuple, r.T if inverse else r))


def to_level(leg: LegGeometry, p_body: np.ndarray, rot) -> np.ndarray:
    """A measured foot position (O_i) in the level frame, for a body turned by `rot`
    (tilt_rotation of its roll and pitch): T'' of that pose about O_R's origin."""
    return carry(leg, p_body, rot)


def carry(leg: LegGeometry, p_leg, rot) -> np.ndarray:
    """A point in O_i turned by the 3×3 `rot` about O_R's origin (Eq. (1) there and back,
    in floats)."""
    x, y, z = float(p_leg[0]), float(p_leg[1]), float(p_leg[2])
    if leg.rot_z_pi:
        x, y = -x, -y
    x += leg.l1_mm
    y += leg.l2_mm
    qx = rot[0][0] * x + rot[0][1] * y + rot[0][2] * z - leg.l1_mm
    qy = rot[1][0] * x + rot[1][1] * y + rot[1][2] * z - leg.l2_mm
    qz = rot[2][0] * x + rot[2][1] * y + rot[2][2] * z
    if leg.rot_z_pi:
        qx, qy = -qx, -qy
    return np.array([qx, qy, qz])
