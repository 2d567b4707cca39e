"""The master's walk planner: timed commands (walk, turn, body pose, stop) turned into
tripod-gait stages (firmware/gait.py), and the foot target of every leg at any instant.

The seed's step parameters move the stance feet (Eq. (6)); the body moves by the inverse
(docs/gait.md). A walk command names the body's own motion, so here it is converted: a
body displacement (dx, dy) per step is offset_x = dx, offset_y = -dy; a body turn of θ
per step is α_z = -θ. The odd tripod's push turns by the chord atan2(sin α, 2 - cos α),
not α; a turn command solves for the α that makes the whole turn come out exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from mrowa.firmware import gait, wave_gait
from mrowa.firmware.kinematics import LegGeometry

WALK, TURN, POSE, STOP = "walk", "turn", "pose", "stop"
TRIPOD, WAVE = "tripod", "wave"
GAITS = (TRIPOD, WAVE)


@dataclass(frozen=True)
class Command:
    """One scenario or host command. It starts at `at_ns`, or when the one before ends."""

    at_ns: int
    kind: str                      # walk | turn | pose | stop
    distance_mm: float = 0.0       # walk: along `direction_deg` (0 = body +Y, 90 = body -X)
    direction_deg: float = 0.0
    angle_deg: float = 0.0         # turn: body yaw, counter-clockwise seen from above
    pose: gait.BodyPose = gait.LEVEL
    gait: str = TRIPOD             # walk, turn: the gait it is walked with (GAITS)


@dataclass(frozen=True)
class WalkLimits:
    max_step_mm: float = 30.0      # longest body displacement of one step
    max_turn_deg: float = 10.0     # largest body turn of one step
    offset_up_mm: float = 30.0     # foot lift in swing


def odd_push_turn(alpha: float) -> float:
    return math.atan2(math.sin(alpha), 2.0 - math.cos(alpha))


def turn_steps(angle_rad: float, max_turn_rad: float) -> tuple[int, float]:
    """(N, α) with N steps whose body turns add up to exactly `angle_rad`: ceil(N/2)
    even pushes of α and floor(N/2) odd ones of atan2(sin α, 2 - cos α)."""
    if angle_rad == 0.0:
        return 0, 0.0
    n = max(1, math.ceil(abs(angle_rad) / max_turn_rad - 1e-12))
    even, odd = (n + 1) // 2, n // 2
    lo, hi = 0.0, 2.0 * abs(angle_rad) / n + 1e-9
    for _ in range(100):          # bisection: the total is increasing in α on (0, π/2)
        mid = 0.5 * (lo + hi)
        if even * mid + odd * odd_push_turn(mid) < abs(angle_rad):
            lo = mid
        else:
            hi = mid
    return n, math.copysign(0.5 * (lo + hi), angle_rad)


def steps_for(cmd: Command, limits: WalkLimits, pose: gait.BodyPose,
              share: float = 1.0) -> list[gait.Step]:
    """The seed-parameter steps that carry out one walk or turn command. `share`: the
    step's part of a stance's stroke, 1 for the tripod (one push a stance), 2/5 for the
    wave (five pushes over the tripod's forward-to-rear reach, p_i2 to p_i4)."""
    up = limits.offset_up_mm
    if cmd.kind == WALK:
        d = abs(cmd.distance_mm)
        if d == 0.0:
            return []
        n = math.ceil(d / (limits.max_step_mm * share) - 1e-12)
        s = cmd.distance_mm / n
        phi = math.radians(cmd.direction_deg)
        dx, dy = -s * math.sin(phi), s * math.cos(phi)
        return [gait.Step(gait.StepParams(dx, -dy, 0.0, up), pose)] * n
    if cmd.kind == TURN:
        n, body_turn = turn_steps(math.radians(cmd.angle_deg),
                                  math.radians(limits.max_turn_deg) * share)
        return [gait.Step(gait.StepParams(0.0, 0.0, -body_turn, up), pose)] * n
    return []


def smoothstep(u: float) -> float:
    """Zero velocity at both ends: every phase move starts and stops softly."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * (3.0 - 2.0 * u)


@dataclass
class _Segment:
    """One leg's straight move from `a` to `b` over [t0, t1] (absolute ns)."""

    t0: int
    t1: int
    a: np.ndarray
    b: np.ndarray
    phase: int                 # the phase it moves to
    from_phase: int = gait.STAND_PHASE
    after_touchdown: tuple[int, ...] = ()   # legs that must stand before it starts (gait.LegMove)

    @property
    def lowering(self) -> bool:
        """A lifted foot going down to the ground: where touchdown is looked for."""
        return self.phase in gait.ON_GROUND and self.from_phase not in gait.ON_GROUND

    @property
    def standing(self) -> bool:
        """The foot is on the ground throughout (it does not land or lift here)."""
        return self.phase in gait.ON_GROUND and self.from_phase in gait.ON_GROUND

    @property
    def move_robot(self) -> tuple[float, float, float]:
        """b - a in O_R's axes for a leg of either side, as floats (the caller turns x,
        y over for legs 1-3: Eq. (1)'s Rot(Z, π))."""
        d = self.__dict__.get("_move")
        if d is None:
            d = self.__dict__["_move"] = tuple(float(v) for v in self.b - self.a)
        return d


class WalkPlanner:
    """Commands in, per-leg foot targets (O_i, mm) out, in virtual time."""

    def __init__(self, legs: Sequence[LegGeometry], timing: gait.GaitTiming,
                 commands: Sequence[Command], limits: WalkLimits = WalkLimits()):
        self.legs = list(legs)
        self.timing = timing
        self.gaits = {TRIPOD: gait.TripodGait(self.legs, timing),
                      WAVE: wave_gait.WaveGait(self.legs, timing)}
        self.limits = limits
        self.pending = sorted(commands, key=lambda c: c.at_ns)  # stable: ties keep order
        self.pose = gait.LEVEL
        self.segments: list[list[_Segment]] = [[] for _ in self.legs]
        stand = [np.asarray(leg.neutral_foot_mm, dtype=float) for leg in self.legs]
        for i in range(6):
            self.segments[i].append(_Segment(0, 0, stand[i], stand[i], gait.STAND_PHASE))
        self.busy_until_ns = 0               # the end of the planned motion
        self.active: Command | None = None
        self.commanded_mm_rad = (0.0, 0.0, 0.0)   # body motion the gait model expects
        self.halted = False
        self.log: list[tuple[int, str]] = []

    # -- planning -----------------------------------------------------------------
    @property
    def idle(self) -> bool:
        return not self.pending and self.active is None

    def update(self, t_ns: int) -> None:
        """Start the next command once it is due and the previous motion has ended."""
        if self.halted:
            return
        if self.active is not None and t_ns >= self.busy_until_ns:
            self.active = None
        while self.active is None and self.pending and self.pending[0].at_ns <= t_ns:
            cmd = self.pending.pop(0)
            self._start(cmd, max(t_ns, self.busy_until_ns))

    def _current_feet(self) -> list[np.ndarray]:
        return [segs[-1].b for segs in self.segments]

    def _append_stages(self, stages: list[gait.Stage], t0: int) -> None:
        for st in stages[1:]:       # stages[0] is the standing state the walk starts from
            for i, mv in enumerate(st.moves):
                a = self.segments[i][-1].b
                b = np.asarray(mv.target_mm, dtype=float)
                self.segments[i].append(_Segment(t0 + mv.t_start_ns, t0 + mv.t_end_ns, a, b, mv.phase,
                                                 self.segments[i][-1].phase, mv.after_touchdown))
        self.busy_until_ns = t0 + stages[-1].t_end_ns

    def _start(self, cmd: Command, t0: int) -> None:
        self.log.append((t0, cmd.kind))
        if cmd.kind == STOP:
            return                  # commands run to their end; a stop just stands
        if cmd.kind == POSE:
            self.pose = cmd.pose
            feet = [gait.phase_positions(leg, gait.STILL, self.pose)[gait.STAND_PHASE]
                    for leg in self.legs]
            dur = 2 * self.timing.lift_ns
            for i in range(6):
                self.segments[i].append(_Segment(t0, t0 + dur, self.segments[i][-1].b, feet[i],
                                                 gait.STAND_PHASE, self.segments[i][-1].phase))
            self.busy_until_ns = t0 + dur
            self.active = cmd
            return
        walker = self.gaits[cmd.gait]
        steps = steps_for(cmd, self.limits, self.pose, walker.step_share)
        if not steps:
            return
        stages = list(walker.stages(steps, start_pose=self.pose))
        self._append_stages(stages, t0)
        x, y, th = self.commanded_mm_rad
        dx, dy, dth = stages[-1].body_mm_rad
        c, s = math.cos(th), math.sin(th)
        self.commanded_mm_rad = (x + c * dx - s * dy, y + s * dx + c * dy, th + dth)
        self.active = cmd

    def halt(self, t_ns: int) -> None:
        """Stop walking: every foot holds where its target is now; nothing more starts."""
        feet = [self.target(i + 1, t_ns)[0] for i in range(6)]
        for i in range(6):
            segs = self.segments[i]
            while len(segs) > 1 and segs[-1].t0 >= t_ns:
                segs.pop()               # the planned future is cancelled
            ph = self.segments[i][-1].phase
            self.segments[i].append(_Segment(t_ns, t_ns, feet[i], feet[i], ph, ph))
        self.busy_until_ns = t_ns
        self.pending.clear()
        self.active = None
        self.halted = True
        self.log.append((t_ns, "halt"))

    def delay(self, from_ns: int, by_ns: int) -> None:
        """Hold the plan: every segment that starts at or after `from_ns` starts `by_ns`
        later, and so does everything after it (a lift waiting for a touchdown). The
        segments are moved in place, so whoever holds one (the footholds) keeps it."""
        for segs in self.segments:
            for s in segs:
                if s.t0 >= from_ns:
                    s.t0 += by_ns
                    s.t1 += by_ns
        if self.busy_until_ns >= from_ns:
            self.busy_until_ns += by_ns

    # -- targets ------------------------------------------------------------------
    def segment(self, leg: int, t_ns: int) -> _Segment:
        """The segment of `leg`'s path that holds `t_ns`."""
        segs = self.segments[leg - 1]
        return segs[self._index(segs, t_ns)]

    @staticmethod
    def _index(segs: list[_Segment], t_ns: int) -> int:
        """Where t_ns falls in a leg's path. It is pruned behind the present and planned
        far ahead, and the master asks about the present: the scan from the front stops
        within a few segments."""
        k = 0
        for j in range(1, len(segs)):
            if segs[j].t0 > t_ns:
                break
            k = j
        return k

    def progress(self, seg: _Segment, t_ns: int) -> float:
        if t_ns >= seg.t1:
            return 1.0
        return smoothstep((t_ns - seg.t0) / (seg.t1 - seg.t0))

    def target(self, leg: int, t_ns: int) -> tuple[np.ndarray, int]:
        """The foot target of `leg` at `t_ns` (O_i, mm) and its phase."""
        seg = self.segment(leg, t_ns)
        if t_ns >= seg.t1:
            return seg.b, seg.phase
        return seg.a + (seg.b - seg.a) * self.progress(seg, t_ns), seg.phase

    def stance_acceleration_mm_s2(self, t_ns: int, h_ns: int,
                                  one_foot: bool = False) -> tuple[float, float, float] | None:
        """The planned acceleration (O_R, mm/s²) of the feet standing over [t - h, t + h],
        by the second difference (p(t+h) - 2 p(t) + p(t-h)) / h²: a triangular average of
        the acceleration over ±h. The stance feet stand still on the ground, so the body
        accelerates the other way. None if no foot stands throughout. `one_foot`: the
        first standing foot's alone (walking straight, every standing foot's stroke is
        the same; turning they differ). (Floats: the master does this every gait tick.)"""
        ax = ay = az = 0.0
        n = 0
        t_lo, t_hi = t_ns - h_ns, t_ns + h_ns
        progress = self.progress
        for i, leg in enumerate(self.legs):
            segs = self.segments[i]
            k = self._index(segs, t_ns)
            s_mid = segs[k]
            s_lo = s_mid if s_mid.t0 <= t_lo else segs[self._index(segs, t_lo)]
            s_hi = s_mid if k + 1 == len(segs) or segs[k + 1].t0 > t_hi else \
                segs[self._index(segs, t_hi)]
            if not (s_lo.standing and s_mid.standing and s_hi.standing):
                # a foot that lifts, lowers or has just landed in the window is no
                # measure of the body's stroke (a landed foot holds while others push)
                continue
            if s_lo is s_mid and s_mid is s_hi:    # one straight move: its profile alone
                if t_hi <= s_mid.t1:
                    # the smoothstep is a cubic in t: its second difference over ±h is its
                    # second derivative times h², 6 - 12u over the move's time squared
                    dur = s_mid.t1 - s_mid.t0
                    d2 = (6.0 - 12.0 * (t_ns - s_mid.t0) / dur) * (h_ns / dur) ** 2
                else:                              # it ends inside the window: held after
                    d2 = progress(s_hi, t_hi) - 2.0 * progress(s_mid, t_ns) + progress(s_lo, t_lo)
                mx, my, mz = s_mid.move_robot
                dx, dy, dz = mx * d2, my * d2, mz * d2
            else:                                  # across a move's end: the targets
                p = [sg.a + (sg.b - sg.a) * progress(sg, tt)
                     for sg, tt in ((s_lo, t_lo), (s_mid, t_ns), (s_hi, t_hi))]
                dx, dy, dz = (float(v) for v in p[0] - 2.0 * p[1] + p[2])
            if leg.rot_z_pi:                       # O_i -> O_R turns x, y over (Eq. (1))
                dx, dy = -dx, -dy
            ax += dx
            ay += dy
            az += dz
            n += 1
            if one_foot:
                break
        if not n:
            return None
        k = 1.0 / n / (h_ns * 1e-9) ** 2
        return ax * k, ay * k, az * k

    def prune(self, t_ns: int) -> None:
        """Forget segments that ended before t_ns (keeps lookups short on long runs)."""
        for segs in self.segments:
            while len(segs) > 1 and segs[1].t0 <= t_ns:
                segs.pop(0)
