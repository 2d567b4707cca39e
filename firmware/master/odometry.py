"""The master's own pose estimate: leg odometry from the feet on the ground, with the
IMU's attitude when the master has it.

A foot in stance stays put on the ground (the world's truth: a stance foot's centre moves
< 0.3 mm), so every foot that touches down is *anchored* at its position in the odometry
frame, computed from the current body pose and the FK of its measured joint angles. Each
gait tick the body pose is re-fitted to the anchored feet still down. With the IMU's
attitude (firmware/master/attitude.py) roll, pitch and yaw are the IMU's and the feet fix
the translation (the fit without the IMU's heading: yaw too, from two or more). Without it: a rigid
3-D fit (Kabsch) with three or more, yaw and translation with two (roll and pitch held),
the translation alone with one, nothing with none. An anchored foot whose residual
exceeds `slip_mm` has slipped (a foot on a step's edge) and is re-anchored where it is now.

The odometry frame is the robot's start: origin below the body at the start on the
ground the feet stand on (the start is assumed level), +Y the body's forward. Only the
legs' statuses go in (FOOT_CONTACT and the measured q), as the real MC332 would have.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Collection, Mapping, Sequence

import numpy as np

from mrowa.firmware.kinematics import LegGeometry, fk, leg_to_robot


def fit_rigid(p: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimising sum |R p_i + t - a_i|^2 (Kabsch, no reflection)."""
    cp, ca = p.mean(axis=0), a.mean(axis=0)
    u, _s, vt = np.linalg.svd((p - cp).T @ (a - ca))
    d = 1.0 if np.linalg.det(vt.T @ u.T) >= 0 else -1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, ca - r @ cp


