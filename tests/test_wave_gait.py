"""The wave gait (firmware/wave_gait.py): one row swings, five feet stand, as data."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa import geometry, scenario
from mrowa.firmware import gait, kinematics, wave_gait
from mrowa.firmware.kinematics import leg_to_robot
from mrowa.firmware.master import walk as walk_mod
from mrowa.tools.plots import stance_intervals

LEGS = geometry.default().legs


def walk(steps, rows=wave_gait.WAVE_ROWS):
    return list(wave_gait.WaveGait(LEGS, gait.GaitTiming(), rows).stages(steps))


def straight(n, dy_mm=12.0, dx_mm=0.0):
    # the seed's signs: the body moves by (+offset_x, -offset_y) (gait.py)
    return [gait.Step(gait.StepParams(dx_mm, -dy_mm))] * n


def feet_down_every_5_ms(stages):
    intervals = [stance_intervals(stages, i) for i in range(6)]
    for t in range(0, stages[-1].t_end_ns + 1, 5_000_000):
        yield t, sum(any(t0 <= t <= t1 for t0, t1 in iv) for iv in intervals)


@pytest.mark.parametrize("rows, why", [
    (((1, 2, 3, 4, 5, 6),), "at least two"),
    (((1, 2, 3), (4, 5)), "exactly one row"),
    (((1, 2, 3), (3, 4, 5, 6)), "exactly one row"),
    (((1, 2, 3), (), (4, 5, 6)), "at least two non-empty"),
])
def test_a_gait_table_must_swing_every_leg_once(rows, why):
    with pytest.raises(ValueError, match=why):
        wave_gait.WaveGait(LEGS, rows=rows)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 20), dy=st.floats(1.0, 12.0), dx=st.floats(-6.0, 6.0))
def test_n_steps_move_the_body_n_steps_exactly_and_end_standing(n, dy, dx):
    stages = walk(straight(n, dy, dx))
    x, y, th = stages[-1].body_mm_rad
    assert (x, y, th) == pytest.approx((dx * n, dy * n, 0.0), abs=1e-9)
    assert [s.push for s in stages if s.push] == list(range(1, n + 1))
    for mv, leg in zip(stages[-1].moves, LEGS):        # back on p_i3, every leg
        assert np.allclose(mv.target_mm, leg.neutral_foot_mm, atol=1e-9)


@pytest.mark.parametrize("n", [1, 3, 6, 13])
def test_five_feet_on_the_ground_at_every_stage_and_in_between(n):
    stages = walk(straight(n))
    assert min(s.feet_on_ground for s in stages) == 5
    assert min(on for _t, on in feet_down_every_5_ms(stages)) == 5


def test_the_rows_swing_in_their_order_and_a_lift_waits_for_the_row_before():
    stages = walk(straight(12))
    pushes = [s.row for s in stages if s.push]
    assert pushes == [0, 1, 2, 3, 4, 5] * 2
    assert [wave_gait.WAVE_ROWS[r] for r in pushes[:6]] == [(6,), (5,), (4,), (3,), (2,), (1,)]
    lifts = [(m.leg, m.after_touchdown) for s in stages for m in s.moves
             if m.phase == wave_gait.LIFTED_REAR]
    assert lifts[0][1] == ()
    for (leg0, _w0), (_leg1, wait) in zip(lifts, lifts[1:]):
        assert wait == (leg0,)                                # the leg that swung before


def test_a_stance_stays_within_the_tripods_forward_and_rear_positions():
    # the wave's steps are 2/5 of the tripod's longest: five pushes span p_i2..p_i4
    limits = walk_mod.WalkLimits()
    steps = walk_mod.steps_for(walk_mod.Command(0, walk_mod.WALK, 600.0, gait=walk_mod.WAVE),
                               limits, gait.LEVEL, share=wave_gait.WaveGait(LEGS).step_share)
    assert len(steps) == 50
    stages = walk(steps)
    tripod_reach = [gait.phase_positions(leg, gait.StepParams(0.0, -limits.max_step_mm))
                    for leg in LEGS]
    for s in stages:
        for mv, leg, p in zip(s.moves, LEGS, tripod_reach):
            target = np.array(mv.target_mm)
            kinematics.ik(leg, target)                       # every target is reachable
            lo, hi = sorted((p[2][1], p[4][1]))
            assert lo - 1e-9 <= target[1] <= hi + 1e-9


def test_the_body_moves_as_the_stance_feet_imply():
    stages = walk(straight(7, 10.0, 3.0))
    prev = [np.array(m.target_mm) for m in stages[0].moves]
    for s in stages[1:]:
        now = [np.array(m.target_mm) for m in s.moves]
        if s.push:
            pushing = [i for i, m in enumerate(s.moves) if m.phase == wave_gait.PUSHING
                       and m.t_end_ns > m.t_start_ns]
            assert len(pushing) == 5
            before = np.array([leg_to_robot(LEGS[i], prev[i]) for i in pushing])
            after = np.array([leg_to_robot(LEGS[i], now[i]) for i in pushing])
            # a straight push moves every stance foot by the same vector in O_R
            assert np.allclose(after - before, (after - before)[0], atol=1e-9)
            assert (after - before)[0][:2] == pytest.approx((-3.0, -10.0), abs=1e-9)
        prev = now


def test_a_turn_in_the_wave_gait_turns_the_body():
    a = math.radians(2.0)
    stages = walk([gait.Step(gait.StepParams(alpha_z_rad=a))] * 10)
    heading = stages[-1].body_mm_rad[2]
    assert -heading == pytest.approx(10 * a, rel=0.05)


def test_no_steps_is_just_standing():
    stages = walk([])
    assert len(stages) == 1 and stages[0].feet_on_ground == 6


def test_the_planner_walks_a_wave_command_and_a_tripod_one_after_it():
    cmds = [walk_mod.Command(0, walk_mod.WALK, 120.0, gait=walk_mod.WAVE),
            walk_mod.Command(0, walk_mod.WALK, 60.0)]
    planner = walk_mod.WalkPlanner(LEGS, gait.GaitTiming(), cmds)
    t, seen = 0, []
    while not (planner.idle and t >= planner.busy_until_ns):
        planner.update(t)
        lifted = [leg for leg in range(1, 7) if planner.target(leg, t)[1] not in gait.ON_GROUND]
        seen.append(len(lifted))
        t += 20_000_000
    assert planner.commanded_mm_rad[1] == pytest.approx(180.0, abs=1e-9)
    assert max(seen) == 3 and 1 in seen                       # the wave, then the tripod
    first_tripod = seen.index(3)
    assert max(seen[:first_tripod]) == 1


SCENARIO = """
[[commands]]
at_s = 0.5
walk_mm = 100.0
{extra}
"""


def test_a_scenario_command_names_its_gait(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENARIO.format(extra='gait = "wave"'))
    assert scenario.load(str(p)).commands[0].gait == walk_mod.WAVE
    p.write_text(SCENARIO.format(extra=""))
    assert scenario.load(str(p)).commands[0].gait == walk_mod.TRIPOD


def test_mrowa_gait_prints_the_wave():
    p = subprocess.run([sys.executable, "-m", "mrowa", "gait", "--gait", "wave", "--steps", "6",
                        "--offset-y", "-12", "--json"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["gait"] == "wave" and out["body"]["y_mm"] == pytest.approx(72.0)
    assert min(s["feet_on_ground"] for s in out["stages"]) == 5
    assert {s["row"] for s in out["stages"] if s["push"]} == set(range(6))
    bad = subprocess.run([sys.executable, "-m", "mrowa", "gait", "--gait", "ripple", "--steps", "2"],
                         capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and "--gait" in bad.stderr
