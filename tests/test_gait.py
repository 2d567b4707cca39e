"""Seed §4: the tripod gait (Table 1, Eqs. (6)-(12)) and the stream of timed targets."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa import geometry
from mrowa.firmware import gait
from mrowa.firmware.kinematics import ik, leg_to_robot, rot_x, rot_y, trans
from mrowa.firmware.master.odometry import fit_rigid, rpy_of
from mrowa.tools.plots import stance_intervals

GEOM = geometry.default()
LEGS = GEOM.legs


def walk(steps, timing=gait.GaitTiming()):
    return list(gait.TripodGait(LEGS, timing).stages(steps))


def test_table_1_reproduced():
    stages = walk([gait.Step(gait.StepParams(offset_y_mm=20.0))] * 6)
    seen = [s for s in stages if s.table_stage is not None]
    assert [s.table_stage for s in seen[:5]] == [0, 1, 2, 3, 0]
    expected = {0: (0, 3), 1: (1, 4), 2: (2, 5), 3: (3, 0)}
    for s in seen:
        odd, even = expected[s.table_stage]
        assert [s.phase(i) for i in (1, 3, 5)] == [odd] * 3
        assert [s.phase(i) for i in (2, 4, 6)] == [even] * 3
    # standing at both ends: every foot at p_i3 on the ground
    for s in (stages[0], stages[-1]):
        assert all(m.phase == 3 for m in s.moves)
        for m, leg in zip(s.moves, LEGS):
            assert m.target_mm == pytest.approx(leg.neutral_foot_mm, abs=1e-12)


step_params = st.builds(gait.StepParams,
                        offset_x_mm=st.floats(-30, 30), offset_y_mm=st.floats(-30, 30),
                        alpha_z_rad=st.floats(-0.2, 0.2), offset_up_mm=st.floats(0, 40))


@settings(max_examples=200, deadline=None)
@given(step=step_params)
def test_eq_7_and_8_hold_for_every_leg(step):
    tp = gait.t_prime(step)
    assert np.array_equal(tp[:2, 3], [-step.offset_x_mm, step.offset_y_mm])   # Eq. (6) as printed
    for leg in LEGS:
        p = gait.phase_positions(leg, step)
        o_i = leg.to_robot()
        p3 = np.asarray(leg.neutral_foot_mm)
        p4 = (np.linalg.inv(o_i) @ tp @ o_i @ np.append(p3, 1.0))[:3]          # Eq. (7)
        big_p = p4 - p3
        up = np.array([0, 0, step.offset_up_mm])
        assert np.allclose(p[3], p3, atol=1e-12)
        assert np.allclose(p[4], p4, atol=1e-9)
        assert np.allclose(p[2], p3 - big_p, atol=1e-9)                        # Eq. (8)
        assert np.allclose(p[1], p[2] + up, atol=1e-12)
        assert np.allclose(p[0], p3 + up, atol=1e-12)
        assert np.allclose(p[5], p[4] + up, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7])
@pytest.mark.parametrize("ox,oy", [(0.0, 30.0), (20.0, 0.0), (15.0, -25.0)])
def test_n_straight_steps_move_the_body_n_step_lengths(n, ox, oy):
    stages = walk([gait.Step(gait.StepParams(ox, oy))] * n)
    x, y, heading = stages[-1].body_mm_rad
    # Eq. (6) moves the stance feet by (-ox, +oy); the body moves the other way
    assert (x, y) == pytest.approx((n * ox, -n * oy), abs=1e-9)
    assert math.hypot(x, y) == pytest.approx(n * math.hypot(ox, oy), abs=1e-9)
    assert heading == pytest.approx(0.0, abs=1e-12)
    assert [s.push for s in stages if s.push] == list(range(1, n + 1))


def odd_push_turn(alpha):
    """The turn of a push from p_i2 = p_i3 - P_i (Eq. (8)): the best-fit rotation of the
    similarity 2I - T', i.e. atan2(sin α, 2 - cos α) (chord approximation of the arc)."""
    return math.atan2(math.sin(alpha), 2 - math.cos(alpha))


