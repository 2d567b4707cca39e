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

    @property
    def pose(self) -> gait.BodyPose:
        return gait.BodyPose(self.roll_rad, self.pitch_rad, 0.0)

    def to_body(self, leg: LegGeometry, p_level: np.ndarray) -> np.ndarray:
        """A planned foot position (O_i, in the level frame) as the body, turned by the
        correction, must reach it: T''⁻¹ of the correction's pose (Eq. (10))."""
        if self.roll_rad == 0.0 and self.pitch_rad == 0.0:
            return p_level
        return carry(leg, p_level, gait.body_from_level(self.pose))


def to_level(leg: LegGeometry, p_body: np.ndarray, roll_rad: float, pitch_rad: float) -> np.ndarray:
    """A measured foot position (O_i) in the level frame, for a body at (roll, pitch):
    T'' of that pose, its rotation about O_R's origin (gait.t_double_prime)."""
    return carry(leg, p_body, gait.t_double_prime(gait.BodyPose(roll_rad, pitch_rad, 0.0)))


def carry(leg: LegGeometry, p_leg: np.ndarray, m_robot: np.ndarray) -> np.ndarray:
    """A point in O_i moved by the 4×4 transform `m_robot` acting in O_R."""
    p = kinematics.leg_to_robot(leg, p_leg)
    q = m_robot[:3, :3] @ p + m_robot[:3, 3]
    return kinematics.robot_to_leg(leg, q)
