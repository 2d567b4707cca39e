"""Footholds: the gait's plan assumes flat ground at the neutral foot height; the
terrain is not flat. Each leg lowers until its foot switch closes and stands where it
touched; the body rises and falls with the mean of the footholds. This is the seed's
foot switch at work (and where the host's height map comes from).

All heights are z in the leg frames O_i, mm, relative to the plan: a leg's `offset` is
how much higher (+) or lower (−) its last foothold was than the plan expected, the
`body_lift` how much the body has been raised to follow them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from mrowa.firmware import kinematics
from mrowa.firmware.protocol import commands as C


@dataclass
class Footholds:
    legs: list                                   # LegGeometry per leg, legs[i - 1] is leg i
    search_mm: float = 0.0                       # how far below the plan a foot looks for ground
                                                 # (0: the default course only steps up)
    body_rate_mm: float = 0.1                    # body lift change per gait tick, at most
                                                 # (5 mm/s; the ramp needs ~2.3: docs/imu.md)
    deadband_mm: float = 0.0                     # a foothold this close to the last is the same
    reach_mm_per_s: float = 50.0                 # a foot still not down when its lowering ends
    reach_max_mm: float = 12.0                   # reaches on, this fast and this far
    predict_margin_mm: float = 2.0               # a lowering expects its ground this far below
    predict_fit_mm: float = 2.0                  # the plane the standing feet fit, this well
    predict_max_mm: float = 15.0                 # and raises the expectation this much at most
    follow_ground_ticks: int = 0                 # > 0: the footholds drift to their mean with
                                                 # this time constant, the body parallel to the
                                                 # ground (a walker without levelling)
    offset_mm: np.ndarray = field(default_factory=lambda: np.zeros(6))
    body_lift_mm: float = 0.0
    _searching: list = field(default_factory=lambda: [False] * 6)
    _left_ground: list = field(default_factory=lambda: [False] * 6)
    _lowering: list = field(default_factory=lambda: [None] * 6)   # the segment being lowered on
    _contact: list = field(default_factory=lambda: [False] * 6)   # the switch, as last reported
    _switch_seen: list = field(default_factory=lambda: [False] * 6)   # it has ever closed
    _reach: np.ndarray = field(default_factory=lambda: np.zeros(6))   # how far it reached on
    _q_cdeg: list = field(default_factory=lambda: [None] * 6)    # the joints, as last reported
    touchdowns: list = field(default_factory=list)               # (leg, z in O_i) as they happen
    # a measured foot (O_i) in the plan's frame: with levelling, turned level by the IMU
    to_plan: Callable = field(default=lambda leg, p: p)
    # told of each touchdown as it is booked: (leg, the foot as measured (O_i, mm), its
    # height in the plan's frame) — tools/touchdown_roundtrip.py's view; nothing in the
    # walk listens
    on_touchdown: Callable | None = None

    def on_status(self, leg: int, status: C.Status) -> None:
        """A leg's status (its pipelined answer): the foot switch and the joint angles
        measured when it was prepared."""
        i = leg - 1
        contact = bool(status.flags & C.Flag.FOOT_CONTACT)
        self._contact[i] = contact
        self._switch_seen[i] |= contact
        self._q_cdeg[i] = status.q_cdeg
        if not contact:
            self._left_ground[i] = True
            return
        seg = self._lowering[i]
        if seg is None or not self._searching[i] or not self._left_ground[i]:
            return
        q = [v / 100.0 for v in status.q_cdeg]
        p_body = kinematics.fk(self.legs[i], np.radians(q))
        z = float(self.to_plan(self.legs[i], p_body)[2])
        offset = z - seg.b[2] + self.body_lift_mm
        # the leg stops a landing foot at its switch (P5.3.2), so the touchdown is where
        # it stands: a foot held to an older, higher foothold would stand off the ground
        # (a 4 mm dead band here left stance feet hovering, docs/notes.md)
        if abs(offset - self.offset_mm[i]) > self.deadband_mm:
            self.offset_mm[i] = offset
        self._searching[i] = False
        self._left_ground[i] = False
        self.touchdowns.append((leg, z))
        if self.on_touchdown is not None:
            self.on_touchdown(leg, p_body, z)

    def stands(self, leg: int) -> bool:
        """The leg's foot is down: its switch closed, and not still looking for the
        ground of a lowering. A leg whose switch has never closed (on a test stand, a
        bench without feet) is not waited for."""
        i = leg - 1
        return not self._switch_seen[i] or (self._contact[i] and not self._searching[i])

    def adjust(self, leg: int, p_plan: np.ndarray, seg, u: float, t_ns: int | None = None,
               check: bool = True) -> np.ndarray:
        """The target to send instead of the plan's `p_plan` (seg: the plan's segment
        at t_ns, u its progress 0..1), pulled back where the leg cannot reach it (unless
        `check` is off: the caller moves it further and checks it then)."""
        i = leg - 1
        if seg.lowering:
            if self._lowering[i] is not seg:         # a new lowering: look for the ground
                self._lowering[i] = seg
                self._searching[i] = True
                self._reach[i] = 0.0
                self._expect_ground(i, seg.b)
        elif self._lowering[i] is not None and seg.phase in (2, 3, 4):
            if self._searching[i]:                   # came down without touching: stand low
                self.offset_mm[i] -= self.search_mm + self._reach[i]
                self._searching[i] = False
            self._lowering[i] = None
            self._reach[i] = 0.0
        z = p_plan[2] + self.offset_mm[i] - self.body_lift_mm
        if seg.lowering and self._searching[i]:
            if t_ns is not None and t_ns > seg.t1:
                # the lowering is over and the foot has not found the ground: it keeps
                # reaching down (the lift of the other tripod waits for it: central.py)
                self._reach[i] = min(self.reach_max_mm, (t_ns - seg.t1) * 1e-9 * self.reach_mm_per_s)
            z -= self.search_mm * u + self._reach[i]
        target = np.array([p_plan[0], p_plan[1], z])
        return self.reachable(leg, target, p_plan) if check else target

    def _expect_ground(self, i: int, p_end) -> None:
        """On a slope the last foothold is the wrong guess: a foot a step further up a
        10° ramp meets its ground ~10 mm early, still lowering fast, and the jolt tips
        the body (docs/imu.md). Where the standing feet lie on one plane (a ramp, not a
        step's edge), the lowering expects its ground on that plane, a little below."""
        pts = []
        for j in range(6):
            if (j == i or not self._contact[j] or self._searching[j]
                    or self._lowering[j] is not None or self._q_cdeg[j] is None):
                continue
            leg = self.legs[j]
            p = self.to_plan(leg, kinematics.fk(leg, np.radians([v / 100.0 for v in self._q_cdeg[j]])))
            pts.append((*kinematics.leg_to_robot(leg, p)[:2], self.offset_mm[j]))
        if len(pts) < 4:                             # three fit any plane: no evidence
            return
        a = np.array([(1.0, x, y) for x, y, _ in pts])
        h = np.array([o for _, _, o in pts])
        coef, *_ = np.linalg.lstsq(a, h, rcond=None)
        if np.max(np.abs(a @ coef - h)) > self.predict_fit_mm:
            return
        x, y = kinematics.leg_to_robot(self.legs[i], p_end)[:2]
        want = float(coef[0] + coef[1] * x + coef[2] * y) - self.predict_margin_mm
        now = self.offset_mm[i]
        if want > now:
            self.offset_mm[i] = min(want, now + self.predict_max_mm)

    def reachable(self, leg: int, target: np.ndarray, p_plan: np.ndarray) -> np.ndarray:
        """Never send what the leg cannot take: pull the target back toward `p_plan`
        (which the leg can reach) until IK accepts it as the frame carries it, and
        return it so (0.1 mm:
        a target found within a hair of the reach's edge can round to beyond it, and
        a foot held at its edge then has every target rejected)."""
        geom = self.legs[leg - 1]

        def takes(p) -> bool:
            try:
                kinematics.ik(geom, C.foot_mm_as_sent(p))
                return True
            except kinematics.KinematicsError:
                return False
        if takes(target):
            return np.array(C.foot_mm_as_sent(target))
        lo, hi = 0.0, 1.0                            # fraction of the adjustment kept
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            if takes(p_plan + (target - p_plan) * mid):
                lo = mid
            else:
                hi = mid
        return np.array(C.foot_mm_as_sent(p_plan + (target - p_plan) * lo))

    def tick(self) -> None:
        """Once per gait tick: the body follows the mean foothold, slowly."""
        want = float(np.mean(self.offset_mm))
        if self.follow_ground_ticks:
            self.offset_mm += (want - self.offset_mm) / self.follow_ground_ticks
        step = max(-self.body_rate_mm, min(self.body_rate_mm, want - self.body_lift_mm))
        self.body_lift_mm += step