@pytest.mark.parametrize("n", [1, 2, 5, 8])
@pytest.mark.parametrize("alpha_deg", [-5.0, 2.0, 5.0])
def test_turn_of_alpha_per_step_accumulates_to_n_alpha(n, alpha_deg):
    a = math.radians(alpha_deg)
    stages = walk([gait.Step(gait.StepParams(alpha_z_rad=a))] * n)
    heading = stages[-1].body_mm_rad[2]
    even_pushes, odd_pushes = (n + 1) // 2, n // 2
    # even-tripod pushes (p_i3 -> p_i4 = T' p_i3) turn by exactly α; odd ones by the chord
    assert -heading == pytest.approx(even_pushes * a + odd_pushes * odd_push_turn(a), abs=1e-12)
    assert -heading == pytest.approx(n * a, rel=0.01)   # within 1 % for |α| ≤ 5°


def test_a_lift_waits_for_the_touchdown_of_the_tripod_it_hands_over_to():
    stages = walk([gait.Step(gait.StepParams(0.0, 30.0))] * 4)
    lifts = 0
    for stage in stages:
        for mv in stage.moves:
            if stage.table_stage in (0, 2) and not mv.on_ground:     # the lifting tripod
                lifts += 1
                other = gait.EVEN_LEGS if gait.tripod_of(mv.leg) == 0 else gait.ODD_LEGS
                assert mv.after_touchdown == other
            else:
                assert mv.after_touchdown == ()
    assert lifts == 3 * sum(st.table_stage in (0, 2) for st in stages)


def test_three_feet_on_the_ground_at_every_stage_and_in_between():
    steps = [gait.Step(gait.StepParams(10.0, 25.0, math.radians(4)))] * 5
    stages = walk(steps)
    assert all(s.feet_on_ground >= 3 for s in stages)
    intervals = [stance_intervals(stages, i) for i in range(6)]
    t_end = stages[-1].t_end_ns
    for t in range(0, t_end + 1, 5_000_000):
        on = sum(any(t0 <= t <= t1 for t0, t1 in iv) for iv in intervals)
        assert on >= 3, f"only {on} feet on the ground at t = {t} ns"


def test_step_parameters_change_between_steps():
    seq = [gait.StepParams(0, 30), gait.StepParams(0, 30), gait.StepParams(0, 0, math.radians(5)),
           gait.StepParams(20, 0), gait.StepParams(-10, 20)]
    stages = walk([gait.Step(p) for p in seq])
    # the body pose is the composition of each push's rigid motion
    pushes = [s for s in stages if s.push]
    assert [s.push for s in pushes] == [1, 2, 3, 4, 5]
    for s, p in zip(pushes, seq):
        x, y, th = s.body_mm_rad
        assert np.isfinite([x, y, th]).all()
    x, y, th = stages[-1].body_mm_rad
    assert th == pytest.approx(-math.radians(5), abs=1e-12)   # step 3 is an even push
    # every target is one the legs can take
    for s in stages:
        for m, leg in zip(s.moves, LEGS):
            ik(leg, m.target_mm)
    assert all(m.phase == 3 for m in stages[-1].moves)


