"""The wave gait: the legs swing one row at a time while all the others stand, as data.

The tripod (gait.py) has exactly three feet down through every swing, so a foot that
slides off a step's edge, or lands without taking the load, leaves the body on a line
(docs/cluster.md, "What the runs show"). The wave gait keeps five feet down: over rough
ground it is what a hexapod without terrain perception walks with.

A gait here is its rows, as in Phoenix's gait tables: the legs that swing together, slot
by slot. Each leg swings in exactly one slot of the cycle and pushes in all the others,
so with S rows a stance lasts S - 1 pushes. Every push moves a stance foot by the step's
stroke P_i = p_i4 - p_i3 (Eqs. (6)-(8), the tripod's own), so a foot lands at
p_i3 - (S - 1)/2 · P_i and lifts at p_i3 + (S - 1)/2 · P_i: with the wave's six rows a
step is a fifth of the stance's length (walk.py scales the step to match).

A slot is two stages, the tripod's two kinds:
  transition  the row that swung lowers (the first 40 %), all stand (20 %), and the
              next row lifts (the last 40 %), once the lowered row stands
  swing       that row moves forward, lifted, to its landing point, while every other
              leg pushes by one step
A walk starts and ends standing on p_i3. Legs that would otherwise reach the end of their
stroke before their first swing are first put forward one row at a time (no push), and
legs that end a walk off p_i3 are put back the same way; in the last cycle a row lands
where its remaining pushes bring it to p_i3, so most need no putting back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np

from mrowa.firmware.gait import (BodyPose, GaitTiming, LEVEL, LegMove, PlannedBody, STAND_PHASE,
                                 STILL, Stage, Step, phase_positions, stance_motion)
from mrowa.firmware.kinematics import LegGeometry, leg_to_robot

# Phoenix's wave order: the right side back to front, then the left (legs 1-3 left,
# 4-6 right, front to back: docs/geometry.md)
WAVE_ROWS: tuple[tuple[int, ...], ...] = ((6,), (5,), (4,), (3,), (2,), (1,))

# The phases a wave leg goes through, named as the seed's six (gait.PHASE_NAMES)
LIFTED_REAR, LIFTED_FORWARD, LANDED, PUSHING = 5, 1, 2, 3


def check_rows(rows: Sequence[Sequence[int]]) -> tuple[tuple[int, ...], ...]:
    """Rows of a gait table: every leg 1..6 in exactly one row, at least two rows."""
    out = tuple(tuple(int(leg) for leg in row) for row in rows)
    if len(out) < 2 or any(not row for row in out):
        raise ValueError(f"a gait needs at least two non-empty rows, got {out}")
    legs = sorted(leg for row in out for leg in row)
    if legs != [1, 2, 3, 4, 5, 6]:
        raise ValueError(f"every leg 1..6 must swing in exactly one row, got {out}")
    return out


@dataclass(frozen=True)
class _Swing:
    """One slot: the legs that swing, where they land (O_i), and the push the others
    make meanwhile (None: they stand)."""

    row: int
    legs: tuple[int, ...]
    landing: dict
    push: Step | None
    push_k: int | None


@dataclass
class WaveGait:
    """Turns a list of steps into timed per-leg foot targets, one row swinging at a time.

    The same interface as gait.TripodGait: `stages(steps, start_pose)` yields the
    standing state, then the transition and swing stages, then the standing state again.
    """

    legs: Sequence[LegGeometry]
    timing: GaitTiming = field(default_factory=GaitTiming)
    rows: tuple[tuple[int, ...], ...] = WAVE_ROWS

    def __post_init__(self):
        self.rows = check_rows(self.rows)

    @property
    def stance_pushes(self) -> int:
        """How many pushes a stance lasts: a step's stroke is this share of the stance."""
        return len(self.rows) - 1

    @property
    def step_share(self) -> float:
        """How much of the longest step the walk planner gives a step: a stance's pushes
        then span the tripod's reach, p_i2..p_i4 (2/5 with six rows)."""
        return 2.0 / self.stance_pushes

    def _stroke(self, step: Step) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """p_i3 and the stroke P_i of every leg for one step (O_i, mm)."""
        pos = [phase_positions(leg, step.params, step.pose) for leg in self.legs]
        return [p[STAND_PHASE] for p in pos], [p[4] - p[STAND_PHASE] for p in pos]

    def _swings(self, steps: Sequence[Step], start_pose: BodyPose) -> list[_Swing]:
        n, s = len(steps), len(self.rows)
        half = self.stance_pushes / 2.0
        strokes = [self._stroke(st) for st in steps]
        swings: list[_Swing] = []
        # put forward: a leg of row r pushes min(r, n) times before its first swing (or
        # the end) and must not pass the end of its stroke doing so
        p3, big_p = strokes[0]
        for r, row in enumerate(self.rows):
            c0 = min(0.0, half - min(r, n))
            if c0 != 0.0:
                swings.append(_Swing(r, row, {leg: p3[leg - 1] + c0 * big_p[leg - 1] for leg in row},
                                     None, None))
        for k in range(n):
            r = k % s
            # the pushes this row makes after it lands: up to its next swing, or to the
            # walk's end; it lands where they take it to the end of its stroke, or to p_i3
            nxt = min(n, k + s)
            pushes = range(k + 1, nxt)
            landing = {}
            for leg in self.rows[r]:
                i = leg - 1
                if k + s < n:
                    q3, q = strokes[k + 1] if k + 1 < n else strokes[k]
                    landing[leg] = q3[i] - half * q[i]
                else:                 # the last swing: end on p_i3 if its pushes can
                    final = phase_positions(self.legs[i], STILL, steps[-1].pose)[STAND_PHASE]
                    back = sum((strokes[j][1][i] for j in pushes), np.zeros(3))
                    m = len(pushes)
                    if m <= half:
                        landing[leg] = final - back
                    else:
                        q3, q = strokes[k + 1]
                        landing[leg] = q3[i] - half * q[i]
            swings.append(_Swing(r, self.rows[r], landing, steps[k], k + 1))
        return swings

    def stages(self, steps: Sequence[Step], start_pose: BodyPose = LEVEL) -> Iterator[Stage]:
        stand = [phase_positions(leg, STILL, start_pose)[STAND_PHASE] for leg in self.legs]
        current = [p.copy() for p in stand]
        phases = [STAND_PHASE] * 6
        index, t = 0, 0
        yield Stage(index, None, 0, 0,
                    tuple(LegMove(i + 1, STAND_PHASE, tuple(current[i]), 0, 0) for i in range(6)),
                    None, (0.0, 0.0, 0.0))
        if not steps:
            return
        swings = self._swings(steps, start_pose)
        final = [phase_positions(leg, STILL, steps[-1].pose)[STAND_PHASE] for leg in self.legs]
        put_back = False
        body = PlannedBody()
        up = np.array([0.0, 0.0, steps[0].params.offset_up_mm])
        lowering: tuple[int, ...] = ()
        lift_ns, stroke_ns = self.timing.lift_ns, self.timing.stroke_ns
        k = 0
        while k < len(swings):
            sw = swings[k]
            k += 1
            # transition: the last row lowers, all stand, this row lifts
            moves = []
            for i in range(6):
                leg = i + 1
                if leg in lowering:
                    target, ph, t0, t1, wait = current[i] - up, LANDED, t, t + lift_ns * 2 // 5, ()
                elif leg in sw.legs:
                    target, ph = current[i] + up, LIFTED_REAR
                    t0, t1, wait = t + lift_ns * 3 // 5, t + lift_ns, lowering
                else:
                    target, ph, t0, t1, wait = current[i], phases[i], t, t, ()
                moves.append(LegMove(leg, ph, tuple(float(v) for v in target), t0, t1, wait))
                current[i], phases[i] = np.asarray(target, dtype=float), ph
            index += 1
            yield Stage(index, None, t, t + lift_ns, tuple(moves), None,
                        (body.x_mm, body.y_mm, body.heading_rad), row=sw.row)
            t += lift_ns
            # swing: this row goes forward, lifted; the others push (or stand)
            moves, before, after = [], [], []
            stroke = self._stroke(sw.push)[1] if sw.push is not None else None
            for i, leg_geom in enumerate(self.legs):
                leg = i + 1
                if leg in sw.legs:
                    target, ph = sw.landing[leg] + up, LIFTED_FORWARD
                elif stroke is not None:
                    target, ph = current[i] + stroke[i], PUSHING
                    before.append(leg_to_robot(leg_geom, current[i]))
                    after.append(leg_to_robot(leg_geom, target))
                else:
                    target, ph = current[i], phases[i]
                moving = leg in sw.legs or stroke is not None
                moves.append(LegMove(leg, ph, tuple(float(v) for v in target), t,
                                     t + stroke_ns if moving else t))
                current[i], phases[i] = np.asarray(target, dtype=float), ph
            if before:
                body.compose(*stance_motion(np.array(before), np.array(after)))
            index += 1
            yield Stage(index, None, t, t + stroke_ns, tuple(moves), sw.push_k,
                        (body.x_mm, body.y_mm, body.heading_rad), row=sw.row)
            t += stroke_ns
            lowering = sw.legs
            if k == len(swings) and not put_back:
                # put back, one row at a time, the legs the walk leaves off p_i3
                put_back = True
                landed = [current[i] - up if i + 1 in lowering else current[i] for i in range(6)]
                swings += [_Swing(r, row, {leg: final[leg - 1] for leg in row}, None, None)
                           for r, row in enumerate(self.rows)
                           if any(np.max(np.abs(landed[leg - 1] - final[leg - 1])) > 1e-9
                                  for leg in row)]
        # back to standing: the last row lowers
        lower_ns = lift_ns * 2 // 5
        moves = []
        for i in range(6):
            leg = i + 1
            if leg in lowering:
                moves.append(LegMove(leg, LANDED, tuple(float(v) for v in current[i] - up), t,
                                     t + lower_ns))
            else:
                moves.append(LegMove(leg, phases[i], tuple(float(v) for v in current[i]), t, t))
        index += 1
        yield Stage(index, None, t, t + lower_ns, tuple(moves), None,
                    (body.x_mm, body.y_mm, body.heading_rad))
