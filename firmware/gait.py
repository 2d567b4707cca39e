"""The tripod gait of the seed report (§4.1-4.3), as data.

Six foot positions per leg (in its frame O_i):
  0 mid, lifted · 1 forward, lifted · 2 forward, on ground · 3 mid, on ground ·
  4 rear, on ground · 5 rear, lifted
and Table 1's four stages, which give each tripod's phase:

  stage:          0  1  2  3
  legs 1, 3, 5:   0  1  2  3
  legs 2, 4, 6:   3  4  5  0

A *step* here is one tripod's stance stroke: the even legs push in stage 0→1 (phase
3→4), the odd legs in stage 2→3 (phase 2→3), each moving the body by the step
parameters of Eq. (6). So one loop of the four stages is two steps. (The seed says each
group moves the body "by half a step"; with Eq. (6) giving the displacement "during one
step" and each group's stroke being p_i3 - p_i2 = p_i4 - p_i3 = P_i, the two statements
cannot both hold. We keep the equations and call one stroke a step: docs/gait.md.)

Eq. (6)'s T' moves the stance feet relative to the body: by (-offset_x, +offset_y) and
a turn α_z. The body therefore moves the other way: T'^-1. We keep the seed's signs so
the equations read as printed; the body displacement printed and tested is the one the
stance feet imply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np

from mrowa.firmware.kinematics import LegGeometry, leg_to_robot, rot_x, rot_y, trans

PHASE_NAMES = ("mid, lifted", "forward, lifted", "forward, on ground", "mid, on ground",
               "rear, on ground", "rear, lifted")
ON_GROUND = frozenset({2, 3, 4})
STAND_PHASE = 3

# Table 1: stage -> (phase of legs 1, 3, 5; phase of legs 2, 4, 6)
TABLE_1 = ((0, 3), (1, 4), (2, 5), (3, 0))
ODD_LEGS = (1, 3, 5)
EVEN_LEGS = (2, 4, 6)


def tripod_of(leg: int) -> int:
    """0 for legs 1, 3, 5; 1 for legs 2, 4, 6 (the column of TABLE_1)."""
    return 0 if leg % 2 == 1 else 1


@dataclass(frozen=True)
class StepParams:
    """One step of §4.2 (Eq. (6)), in the seed's own sign convention."""

    offset_x_mm: float = 0.0
    offset_y_mm: float = 0.0
    alpha_z_rad: float = 0.0
    offset_up_mm: float = 30.0

    @property
    def is_still(self) -> bool:
        return self.offset_x_mm == 0.0 and self.offset_y_mm == 0.0 and self.alpha_z_rad == 0.0


@dataclass(frozen=True)
class BodyPose:
    """§4.3: the body's pose over the ground it stands on. roll turns it about its Y
    (forward) axis, pitch about its X (lateral) axis, offset_z raises it; signs by the
    right-hand rule (docs/geometry.md): roll > 0 lowers the +X side (legs 4-6), pitch > 0
    lifts the nose (+Y), offset_z > 0 lifts the body. The world's body_rpy_rad and the
    IMU's attitude use the same names and signs."""

    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    offset_z_mm: float = 0.0


STILL = StepParams()
LEVEL = BodyPose()