def rot_zxy(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R = Rz(yaw)·Rx(pitch)·Ry(roll), the world's convention (docs/world.md)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    ry = np.array([[cr, 0.0, sr], [0.0, 1.0, 0.0], [-sr, 0.0, cr]])
    return rz @ rx @ ry


def rpy_of(r: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of R = Rz(yaw)·Rx(pitch)·Ry(roll)."""
    pitch = math.asin(max(-1.0, min(1.0, r[2, 1])))
    return math.atan2(-r[2, 0], r[2, 2]), pitch, math.atan2(-r[0, 1], r[1, 1])


@dataclass(frozen=True)
class Touchdown:
    t_ns: int
    leg: int
    foot_mm: tuple[float, float, float]     # foot sphere centre, odometry frame
    pose_ok: bool = True                    # placed while the pose was trusted


@dataclass
class LegOdometry:
    legs: Sequence[LegGeometry]
    foot_radius_mm: float = 9.0
    slip_mm: float = 3.0
    settle_ticks: int = 5           # a new foot is anchored this many ticks after it is down
    r: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_unwrapped: float = 0.0
    started: bool = False
    anchors: dict[int, np.ndarray] = field(default_factory=dict)
    # feet anchored while no loaded, settled foot fixed the pose (with the IMU's tilt):
    # leg -> touchdown time; confirmed (re-anchored) or promoted later, reported then
    provisional: dict[int, int] = field(default_factory=dict)
    floated: set[int] = field(default_factory=set)   # anchored feet whose switch has opened
    settling: dict = field(default_factory=dict)     # leg -> (first down, where it stood)
    touchdowns: int = 0
    quality: int = 0                 # feet the last fit used: 3+ is a full fit
    # Fewer than three feet fix the pose only in part: a body that rolls about the line
    # through two feet is not seen. Walking has such gaps of <= 2 ticks (a tripod landing
    # as the other lifts); a longer one (a stumble) leaves roll and pitch unknown.
    max_blind_ticks: int = 3
    blind_ticks: int = 0
    pose_ok: bool = True
    # Trusted only on the level floor the walk starts on: over a step or a slope stance
    # feet creep downhill (2-8 mm a stance on the default ramp) and the pitch drifts with
    # nothing absolute to correct it (no IMU): fed the world's true joint angles and
    # contacts the fit still drifts 9° by the ramp's top. A touchdown more than this off
    # the start's floor (terrain, or the pose's own drift) is the last one trusted.
    level_tol_mm: float = 5.0

    def foot_in_body(self, leg: int, q_rad) -> np.ndarray:
        g = self.legs[leg - 1]
        return leg_to_robot(g, fk(g, q_rad))

    def pose(self) -> tuple[float, float, float, float, float, float]:
        """x, y, z (mm), roll, pitch, yaw (rad; yaw unwrapped) of the body."""
        roll, pitch, _ = rpy_of(self.r)
        return (float(self.t[0]), float(self.t[1]), float(self.t[2]), roll, pitch,
                self.yaw_unwrapped)

    def update(self, t_ns: int, feet: Mapping[int, tuple[bool, np.ndarray]],
               stance: Collection[int] = (),
               tilt: tuple[float, float] | None = None,
               heading: float | None = None) -> list[Touchdown]:
        """One gait tick: leg -> (foot contact, foot in O_R mm). Returns new touchdowns.

        `stance`: the legs the gait holds on the ground. An anchored foot of one of them
        stays anchored while its switch opens: with five or six feet down, a foot that
        carries next to nothing opens its switch for a tick or two without moving, and
        re-anchoring it at a pose fitted from fewer feet ratchets that pose's error into
        the map (docs/host-link.md). `tilt`: the IMU's (roll, pitch), rad, when known;
        `heading`: its yaw (rad, unwrapped, 0 the start's heading), when known with it."""
        down = {leg: p for leg, (c, p) in feet.items()
                if c or (leg in stance and leg in self.anchors)}
        if not self.started:
            if len(down) < 3:
                return []
            # start on the feet's ground at height 0 (level, or as the IMU has it)
            if tilt is not None:
                self.r = rot_zxy(0.0, tilt[1], tilt[0])
            self.t = np.array([0.0, 0.0, self.foot_radius_mm - np.mean(
                [(self.r @ p)[2] for p in down.values()])])
            self.started = True
        out = []
        for leg in [k for k in self.anchors if k not in down]:
            if leg in self.provisional:      # it lifts unconfirmed: report it as it stood
                out.append(self._touchdown(self.provisional.pop(leg), leg))
            del self.anchors[leg]            # lifted
            self.floated.discard(leg)
        held = self._consistent(sorted(k for k in down if k in self.anchors), down)
        self.quality = len(held)
        # trust needs three feet pressing their switches: the feet held through an open
        # switch steady the fit but do not vouch for it (a foot that carries nothing may
        # be sliding: on the ramp stance feet creep 2-8 mm downhill)
        pressed = sum(1 for k in held if feet[k][0])
        self.blind_ticks = self.blind_ticks + 1 if pressed < 3 else 0
        if tilt is None and self.blind_ticks > self.max_blind_ticks:
            self.pose_ok = False             # latched: nothing absolute brings it back
        firm = []
        if tilt is not None:
            # The settled feet pressing their switches fix the pose. An anchored foot held
            # through an open switch sits out (it may be floating: a landing tripod lifts
            # the body and the old tripod with it by up to ~0.6 mm). A tripod that lands
            # while the old one floats is anchored provisionally; once an old foot presses
            # again the new ones are re-anchored from it, or, if none does before the old
            # tripod lifts, they stand as they are (docs/host-link.md H6.1).
            pressed_held = [k for k in held if feet[k][0]]
            # A foot that floated (its switch opened: a landing elsewhere jolts the body
            # up, and the lightest feet with it) and presses again has landed anew, maybe
            # a little off its anchor (on the ramp ~2 mm downhill, 0.35 mm lower): it
            # sits out, is anchored again once it settles, and is a new touchdown.
            relanded = [k for k in pressed_held if k in self.floated]
            self.floated.update(k for k in held if not feet[k][0])
            firm = [k for k in pressed_held if k not in self.provisional and k not in relanded]
            self._fit_tilted(firm or pressed_held or held, down, tilt, heading)
            if firm:
                for leg in relanded:
                    del self.anchors[leg]
            self.floated.difference_update(relanded)
            settle_now = bool(firm) or not any(k not in self.provisional for k in self.anchors)
            for leg in [k for k in pressed_held if k in self.provisional] if settle_now else ():
                if firm:
                    self.anchors[leg] = self.r @ down[leg] + self.t
                out.append(self._touchdown(self.provisional.pop(leg), leg))
        else:
            self._fit(held, down)
        for leg in held:                     # a slipped foot is anchored anew
            if leg in self.anchors and np.linalg.norm(self.r @ down[leg] + self.t - self.anchors[leg]) > self.slip_mm:
                self.anchors[leg] = self.r @ down[leg] + self.t
        for leg in [k for k in self.settling if k not in down or not feet[k][0]]:
            del self.settling[leg]          # it left the ground before it settled
        for leg in sorted(down):
            if leg in self.anchors:
                continue
            if tilt is not None and self.settle_ticks and firm:
                # a foot just down is still settling, and the IMU's tilt lags the landing's
                # jolt: it is anchored `settle_ticks` later, at the mean of where the pose
                # put it meanwhile (docs/host-link.md H6.1)
                t_first, acc = self.settling.setdefault(leg, (t_ns, []))
                acc.append(self.r @ down[leg] + self.t)
                if len(acc) < self.settle_ticks:
                    continue
                del self.settling[leg]
                self.anchors[leg] = np.mean(acc, axis=0)
                self.touchdowns += 1
                out.append(self._touchdown(t_first, leg))
                continue
            self.anchors[leg] = self.r @ down[leg] + self.t
            self.touchdowns += 1
            if tilt is not None and not firm:
                self.provisional[leg] = t_ns
                continue
            out.append(self._touchdown(t_ns, leg))
            a = self.anchors[leg]
            if tilt is None and abs(a[2] - self.foot_radius_mm) > self.level_tol_mm:
                self.pose_ok = False     # latched, as for a stumble
        return out

    def _touchdown(self, t_ns: int, leg: int) -> Touchdown:
        a = self.anchors[leg]
        return Touchdown(t_ns, leg, (float(a[0]), float(a[1]), float(a[2])), self.pose_ok)

    def _consistent(self, held: list[int], down: Mapping[int, np.ndarray]) -> list[int]:
        """Drop, and re-anchor later, the feet that moved on the ground: a rigid body keeps
        the distances between its feet, so a foot whose distances to most of the others
        changed by more than `slip_mm` since it was anchored has slipped."""
        while len(held) >= 3:
            bad = {}
            for i, a in enumerate(held):
                for b in held[i + 1:]:
                    d_now = np.linalg.norm(down[a] - down[b])
                    d_then = np.linalg.norm(self.anchors[a] - self.anchors[b])
                    if abs(d_now - d_then) > self.slip_mm:
                        bad[a] = bad.get(a, 0) + 1
                        bad[b] = bad.get(b, 0) + 1
            if not bad:
                return held
            worst = max(sorted(bad), key=lambda k: bad[k])
            if bad[worst] < 2:
                return held
            del self.anchors[worst]              # re-anchored after the fit
            held = [k for k in held if k != worst]
        return held

    def _fit_tilted(self, held: list[int], down: Mapping[int, np.ndarray],
                    tilt: tuple[float, float], heading: float | None = None) -> None:
        """Roll and pitch from the IMU; with its heading, the translation alone fitted to
        the held feet; without, yaw and the translation (a planar Kabsch fit of the tilted
        feet's ground plan on their anchors)."""
        _yaw_before = rpy_of(self.r)[2]
        tilt_r = rot_zxy(0.0, tilt[1], tilt[0])
        if heading is not None:
            # the gyro sees the body turn on feet that slip as it turns; the feet do not
            # (turning 18°, the feet's yaw fell 2.2° short, the IMU's within 0.7°)
            self.r = rot_zxy(heading, 0.0, 0.0) @ tilt_r
            if held:
                self.t = (np.array([self.anchors[k] for k in held])
                          - np.array([down[k] for k in held]) @ self.r.T).mean(axis=0)
            self.yaw_unwrapped = heading
            return
        if not held:
            self.r = rot_zxy(_yaw_before, tilt[1], tilt[0])
            return
        p = np.array([down[k] for k in held]) @ tilt_r.T
        a = np.array([self.anchors[k] for k in held])
        if len(held) >= 2:
            cp, ca = p[:, :2].mean(axis=0), a[:, :2].mean(axis=0)
            h = (p[:, :2] - cp).T @ (a[:, :2] - ca)
            yaw = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
        else:
            yaw = _yaw_before
        self.r = rot_zxy(yaw, 0.0, 0.0) @ tilt_r
        self.t = (a - np.array([down[k] for k in held]) @ self.r.T).mean(axis=0)
        d = yaw - _yaw_before
        self.yaw_unwrapped += (d + math.pi) % (2 * math.pi) - math.pi

    def _fit(self, held: list[int], down: Mapping[int, np.ndarray]) -> None:
        if not held:
            return
        p = np.array([down[k] for k in held])
        a = np.array([self.anchors[k] for k in held])
        _yaw_before = rpy_of(self.r)[2]
        if len(held) >= 3:
            r, t = fit_rigid(p, a)
            if len(held) > 3:                # drop the worst foot if it stands out (a slip)
                res = np.linalg.norm(p @ r.T + t - a, axis=1)
                if res.max() > self.slip_mm:
                    keep = [i for i in range(len(held)) if i != int(res.argmax())]
                    r, t = fit_rigid(p[keep], a[keep])
            self.r, self.t = r, t
        elif len(held) == 2:                 # yaw and translation; roll, pitch held
            roll, pitch, _ = rpy_of(self.r)
            tilt = rot_zxy(0.0, pitch, roll)
            pt = p @ tilt.T
            dp, da = pt[1] - pt[0], a[1] - a[0]
            yaw = math.atan2(da[1], da[0]) - math.atan2(dp[1], dp[0])
            rz = rot_zxy(yaw, 0.0, 0.0)
            self.r = rz @ tilt
            self.t = (a - p @ self.r.T).mean(axis=0)
        else:                                # translation only
            self.t = a[0] - self.r @ p[0]
        d = rpy_of(self.r)[2] - _yaw_before
        self.yaw_unwrapped += (d + math.pi) % (2 * math.pi) - math.pi
