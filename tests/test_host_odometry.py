"""The master's leg odometry (firmware/master/odometry.py) on synthetic stances: feet
fixed in the world, the body moved; the estimate must follow exactly."""

import math

import numpy as np
import pytest

from mrowa.firmware.kinematics import leg_to_robot
from mrowa.firmware.master.odometry import LegOdometry, rot_zxy, rpy_of
from mrowa.geometry import default

LEGS = default().legs
NEUTRAL = {g.leg: leg_to_robot(g, g.neutral_foot_mm) for g in LEGS}


def in_body(world_feet, r, t):
    return {leg: r.T @ (p - t) for leg, p in world_feet.items()}


def test_follows_a_rigid_move_and_places_new_touchdowns():
    odo = LegOdometry(LEGS, foot_radius_mm=9.0)
    tds = odo.update(0, {leg: (True, p) for leg, p in NEUTRAL.items()})
    assert len(tds) == 6 and all(abs(td.foot_mm[2] - 9.0) < 1e-9 for td in tds)
    r0, t0 = odo.r.copy(), odo.t.copy()
    world = {leg: r0 @ p + t0 for leg, p in NEUTRAL.items()}
    # legs 1, 3, 5 stay down; the body moves 25 mm, turns 4 deg, pitches 2 deg
    r1 = rot_zxy(math.radians(4), math.radians(2), 0.0)
    t1 = t0 + np.array([3.0, 25.0, 1.5])
    feet = {leg: (leg in (1, 3, 5), p) for leg, p in in_body(world, r1, t1).items()}
    odo.update(20_000_000, feet)
    assert np.allclose(odo.t, t1, atol=1e-9) and np.allclose(odo.r, r1, atol=1e-9)
    assert odo.pose()[5] == pytest.approx(math.radians(4))
    # leg 2 touches down at a new place: it is put where it really is
    new = world[2] + np.array([0.0, 40.0, 20.0])           # on a 20 mm step
    body = in_body(world, r1, t1)
    body[2] = r1.T @ (new - t1)
    tds = odo.update(40_000_000, {leg: (leg in (1, 2, 3, 5), p) for leg, p in body.items()})
    assert [td.leg for td in tds] == [2]
    assert np.allclose(tds[0].foot_mm, new, atol=1e-9) and tds[0].pose_ok


def test_a_slipping_foot_is_re_anchored_not_believed():
    odo = LegOdometry(LEGS, slip_mm=3.0)
    odo.update(0, {leg: (True, p) for leg, p in NEUTRAL.items()})
    world = {leg: odo.r @ p + odo.t for leg, p in NEUTRAL.items()}
    t1 = odo.t + np.array([0.0, 10.0, 0.0])
    slipped = dict(world)
    slipped[4] = world[4] + np.array([0.0, -12.0, -5.0])   # leg 4 slides down an edge
    body = in_body(slipped, np.eye(3), t1)
    odo.update(20_000_000, {leg: (True, p) for leg, p in body.items()})
    assert np.allclose(odo.t, t1, atol=1e-6)
    assert np.allclose(odo.anchors[4], slipped[4], atol=1e-6)


def test_a_long_gap_without_three_feet_marks_the_pose_untrusted():
    odo = LegOdometry(LEGS, max_blind_ticks=3)
    odo.update(0, {leg: (True, p) for leg, p in NEUTRAL.items()})
    for k in range(1, 5):
        odo.update(k * 20_000_000, {leg: (leg in (1, 6), p) for leg, p in NEUTRAL.items()})
    assert not odo.pose_ok
    tds = odo.update(5 * 20_000_000, {leg: (True, p) for leg, p in NEUTRAL.items()})
    assert tds and not any(td.pose_ok for td in tds)


def test_with_the_imus_heading_the_feet_fix_the_translation_alone():
    """Feet that slipped round a little as the body turned (their fit would give 4.6°,
    the body turned 5°; under slip_mm at their lever arms, so none is re-anchored): the
    IMU's heading is the pose's yaw, and the feet, on their anchors, place the body."""
    odo = LegOdometry(LEGS)
    odo.update(0, {leg: (True, p) for leg, p in NEUTRAL.items()}, tilt=(0.0, 0.0), heading=0.0)
    world = {leg: odo.r @ p + odo.t for leg, p in NEUTRAL.items()}
    t1 = odo.t + np.array([0.0, 20.0, 0.0])
    feet_seen = in_body(world, rot_zxy(math.radians(4.6), 0.0, 0.0), t1)
    for k in range(1, 4):
        odo.update(k * 20_000_000, {leg: (True, p) for leg, p in feet_seen.items()},
                   stance=range(1, 7), tilt=(0.0, 0.0), heading=math.radians(5))
    assert odo.pose()[5] == math.radians(5)
    assert np.allclose(odo.r, rot_zxy(math.radians(5), 0.0, 0.0), atol=1e-12)
    assert all(np.array_equal(odo.anchors[k], world[k]) for k in world)     # none moved
    want = np.mean([world[k] - odo.r @ feet_seen[k] for k in world], axis=0)
    assert np.allclose(odo.t, want, atol=1e-9)
    assert np.linalg.norm(odo.t - t1) < 2.0       # the 0.4° between them, at the feet's mean


def test_rpy_matches_the_worlds_convention():
    r = rot_zxy(0.3, -0.1, 0.05)
    assert rpy_of(r) == pytest.approx((0.05, -0.1, 0.3))
