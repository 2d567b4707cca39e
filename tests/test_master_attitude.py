"""The master's attitude filter, body levelling and the leg odometry on the IMU's tilt
(firmware/master/attitude.py, levelling.py, odometry.py; docs/imu.md)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa import geometry
from mrowa.firmware import gait
from mrowa.firmware.kinematics import leg_to_robot
from mrowa.firmware.master.attitude import Attitude, quat_from_rpy, rot_of, rpy_of_rot
from mrowa.firmware.master.imu import Reading
from mrowa.firmware.master.levelling import Levelling, LevellingSettings, tilt_rotation, to_level
from mrowa.firmware.master.odometry import LegOdometry, rot_zxy

DEG = math.pi / 180
FIELD = np.array([0.0, 0.19, -0.46])
LEGS = geometry.default().legs
TICK = 20_000_000


def reading(t, r_body, rate_dps=(0.0, 0.0, 0.0), gyro_bias=(0.0, 0.0, 0.0), accel_g=None):
    up = r_body.T @ np.array([0.0, 0.0, 1.0])
    a = up if accel_g is None else up + r_body.T @ np.asarray(accel_g)
    return Reading(t, tuple(np.add(rate_dps, gyro_bias)), tuple(a), tuple(r_body.T @ FIELD), False)


def calibrated(gyro_bias=(0.0, 0.0, 0.0), accel_bias=(0.0, 0.0, 0.0)):
    a = Attitude()
    level = np.eye(3)
    for k in range(60):
        r = reading(k * TICK, level, gyro_bias=gyro_bias)
        a.calibrate(Reading(r.t_ns, r.gyro_dps, tuple(np.add(r.accel_g, accel_bias)), r.magn_gauss, False),
                    (0.0, 0.0, 1.0))
    assert a.calibrated_enough and a.finish_calibration()
    return a


@settings(max_examples=40, deadline=None)
@given(roll=st.floats(-0.4, 0.4), pitch=st.floats(-0.4, 0.4), yaw=st.floats(-3.0, 3.0))
def test_quaternion_and_rpy_follow_the_worlds_convention(roll, pitch, yaw):
    r = np.array(rot_of(quat_from_rpy(roll, pitch, yaw)))
    assert np.allclose(r, rot_zxy(yaw, pitch, roll), atol=1e-12)
    assert np.allclose(rpy_of_rot(r), (roll, pitch, yaw), atol=1e-9)


def test_calibration_takes_out_both_biases():
    a = calibrated(gyro_bias=(1.5, -2.0, 0.7), accel_bias=(0.03, -0.02, 0.01))
    assert np.degrees(a.bias_rad_s) == pytest.approx([1.5, -2.0, 0.7], abs=1e-9)
    assert a.accel_bias_g[:2] == pytest.approx((0.03, -0.02), abs=1e-9)
    assert a.rpy() == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_a_tilt_the_body_takes_is_followed_by_the_gyro_and_held_by_gravity():
    a = calibrated(gyro_bias=(0.8, -0.5, 0.3))
    target = rot_zxy(0.0, -3 * DEG, 5 * DEG)
    t = 60 * TICK
    # the body rolls to 5° and pitches to -3° in one second: the gyro sees it
    for k in range(50):
        t += TICK
        frac = (k + 1) / 50
        r = rot_zxy(0.0, -3 * DEG * frac, 5 * DEG * frac)
        a.update(reading(t, r, rate_dps=(-3.0, 5.0, 0.0), gyro_bias=(0.8, -0.5, 0.3)))
    for _ in range(500):              # then stands: the accelerometer pulls out what is left
        t += TICK
        a.update(reading(t, target, gyro_bias=(0.8, -0.5, 0.3)))
    roll, pitch, _ = a.rpy()
    assert math.degrees(roll) == pytest.approx(5.0, abs=0.05)
    assert math.degrees(pitch) == pytest.approx(-3.0, abs=0.05)


def test_the_gyros_bias_drift_is_learnt():
    a = calibrated()                  # calibrated with no bias; then 0.5 °/s appears
    t = 60 * TICK
    for _ in range(6000):             # 2 min standing
        t += TICK
        a.update(reading(t, np.eye(3), gyro_bias=(0.5, -0.5, 0.0)))
    assert np.degrees(a.bias_rad_s[:2]) == pytest.approx([0.5, -0.5], abs=0.05)
    assert max(abs(v) for v in a.rpy()[:2]) < 0.05 * DEG


def test_the_heading_follows_a_turn_and_the_magnetometer_holds_it():
    a = calibrated(gyro_bias=(0.0, 0.0, 0.2))     # a 0.2 °/s residual bias on Z ...
    a.bias_rad_s = (0.0, 0.0, 0.0)                 # ... that the calibration missed
    t, yaw = 60 * TICK, 0.0
    for _ in range(450):                           # 90° at 10 °/s
        t += TICK
        yaw += 10 * DEG * 0.02
        a.update(reading(t, rot_zxy(yaw, 0, 0), rate_dps=(0, 0, 10.0), gyro_bias=(0, 0, 0.2)))
    for _ in range(1500):
        t += TICK
        a.update(reading(t, rot_zxy(yaw, 0, 0), gyro_bias=(0, 0, 0.2)))
    assert math.degrees(a.yaw_unwrapped) == pytest.approx(90.0, abs=0.5)


def test_the_plans_body_acceleration_is_not_taken_for_a_tilt():
    """A level body accelerating forward at 0.3 g: the accelerometer's 'up' leans back by
    17°. Told the acceleration (as the walk plans it) the filter stays level; not told,
    it leans."""
    told, blind = calibrated(), calibrated()
    t = 60 * TICK
    push = (0.0, 0.3, 0.0)
    for _ in range(100):
        t += TICK
        r = reading(t, np.eye(3), accel_g=push)
        told.update(r, push)
        blind.update(r)
    assert max(abs(v) for v in told.rpy()[:2]) < 0.01 * DEG
    assert abs(blind.rpy()[1]) > 1.0 * DEG


def test_levelling_integrates_the_error_within_its_rate_and_limit():
    s = LevellingSettings()
    lev = Levelling(s)
    lev.update(0.02, est_roll=0.0, est_pitch=-10 * DEG)    # far off: the rate limit holds
    assert lev.pitch_rad == pytest.approx(s.max_rate_rad_s * 0.02)
    for _ in range(2000):
        lev.update(0.02, est_roll=0.0, est_pitch=-40 * DEG)
    assert lev.pitch_rad == pytest.approx(s.limit_rad)
    off = Levelling(enabled=False)
    off.update(0.02, 0.1, 0.1)
    assert off.pose == gait.LEVEL


@settings(max_examples=50, deadline=None)
@given(roll=st.floats(-0.3, 0.3), pitch=st.floats(-0.3, 0.3))
def test_to_level_and_the_correction_are_eq_9s_pose_and_its_inverse(roll, pitch):
    lev = Levelling()
    lev.roll_rad, lev.pitch_rad = roll, pitch
    for leg in LEGS:
        p = np.asarray(leg.neutral_foot_mm, dtype=float)
        assert np.allclose(to_level(leg, lev.to_body(leg, p), tilt_rotation(roll, pitch)), p, atol=1e-9)
        # a foot planned level is reached by a body turned by the correction
        want = gait.phase_positions(leg, gait.STILL, lev.pose)[gait.STAND_PHASE]
        assert np.allclose(lev.to_body(leg, p), want, atol=1e-9)


def feet_for(body_r, body_t, world_feet):
    """What the statuses give: each foot in O_R, for a body at (R, t)."""
    return {leg: (True, body_r.T @ (world_feet[leg - 1] - body_t)) for leg in range(1, 7)}


def test_odometry_with_the_imus_tilt_places_a_tilted_body_and_its_touchdowns():
    world_feet = np.array([leg_to_robot(g, g.neutral_foot_mm) for g in LEGS])
    world_feet[:, 2] = 9.0                               # six feet on the floor
    r0 = rot_zxy(0.0, 0.0, 0.0)
    t0 = np.array([0.0, 0.0, 9.0 - world_feet[0][2] + 109.0])
    odo = LegOdometry(LEGS)
    odo.update(0, feet_for(r0, t0 - (0, 0, 0), world_feet - (0, 0, 0)), tilt=(0.0, 0.0))
    # the body pitches 4° and rolls -3° about its origin over the standing feet
    r1 = rot_zxy(0.0, 4 * DEG, -3 * DEG)
    start = odo.t.copy()
    for k in range(1, 10):
        odo.update(k * TICK, {leg: (True, r1.T @ (odo.anchors[leg] - start)) for leg in range(1, 7)},
                   tilt=(-3 * DEG, 4 * DEG))
    x, y, z, roll, pitch, yaw = odo.pose()
    assert (math.degrees(roll), math.degrees(pitch), math.degrees(yaw)) == pytest.approx((-3, 4, 0), abs=1e-6)
    assert (x, y, z) == pytest.approx(tuple(start), abs=1e-6)


def standing_odometry(world, tilt=(0.0, 0.0)):
    """Six feet down at the start; the start's anchors are confirmed a tick later."""
    odo = LegOdometry(LEGS)
    feet = {leg: (True, world[leg - 1]) for leg in range(1, 7)}
    odo.update(0, feet, tilt=tilt)
    assert [td.leg for td in odo.update(TICK // 2, feet, tilt=tilt)] == [1, 2, 3, 4, 5, 6]
    return odo, feet


def test_a_new_foot_is_anchored_once_it_has_settled():
    world = np.array([leg_to_robot(g, g.neutral_foot_mm) for g in LEGS])
    tilt = (0.0, 0.0)
    odo, feet = standing_odometry(world)
    feet[2] = (False, world[1] + (0, 0, 30.0))           # leg 2 swings
    odo.update(TICK, feet, stance={1, 3, 4, 5, 6}, tilt=tilt)
    assert 2 not in odo.anchors
    feet[2] = (True, world[1] + (0, 40.0, 0))            # and lands 40 mm ahead
    out = []
    for k in range(odo.settle_ticks):
        assert 2 not in odo.anchors
        out += odo.update((2 + k) * TICK, feet, stance=set(range(1, 7)), tilt=tilt)
    assert 2 in odo.anchors and [td.leg for td in out] == [2]
    assert out[0].t_ns == 2 * TICK                       # its time is when it came down
    assert np.allclose(out[0].foot_mm, world[1] + (0, 40.0, 0) + odo.t, atol=1e-9)


def test_a_foot_that_floats_and_lands_again_is_anchored_anew():
    world = np.array([leg_to_robot(g, g.neutral_foot_mm) for g in LEGS])
    tilt = (0.0, 0.0)
    odo, feet = standing_odometry(world)
    before = odo.anchors[3].copy()
    feet[3] = (False, world[2] + (0, 0, 0.4))            # its switch opens: it floats
    odo.update(TICK, feet, stance=set(range(1, 7)), tilt=tilt)
    assert 3 in odo.anchors                              # held: it stands in the plan
    feet[3] = (True, world[2] + (0, -2.0, -0.35))        # down again, 2 mm back, lower
    n = odo.touchdowns
    for k in range(odo.settle_ticks + 1):
        odo.update((2 + k) * TICK, feet, stance=set(range(1, 7)), tilt=tilt)
    assert odo.touchdowns == n + 1
    assert odo.anchors[3] - before == pytest.approx(np.array([0.0, -2.0, -0.35]) , abs=1e-9)


def test_a_calibration_not_had_within_the_wait_is_never_had_later(tmp_path, monkeypatch):
    """The walk waits at most 2 s for the IMU's calibration (docs/imu.md). Without it, the
    run goes on with no attitude: standing still later, away from the start, the master
    does not calibrate (it would take a turned heading for 0 and a slope for level)."""
    from types import SimpleNamespace

    from mrowa.cluster.master_node import build
    from mrowa.cluster.options import RunOptions
    from mrowa.firmware.master import walk
    sc = tmp_path / "s.toml"
    sc.write_text("[[commands]]\nat_s = 0.1\nwalk_mm = 30.0\n")
    unit = build(RunOptions(scenario_path=str(sc)))
    feed = SimpleNamespace(fitted=True, reading=None)
    unit.imu = feed
    level = np.eye(3)
    # the feet never all report down: no reading counts towards the calibration
    waited = []
    for k in range(5, 200):
        feed.reading = reading(k * TICK - 1_000_000, level)
        waited.append(unit._attitude_tick(k * TICK))
    first_go = waited.index(False)
    assert all(waited[:first_go]) and not any(waited[first_go:])
    # walking from 0.1 s + 2 s (the wait's bound), give or take a gait tick
    assert (5 + first_go) * TICK == pytest.approx(2_100_000_000, abs=TICK)
    # later the robot stands on all six feet, a command due: still no calibration
    monkeypatch.setattr(unit, "_standing_up", lambda: (0.0, 0.0, 1.0))
    unit.planner.pending.append(walk.Command(200 * TICK, walk.WALK, distance_mm=30.0, direction_deg=0.0))
    for k in range(200, 400):
        feed.reading = reading(k * TICK - 1_000_000, level)
        assert unit._attitude_tick(k * TICK) is False
    assert not unit.attitude.valid and unit.attitude_rpy() is None
