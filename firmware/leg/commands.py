"""The leg node's command interface: what the protocol endpoint (firmware/protocol)
hands the firmware, and the status it reads back. Plain frozen dataclasses.

These are the servo firmware's own requests, named for what the servo does (MoveFoot,
SetTorque, CutDrives, ...): the wire's commands (firmware/protocol/commands.py, named as
docs/protocol.md names them: FOOT_TARGET, TORQUE_ENABLE, ...) differ in units and rules,
and firmware/leg/spi_slave.py translates one into the other.

Rejections are typed and leave the previous command in force:
- an unreachable foot target raises the kinematics error (firmware/kinematics.py:
  UnreachableError or JointRangeError);
- a malformed field raises CommandRejected naming it.
Joint targets beyond a joint's range are clamped to it (OpenServo clamps its seek to
min/max seek) and reported in CommandResult.clamped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MAX_MOVE_TIME_MS = 65535      # 16-bit on the wire


class CommandRejected(ValueError):
    """A command with a bad field; the message names the field."""

    def __init__(self, field: str, problem: str):
        self.field = field
        super().__init__(f"{field}: {problem}")


@dataclass(frozen=True)
class MoveFoot:
    """Move the foot to (x, y, z) mm in the leg frame O_i in `move_time_ms`."""
    x_mm: float
    y_mm: float
    z_mm: float
    move_time_ms: float


@dataclass(frozen=True)
class MoveJoints:
    """Move the three joints (rad, the seed's DH convention) in `move_time_ms`."""
    q_rad: tuple[float, float, float]
    move_time_ms: float

    @classmethod
    def from_deg(cls, q_deg, move_time_ms: float) -> "MoveJoints":
        return cls(tuple(math.radians(v) for v in q_deg), move_time_ms)


@dataclass(frozen=True)
class JointKeypoint:
    """Queue one keypoint on one joint (1..3): OpenServo's keypoint, in joint units."""
    joint: int
    duration_ms: float
    q_rad: float
    in_velocity_rad_s: float = 0.0
    out_velocity_rad_s: float = 0.0


@dataclass(frozen=True)
class SetTorque:
    """Torque on or off for the joints selected (all by default). On clears a latched
    overcurrent trip or emergency stop and holds where the joint is."""
    on: bool
    joints: tuple[bool, bool, bool] = (True, True, True)


@dataclass(frozen=True)
class SetJointGains:
    """PD gains for one joint (1..3): 8.8 fixed point, deadband in encoder counts."""
    joint: int
    kp_q8: int
    kd_q8: int
    deadband_counts: int


@dataclass(frozen=True)
class HoldPosition:
    """Stop where you are: drop every queued move, hold the measured position."""


@dataclass(frozen=True)
class CutDrives:
    """The servo's emergency stop: cut every drive at once and latch; only
    SetTorque(on=True) releases it (spi_slave releases it on the wire's RESET too)."""


@dataclass(frozen=True)
class CommandResult:
    accepted: bool = True
    clamped: tuple[bool, bool, bool] = (False, False, False)
    queued: bool = True             # JointKeypoint: False if the queue was full


@dataclass(frozen=True)
class JointStatus:
    q_rad: float
    seek_rad: float
    current_a: float
    drive: int                  # signed PWM duty, -PWMPER..PWMPER, 0 when off
    moving: bool
    at_limit: bool
    overcurrent: bool
    torque_on: bool


@dataclass(frozen=True)
class LegStatus:
    ticks: int
    joints: tuple[JointStatus, JointStatus, JointStatus]
    foot_contact: bool          # debounced
    emergency_stop: bool
