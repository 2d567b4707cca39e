"""What the mechanics (the MuJoCo world, the pymunk test stand, a conformance harness)
and the leg nodes exchange every quantum: joint torques in, joint state out.

Joint angles follow the seed's Denavit–Hartenberg convention exactly (firmware/
kinematics.py): q1 coxa about the vertical, q2 femur (positive lifts the foot),
q3 tibia (negative bends the knee: the insect posture). SI units: rad, rad/s, N·m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrowa.config import Where, as_float, reject_unknown


@dataclass
class LegMechanicalState:
    """One leg's mechanical state as its sensors see it (before quantisation)."""

    q_rad: np.ndarray          # shape (3,)
    qd_rad_s: np.ndarray       # shape (3,)
    foot_contact: bool         # the foot switch's mechanical state (before debouncing)


@dataclass
class LegDrive:
    """What one leg's motors apply to its joints during the next quantum."""

    torque_nm: np.ndarray      # shape (3,), at the joint (after the gearbox)


@dataclass(frozen=True)
class InitialPose:
    """Where the robot is put down: the body origin's ground position and heading.
    yaw 0 puts the body +Y along world +Y (the default walking direction)."""

    x_mm: float = 0.0
    y_mm: float = 0.0
    yaw_deg: float = 0.0

    @classmethod
    def from_table(cls, raw, where: Where) -> "InitialPose":
        """A scenario's [initial_pose] table: x_mm, y_mm, yaw_deg, each optional."""
        reject_unknown(raw, {"x_mm", "y_mm", "yaw_deg"}, where)
        return cls(**{k: as_float(v, where / k, lo=-360.0, hi=360.0) if k == "yaw_deg"
                      else as_float(v, where / k) for k, v in raw.items()})