def t_prime(step: StepParams) -> np.ndarray:
    """Eq. (6), exactly as printed."""
    c, s = math.cos(step.alpha_z_rad), math.sin(step.alpha_z_rad)
    return np.array([[c, -s, 0.0, -step.offset_x_mm],
                     [s, c, 0.0, step.offset_y_mm],
                     [0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def t_double_prime(pose: BodyPose) -> np.ndarray:
    """Eq. (9): T'' = Trans(Z, offset_z)·Rot(X, pitch)·Rot(Y, roll), the body's pose in
    the level frame (the body's neutral place, its axes level)."""
    return trans(z=pose.offset_z_mm) @ rot_x(pose.pitch_rad) @ rot_y(pose.roll_rad)


def body_from_level(pose: BodyPose) -> np.ndarray:
    """T''⁻¹: what a point fixed in the level frame (a foot on the ground) is in O_R once
    the body has taken `pose`. Eq. (10) as printed applies T'' itself to the feet, which
    moves the *body* the other way (a raised pose lowered it, a positive pitch put the
    nose down); with the seed's own words for offset_z ("the body's height above the
    ground") and roll/pitch (turns of the body), the feet take the inverse."""
    r = (rot_x(pose.pitch_rad) @ rot_y(pose.roll_rad))[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ np.array([0.0, 0.0, pose.offset_z_mm])
    return out


def phase_positions(leg: LegGeometry, step: StepParams = STILL,
                    pose: BodyPose = LEVEL) -> np.ndarray:
    """The six foot positions p_i0..p_i5 of one leg, in O_i (mm), shape (6, 3).

    Eqs. (7)-(8), with Eqs. (9)-(12) for the body pose: the stance positions are
    planned in the level frame (p_i3 at neutral, p_i4 = T'·p_i3, the turn about the
    vertical) and carried into O_R by T''⁻¹ (body_from_level), so the stroke P_i is the
    level stroke turned by (Rot(X, pitch)·Rot(Y, roll))⁻¹ (Eq. (11) in the body's own
    frame). With a level pose this is Eq. (7) exactly.
    """
    o_i = leg.to_robot()
    o_i_inv = np.linalg.inv(o_i)
    p3_leg = np.append(np.asarray(leg.neutral_foot_mm, dtype=float), 1.0)
    p3_level = o_i @ p3_leg                                        # Eq. (7)'s p_i3^R
    to_body = o_i_inv @ body_from_level(pose)
    p3 = (to_body @ p3_level)[:3]                                  # Eq. (10)
    p4 = (to_body @ (t_prime(step) @ p3_level))[:3]                # Eqs. (7), (11), (12)
    big_p = p4 - p3                                               # Eq. (8)
    up = np.array([0.0, 0.0, step.offset_up_mm])
    p2 = p3 - big_p
    p1 = p2 + up
    p0 = p3 + up
    p5 = p4 + up
    return np.array([p0, p1, p2, p3, p4, p5])


@dataclass(frozen=True)
class GaitTiming:
    """Durations of the two kinds of transition, integer ns."""

    stroke_ns: int = 500_000_000    # a push (one tripod) while the other swings
    lift_ns: int = 400_000_000      # one tripod lowers, all stand, then the other lifts

    def __post_init__(self):
        if self.stroke_ns <= 0 or self.lift_ns <= 0:
            raise ValueError("gait durations must be > 0 ns")


@dataclass(frozen=True)
class LegMove:
    """One leg's move within a stage: to `target_mm` (O_i) over [t_start_ns, t_end_ns]."""

    leg: int
    phase: int
    target_mm: tuple[float, float, float]
    t_start_ns: int
    t_end_ns: int
    # the legs whose touchdown this move waits for (a lift waits for the lowering tripod
    # to stand: the master holds the plan until their foot switches close)
    after_touchdown: tuple[int, ...] = ()

    @property
    def on_ground(self) -> bool:
        return self.phase in ON_GROUND


@dataclass(frozen=True)
class Stage:
    """The state reached at the end of one transition, with the moves that reach it."""

    index: int                    # running count from 0 (the initial stand)
    table_stage: int | None       # 0..3 of Table 1, None for the stand at start and end
    t_start_ns: int
    t_end_ns: int
    moves: tuple[LegMove, ...]    # moves[i - 1] is leg i
    push: int | None              # the step (1-based) this stage's stance stroke completes
    body_mm_rad: tuple[float, float, float]   # body x, y (mm) and heading (rad) at the end
    row: int | None = None        # the wave gait's row that swings (wave_gait.py)

    def phase(self, leg: int) -> int:
        return self.moves[leg - 1].phase

    @property
    def feet_on_ground(self) -> int:
        return sum(1 for m in self.moves if m.on_ground)


def stance_motion(before_mm: np.ndarray, after_mm: np.ndarray) -> tuple[float, float, float]:
    """The planar rigid motion (dx, dy, dθ) of the body, in the body frame at the start,
    implied by stance feet that go from `before` to `after` in the body frame O_R while
    they stay still on the ground (a least-squares (Kabsch) fit in the XY plane)."""
    a = np.asarray(before_mm, dtype=float)[:, :2]
    b = np.asarray(after_mm, dtype=float)[:, :2]
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (b - cb).T @ (a - ca)
    theta = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = math.cos(theta), math.sin(theta)
    t = ca - np.array([[c, -s], [s, c]]) @ cb
    return float(t[0]), float(t[1]), theta


@dataclass
class PlannedBody:
    """The body's planned planar pose (start frame), composed push by push."""

    x_mm: float = 0.0
    y_mm: float = 0.0
    heading_rad: float = 0.0

    def compose(self, dx: float, dy: float, dtheta: float) -> None:
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        self.x_mm += c * dx - s * dy
        self.y_mm += s * dx + c * dy
        self.heading_rad += dtheta


@dataclass(frozen=True)
class Step:
    """One step of a walk: its parameters and the body pose held during it."""

    params: StepParams = STILL
    pose: BodyPose = LEVEL


@dataclass
class TripodGait:
    """Turns a list of steps into timed per-leg foot targets (a stream of Stages).

    Starts standing (every foot at its p_i3), walks the steps, and ends standing. The
    swinging tripod aims for the positions of the step it will push next, so step
    parameters may change from one step to the next. In a lift transition the lowering
    tripod moves in the first 40 % and the lifting one in the last 40 %, so three feet
    are on the ground throughout, and all six for a moment between.
    """

    legs: Sequence[LegGeometry]
    timing: GaitTiming = field(default_factory=GaitTiming)

    @property
    def step_share(self) -> float:
        """How much of the longest step the walk planner gives a step: all of it."""
        return 1.0

    def positions(self, step: Step) -> list[np.ndarray]:
        return [phase_positions(leg, step.params, step.pose) for leg in self.legs]

    def stages(self, steps: Sequence[Step], start_pose: BodyPose = LEVEL) -> Iterator[Stage]:
        n = len(steps)
        still = [Step(STILL, start_pose)]
        seq = list(steps)
        # step k (1-based) is pushed by the even tripod when k is odd, else by the odd one
        def step_k(k: int) -> Step:
            if 1 <= k <= n:
                return seq[k - 1]
            last_pose = seq[-1].pose if seq else start_pose
            return Step(StepParams(offset_up_mm=seq[-1].params.offset_up_mm if seq else
                                   STILL.offset_up_mm), last_pose if k > n else start_pose)

        cache: dict[int, list[np.ndarray]] = {}

        def pos(k: int) -> list[np.ndarray]:
            if k not in cache:
                cache[k] = self.positions(step_k(k))
            return cache[k]

        body = PlannedBody()
        t = 0
        index = 0
        # current foot position per leg (O_i)
        stand0 = self.positions(still[0])
        current = [stand0[i][STAND_PHASE].copy() for i in range(6)]
        phases = [STAND_PHASE] * 6
        yield Stage(index, None, 0, 0,
                    tuple(LegMove(i + 1, STAND_PHASE, tuple(current[i]), 0, 0) for i in range(6)),
                    None, (0.0, 0.0, 0.0))

        if n == 0:
            return
        # The schedule: (table stage, k for odd legs, k for even legs, pushing tripod, step k pushed)
        # cycle m: stage 1 even pushes k=2m+1; stage 3 odd pushes k=2m+2.
        plan: list[tuple[int, int, int, int | None, int | None]] = [(0, 2, 1, None, None)]
        m = 0
        while True:
            ke, ko = 2 * m + 1, 2 * m + 2
            plan.append((1, ko, ke, 1, ke))
            plan.append((2, ko, ke, None, None))
            plan.append((3, ko, ke + 2, 0, ko))
            if ko >= n:
                break
            plan.append((0, ko + 2, ke + 2, None, None))
            m += 1

        for table_stage, k_odd, k_even, pusher, pushed in plan:
            dur = self.timing.stroke_ns if table_stage in (1, 3) else self.timing.lift_ns
            phase_odd, phase_even = TABLE_1[table_stage]
            moves = []
            before, after = [], []
            for i, leg in enumerate(self.legs):
                tripod = tripod_of(leg.leg)
                ph = phase_odd if tripod == 0 else phase_even
                k = k_odd if tripod == 0 else k_even
                target = pos(k)[i][ph]
                t0, t1 = t, t + dur
                wait: tuple[int, ...] = ()
                if table_stage in (0, 2):
                    # the lowering tripod lands in the first 40 %, all six feet stand
                    # for the middle 20 %, the lifting tripod leaves in the last 40 %,
                    # once the lowering one stands
                    lowering = ph in ON_GROUND and phases[i] not in ON_GROUND
                    t0, t1 = (t, t + dur * 2 // 5) if lowering else (t + dur * 3 // 5, t + dur)
                    if ph not in ON_GROUND:         # a lift: after the other tripod's touchdown
                        wait = tuple(g.leg for g in self.legs if tripod_of(g.leg) != tripod)
                if pusher is not None and tripod == pusher:
                    before.append(leg_to_robot(leg, current[i]))
                    after.append(leg_to_robot(leg, target))
                moves.append(LegMove(leg.leg, ph, tuple(float(v) for v in target), t0, t1, wait))
                current[i] = target.copy()
                phases[i] = ph
            if pushed is not None and pushed <= n:
                body.compose(*stance_motion(np.array(before), np.array(after)))
            index += 1
            t += dur
            yield Stage(index, table_stage, t - dur, t, tuple(moves),
                        pushed if pushed is not None and pushed <= n else None,
                        (body.x_mm, body.y_mm, body.heading_rad))

        # back to standing: the lifted tripod lowers onto p_i3
        final = pos(n + 1)
        moves = []
        lower_ns = self.timing.lift_ns * 2 // 5
        for i, leg in enumerate(self.legs):
            target = final[i][STAND_PHASE]
            t1 = t + lower_ns if phases[i] not in ON_GROUND else t
            moves.append(LegMove(leg.leg, STAND_PHASE, tuple(float(v) for v in target), t, t1))
        index += 1
        t_end = t + lower_ns
        yield Stage(index, None, t, t_end, tuple(moves), None,
                    (body.x_mm, body.y_mm, body.heading_rad))
