"""The master's walk planner: commands -> tripod-gait targets in virtual time."""

import math

import numpy as np
import pytest

from mrowa import geometry
from mrowa.firmware import gait
from mrowa.firmware.kinematics import ik
from mrowa.firmware.master import walk
from mrowa.firmware.master.error_policy import ErrorPolicy

LEGS = geometry.default().legs
TIMING = gait.GaitTiming()          # 500 ms strokes, 400 ms lift stages


def planner(*cmds):
    return walk.WalkPlanner(LEGS, TIMING, list(cmds))


def test_walk_command_commands_the_body_distance_along_its_direction():
    p = planner(walk.Command(0, walk.WALK, distance_mm=250.0))
    p.update(0)
    x, y, th = p.commanded_mm_rad
    assert (x, y, th) == pytest.approx((0.0, 250.0, 0.0), abs=1e-9)   # body +Y is forward
    p2 = planner(walk.Command(0, walk.WALK, distance_mm=100.0, direction_deg=90.0))
    p2.update(0)
    assert p2.commanded_mm_rad[:2] == pytest.approx((-100.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("angle", [90.0, -90.0, 45.0, 7.0, 200.0])
def test_turn_command_solves_for_an_exact_total_turn(angle):
    p = planner(walk.Command(0, walk.TURN, angle_deg=angle))
    p.update(0)
    assert math.degrees(p.commanded_mm_rad[2]) == pytest.approx(angle, abs=1e-9)


def test_targets_are_continuous_reachable_and_end_standing():
    p = planner(walk.Command(0, walk.WALK, distance_mm=120.0),
                walk.Command(0, walk.TURN, angle_deg=30.0))
    prev = None
    t = 0
    while True:
        p.update(t)
        feet = [p.target(i, t)[0] for i in range(1, 7)]
        for leg, f in zip(LEGS, feet):
            ik(leg, f)
        if prev is not None:
            # 50 Hz ticks: the fastest move is a 30 mm lift in 160 ms (40 % of a lift
            # stage) with a smoothstep profile, peak 1.5 x 187.5 mm/s = 5.6 mm per tick
            assert max(np.max(np.abs(a - b)) for a, b in zip(feet, prev)) < 6.0
        prev = feet
        if p.idle and t > p.busy_until_ns:
            break
        t += 20_000_000
    for leg, f in zip(LEGS, prev):
        assert f == pytest.approx(leg.neutral_foot_mm, abs=1e-9)
    assert [k for _, k in p.log] == ["walk", "turn"]


def test_commands_wait_for_their_time_and_for_the_previous_motion():
    p = planner(walk.Command(1_000_000_000, walk.WALK, distance_mm=60.0),
                walk.Command(1_000_000_000, walk.TURN, angle_deg=10.0))
    p.update(500_000_000)
    assert p.active is None and len(p.pending) == 2
    p.update(1_000_000_000)
    assert p.active.kind == walk.WALK
    end = p.busy_until_ns
    p.update(end - 1)
    assert p.active.kind == walk.WALK
    p.update(end)
    assert p.active.kind == walk.TURN and p.log[-1] == (end, "turn")


def test_halt_freezes_every_target():
    p = planner(walk.Command(0, walk.WALK, distance_mm=300.0))
    p.update(0)
    t = 700_000_000
    before = [p.target(i, t)[0].copy() for i in range(1, 7)]
    p.halt(t)
    for i in range(1, 7):
        for later in (t, t + 1_000_000, t + 5_000_000_000):
            p.update(later)
            assert np.array_equal(p.target(i, later)[0], before[i - 1])
    assert p.halted and p.idle


def test_delay_holds_the_plan_from_a_time_on_and_keeps_what_came_before():
    p = planner(walk.Command(0, walk.WALK, distance_mm=300.0))
    p.update(0)
    q = planner(walk.Command(0, walk.WALK, distance_mm=300.0))
    q.update(0)
    t, d = 1_300_000_000, 60_000_000
    held = [p.segment(i, t) for i in range(1, 7)]
    busy = p.busy_until_ns
    p.delay(t, d)
    assert p.busy_until_ns == busy + d
    for i in range(1, 7):
        for u in range(0, t, 10_000_000):            # the past and the near future: the same
            assert np.array_equal(p.target(i, u)[0], q.target(i, u)[0])
        for u in range(t, busy, 10_000_000):         # from t on: the same path, d later
            assert np.allclose(p.target(i, u + d)[0], q.target(i, u)[0])
        assert any(s is held[i - 1] for s in p.segments[i - 1])    # moved in place


def test_pose_command_moves_the_standing_feet_per_eq_10():
    pose = gait.BodyPose(0.0, math.radians(5), 10.0)
    p = planner(walk.Command(0, walk.POSE, pose=pose))
    p.update(0)
    t = p.busy_until_ns
    for leg in LEGS:
        want = gait.phase_positions(leg, gait.STILL, pose)[3]
        assert p.target(leg.leg, t)[0] == pytest.approx(want, abs=1e-9)


def test_error_policy_trips_after_k_consecutive_bad_ticks_only():
    pol = ErrorPolicy(k_ticks=3)
    for _ in range(2):
        assert not pol.record(2, False, "crc")
    assert not pol.record(2, True)             # a good tick resets the count
    assert not pol.record(2, False, "crc")
    assert not pol.record(2, False, "crc")
    assert pol.record(2, False, "silent")
    assert pol.failed == [(2, "silent")] and pol.tripped


def test_the_stance_acceleration_is_the_second_difference_of_the_standing_targets():
    """What the attitude filter takes out of the accelerometer (central.py): the plan's
    acceleration of the standing feet, in O_R, as the second difference of their
    targets over ±h; checked against the targets themselves at many instants."""
    from mrowa.firmware.kinematics import leg_to_robot
    p = planner(walk.Command(0, walk.WALK, distance_mm=120.0))
    p.update(0)
    h = 20_000_000
    checked = 0
    for t in range(400_000_000, p.busy_until_ns, 7_000_000):
        got = p.stance_acceleration_mm_s2(t, h)
        acc, n = np.zeros(3), 0
        for leg, g in enumerate(p.legs, start=1):
            segs = [(p.segment(leg, tt), tt) for tt in (t - h, t, t + h)]
            if all(s.standing for s, _tt in segs):
                pts = [leg_to_robot(g, p.target(leg, tt)[0]) for tt in (t - h, t, t + h)]
                acc += pts[0] - 2 * pts[1] + pts[2]
                n += 1
        if n == 0:
            assert got is None
            continue
        want = acc / n / (h * 1e-9) ** 2
        assert np.allclose(got, want, atol=1e-6), t
        checked += 1
    assert checked > 100


def test_walking_straight_every_standing_foot_strokes_alike():
    """So the master may take one standing foot's acceleration for all of them unless it
    turns (central._planned_body_accel_g)."""
    p = planner(walk.Command(0, walk.WALK, distance_mm=120.0, direction_deg=30.0))
    p.update(0)
    for t in range(400_000_000, p.busy_until_ns, 11_000_000):
        every, one = p.stance_acceleration_mm_s2(t, 20_000_000), \
            p.stance_acceleration_mm_s2(t, 20_000_000, one_foot=True)
        assert (every is None) == (one is None)
        if every is not None:
            assert np.allclose(every, one, atol=1e-6), t
