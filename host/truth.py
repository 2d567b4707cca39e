"""The simulator's truth for the dashboard: where the robot's body really is and how it
is really tilted (plant/world.py GroundTruth), to show beside what the robot estimates.
The robot does not know it; its own estimate comes over the host link (H4 telemetry).

It reaches the dashboard two ways (docs/host-link.md H9), at each of the world's progress
points (every 100 ms of virtual time, the telemetry's rate), read from the ground-truth
sample the world already takes at that gait tick, so the run itself does not change:

- the hosted run (`mrowa host`, host/twin.py): the world is in the dashboard's process
  and lockstep hands each `Truth` to the dashboard's feed directly;
- the cluster (`mrowa run --dashboard`): the world process writes it on its stdout, one
  line beside its progress lines, which the launcher already follows:

      truth <t_ns> <x> <y> <z> <roll> <pitch> <yaw>

  integers only: position in 0.01 mm (world frame), angles in µrad (roll about the
  body's forward Y axis, pitch about its lateral X axis, yaw about world Z, wrapped).
  The launcher parses the numbers and nothing else; a line that does not fit is ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TAG = b"truth"
MAX_POS_CMM = 10**9           # 10 km: anything farther is not a position in this world
MAX_ANGLE_URAD = 7_000_000    # > 2π: roll, pitch and a wrapped yaw are all within ±π


@dataclass(frozen=True)
class Truth:
    t_ns: int
    position_mm: tuple[float, float, float]     # body origin O_R, world frame
    rpy_rad: tuple[float, float, float]         # roll, pitch, yaw (world.py's convention)

    @classmethod
    def of(cls, gt) -> "Truth":
        """From a plant.world.GroundTruth (only read)."""
        p, a = gt.body_position_mm, gt.body_rpy_rad
        return cls(int(gt.t_ns), (float(p[0]), float(p[1]), float(p[2])),
                   (float(a[0]), float(a[1]), float(a[2])))


def format_line(t: Truth) -> str:
    """The world's stdout line for one sample (no newline)."""
    pos = " ".join(str(round(v * 100)) for v in t.position_mm)
    yaw = (t.rpy_rad[2] + math.pi) % (2 * math.pi) - math.pi
    ang = " ".join(str(round(v * 1e6)) for v in (t.rpy_rad[0], t.rpy_rad[1], yaw))
    return f"truth {t.t_ns} {pos} {ang}"


def parse_line(line: bytes) -> Truth | None:
    """A `truth` line back into a Truth, or None if it is not one (wrong field count,
    not decimal integers, out of range)."""
    parts = line.split()
    if len(parts) != 8 or parts[0] != TAG:
        return None
    nums = []
    for p in parts[1:]:
        s = p[1:] if p[:1] == b"-" else p
        if not s.isdigit() or len(s) > 19:
            return None
        nums.append(int(p))
    t_ns, pos, ang = nums[0], nums[1:4], nums[4:7]
    if t_ns < 0 or any(abs(v) > MAX_POS_CMM for v in pos) or any(abs(v) > MAX_ANGLE_URAD for v in ang):
        return None
    return Truth(t_ns, tuple(v / 100 for v in pos), tuple(v / 1e6 for v in ang))  # type: ignore[arg-type]