def test_swinging_tripod_aims_for_the_next_steps_positions():
    a, b = gait.StepParams(0, 20), gait.StepParams(0, 35)
    stages = walk([gait.Step(a), gait.Step(b)])
    stage1 = stages[2]          # even legs push step 1, odd legs swing for step 2
    for leg in LEGS:
        m = stage1.moves[leg.leg - 1]
        want = gait.phase_positions(leg, a if leg.leg % 2 == 0 else b)[m.phase]
        assert m.target_mm == pytest.approx(tuple(want), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(roll=st.floats(-0.2, 0.2), pitch=st.floats(-0.2, 0.2), z=st.floats(-20, 20))
def test_roll_pitch_height_carry_the_level_plan_into_the_body_by_t2_inverse(roll, pitch, z):
    pose = gait.BodyPose(roll, pitch, z)
    t2 = trans(z=z) @ rot_x(pitch) @ rot_y(roll)                   # Eq. (9): the body's pose
    assert np.allclose(gait.body_from_level(pose), np.linalg.inv(t2), atol=1e-12)
    step = gait.StepParams(0, 20, 0.05)
    for leg in LEGS:
        p = gait.phase_positions(leg, step, pose)
        p3_level = leg.to_robot() @ np.append(leg.neutral_foot_mm, 1.0)
        # Eq. (10) with T''^-1: where a foot planted at p_i3 is once the body has the pose
        assert np.allclose(leg_to_robot(leg, p[3]), (np.linalg.inv(t2) @ p3_level)[:3], atol=1e-9)
        # Eqs. (11)-(12): the stroke is the level stroke T'·p3 - p3, turned into the body
        r = (rot_x(pitch) @ rot_y(roll))[:3, :3]
        stroke_r = leg.to_robot()[:3, :3] @ (p[4] - p[3])
        stroke_level = (gait.t_prime(step) @ p3_level)[:3] - p3_level[:3]
        assert np.allclose(stroke_r, r.T @ stroke_level, atol=1e-9)


def _body_pose_from_feet(pose):
    """The body pose the standing feet imply: feet fixed on level ground, so the body's
    rotation and height are the rigid motion that takes the level feet to the posed ones."""
    level = np.array([leg_to_robot(g, gait.phase_positions(g)[3]) for g in LEGS])
    posed = np.array([leg_to_robot(g, gait.phase_positions(g, gait.STILL, pose)[3]) for g in LEGS])
    r, t = fit_rigid(posed, level)          # body frame -> level frame
    roll, pitch, _ = rpy_of(r)
    return roll, pitch, t[2]


@pytest.mark.parametrize("name,pose,want", [
    ("roll", gait.BodyPose(roll_rad=math.radians(6)), (6, 0, 0)),
    ("pitch", gait.BodyPose(pitch_rad=math.radians(4)), (0, 4, 0)),
    ("height", gait.BodyPose(offset_z_mm=15.0), (0, 0, 15)),
])
def test_each_pose_sign_is_the_bodys_own(name, pose, want):
    """Issue 14: + height raises the body, + pitch lifts its nose, + roll lowers its +X
    side (legs 4-6), all seen from the feet on the ground (docs/geometry.md)."""
    roll, pitch, z = _body_pose_from_feet(pose)
    assert math.degrees(roll) == pytest.approx(want[0], abs=1e-9)
    assert math.degrees(pitch) == pytest.approx(want[1], abs=1e-9)
    assert z == pytest.approx(want[2], abs=1e-9)
    level = {g.leg: leg_to_robot(g, gait.phase_positions(g)[3]) for g in LEGS}
    posed = {g.leg: leg_to_robot(g, gait.phase_positions(g, gait.STILL, pose)[3]) for g in LEGS}
    dz = {leg: posed[leg][2] - level[leg][2] for leg in level}
    if name == "height":                    # every foot reaches further down
        assert all(v == pytest.approx(-15.0) for v in dz.values())
    if name == "pitch":                     # the front feet (legs 1, 4) reach down, rear up
        assert dz[1] < 0 and dz[4] < 0 and dz[3] > 0 and dz[6] > 0
    if name == "roll":                      # the +X side (legs 4-6) comes down: feet shorter
        assert all(dz[leg] > 0 for leg in (4, 5, 6)) and all(dz[leg] < 0 for leg in (1, 2, 3))


def test_stage_timing_is_integer_ns_and_contiguous():
    stages = walk([gait.Step(gait.StepParams(0, 30))] * 3, gait.GaitTiming(300_000_000, 100_000_000))
    for a, b in zip(stages, stages[1:]):
        assert b.t_start_ns == a.t_end_ns
        for m in b.moves:
            assert isinstance(m.t_start_ns, int) and b.t_start_ns <= m.t_start_ns <= m.t_end_ns <= b.t_end_ns


def test_zero_steps_is_just_standing():
    stages = walk([])
    assert len(stages) == 1 and stages[0].table_stage is None
