"""The world steps: torques in, joint states and contacts out, every quantum; it stands,
it is deterministic, and its ground truth is what the model says."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa.errors import InputError
from mrowa.plant import model as M
from mrowa.plant import terrain as T
from mrowa.plant.mechanics import LegDrive, LegMechanicalState
from mrowa.plant.world import GroundTruthLog, InitialPose, World

FLAT = T.flat(10.0, 600.0)
KP_NM_RAD, KD_NM_S_RAD = 5.0, 0.2     # the test's own joint-space PD, not the firmware's


def _pd(world, q_ref, q, qd):
    return KP_NM_RAD * (q_ref - q) - KD_NM_S_RAD * qd


def test_quantum_must_be_whole_timesteps():
    with pytest.raises(InputError, match="quantum_ns"):
        World(terrain=FLAT, quantum_ns=1_500_000)
    with pytest.raises(InputError, match="quantum_ns"):
        World(terrain=FLAT, quantum_ns=0)
    with pytest.raises(InputError, match="timestep_ns"):
        World(terrain=FLAT, timestep_ns=5_000_000)     # beyond half the contact time constant
    w = World(terrain=FLAT, quantum_ns=2_000_000, timestep_ns=500_000)
    assert w.substeps == 4 and w.model.opt.timestep == 5e-4


def test_reset_puts_the_neutral_feet_on_the_ground():
    w = World(terrain=FLAT)
    states = w.reset(settle_ns=0)
    gt = w.ground_truth()
    r = w.params.foot_radius_mm
    np.testing.assert_allclose(gt.foot_position_mm[:, 2], r, atol=1e-9)
    np.testing.assert_allclose(gt.body_position_mm, [0.0, 0.0, 100.0 + r], atol=1e-9)
    for s, q in zip(states, w.neutral_q_rad):
        assert isinstance(s, LegMechanicalState)
        np.testing.assert_array_equal(s.q_rad, q)
        np.testing.assert_array_equal(s.qd_rad_s, 0.0)


def test_settled_robot_stands_on_six_feet_sharing_its_weight():
    w = World(terrain=FLAT)
    states = w.reset()                       # settles 0.3 s with held joints
    assert w.t_ns == 0
    assert all(s.foot_contact for s in states)
    gt = w.ground_truth()
    weight_n = w.params.total_mass_kg * M.GRAVITY_M_S2
    assert gt.foot_force_n.sum() == pytest.approx(weight_n, rel=0.02)
    assert np.all(gt.foot_force_n > weight_n / 6 * 0.8)
    # contacts are stiff: the feet sink well under a millimetre
    assert np.all(gt.foot_position_mm[:, 2] > w.params.foot_radius_mm - 0.5)
    assert not gt.body_on_ground
    np.testing.assert_allclose(gt.body_rpy_rad, 0.0, atol=1e-6)


def test_reset_honours_position_and_heading():
    w = World(terrain=FLAT)
    w.reset(InitialPose(x_mm=100.0, y_mm=-50.0, yaw_deg=90.0), settle_ns=0)
    gt = w.ground_truth()
    np.testing.assert_allclose(gt.body_position_mm[:2], [100.0, -50.0], atol=1e-9)
    assert gt.body_rpy_rad[2] == pytest.approx(math.pi / 2)
    # yaw 90°: the body's +Y (legs 1 and 4 forward) points along world −X
    assert gt.foot_position_mm[0, 0] < 100.0 - 100.0 and gt.foot_position_mm[3, 0] < 100.0 - 100.0


def test_reset_off_the_terrain_is_an_input_error():
    w = World(terrain=FLAT)
    with pytest.raises(InputError, match="initial_pose.*does not fit"):
        w.reset(InitialPose(x_mm=550.0), settle_ns=0)
    with pytest.raises(InputError, match="settle_ns"):
        w.reset(settle_ns=1_500_000.0)
    with pytest.raises(InputError, match="settle_ns"):
        w.reset(settle_ns=1_500)


def test_initial_pose_from_a_scenario_table():
    from mrowa.config import Where
    assert InitialPose.from_table({"y_mm": 100, "yaw_deg": 90.0}, Where("s.toml", "initial_pose")) \
        == InitialPose(0.0, 100.0, 90.0)
    with pytest.raises(InputError, match="s.toml: key 'initial_pose.z_mm': unknown key"):
        InitialPose.from_table({"z_mm": 1.0}, Where("s.toml", "initial_pose"))
    with pytest.raises(InputError, match="key 'initial_pose.yaw_deg'"):
        InitialPose.from_table({"yaw_deg": "north"}, Where("s.toml", "initial_pose"))


def test_pd_stands_for_two_seconds_with_a_steady_body():
    w = World(terrain=FLAT)
    q, qd, contact = (a.copy() for a in w.step_arrays(np.zeros((6, 3))))
    w.reset()
    q_ref = w.neutral_q_rad
    z0 = w.ground_truth().body_position_mm[2]
    heights = []
    for k in range(2000):
        q, qd, contact = w.step_arrays(_pd(w, q_ref, q, qd))
        assert contact.all(), f"a foot left the ground at {w.t_ns} ns"
        if k % 50 == 0:
            gt = w.ground_truth()
            heights.append(gt.body_position_mm[2])
            assert not gt.body_on_ground
            assert abs(gt.body_rpy_rad[0]) < 1e-3 and abs(gt.body_rpy_rad[1]) < 1e-3
            assert gt.stability_margin_mm > 50.0
    assert w.t_ns == 2_000_000_000
    # the PD's steady-state error lets it sag a fraction of a millimetre, no more
    assert max(abs(h - z0) for h in heights) < 1.0
    assert abs(heights[-1] - heights[-10]) < 0.1


def test_zero_torques_the_springs_and_gear_friction_carry_part_of_the_weight():
    """Unpowered, the robot sags a few mm but stands for 2 s: the femur springs and the
    gears' friction hold it; without springs and friction it sinks onto its joint limits."""
    def sag_mm(params):
        w = World(terrain=FLAT, model_params=params)
        w.reset()
        z0 = w.ground_truth().body_position_mm[2]
        for _ in range(2000):
            w.step_arrays(np.zeros((6, 3)))
        gt = w.ground_truth()
        assert not gt.body_on_ground
        return z0 - gt.body_position_mm[2]

    with_springs = sag_mm(M.load_params())
    without = sag_mm(M.load_params({"spring": {"femur_stiffness_nm_rad": 0.0},
                                    "drive": {"friction_nm": 0.0}}))
    assert 0.5 < with_springs < 15.0        # ~7 mm (docs/world.md)
    assert without > 60.0                   # ~89 mm: the femurs on their 75° stops


def test_a_lifted_leg_loses_its_contact_and_the_margin_follows():
    w = World(terrain=FLAT)
    w.reset()
    q, qd = w._q, w._qd
    six = w.static_stability_margin_mm()
    assert six == pytest.approx(110.0, abs=0.5)       # COM to the front edge, legs 1-4
    q_ref = w.neutral_q_rad.copy()
    q_ref[0, 1] += 0.4                      # leg 1 (front corner, −X side) lifts its foot
    for _ in range(300):
        q, qd, contact = w.step_arrays(_pd(w, q_ref, q, qd))
    assert contact.tolist() == [False, True, True, True, True, True]
    gt = w.ground_truth()
    assert gt.foot_position_mm[0, 2] > w.params.foot_radius_mm + 20.0
    # five feet: the hull's new edge runs from leg 2's foot to leg 4's
    a, b, p = gt.foot_position_mm[1, :2], gt.foot_position_mm[3, :2], gt.com_mm[:2]
    ab = b - a
    expect = (ab[0] * (p[1] - a[1]) - ab[1] * (p[0] - a[0])) / np.hypot(*ab)
    assert gt.stability_margin_mm == pytest.approx(abs(expect), abs=1e-9)
    assert 40.0 < gt.stability_margin_mm < six
    assert w.static_stability_margin_mm() == gt.stability_margin_mm


def test_with_every_foot_lifted_the_body_lands_on_its_plate():
    w = World(terrain=FLAT)
    w.reset()
    q, qd = w._q, w._qd
    q_ref = w.neutral_q_rad.copy()
    q_ref[:, 1] = np.radians(70.0)          # every femur up: no leg reaches the ground
    for _ in range(800):
        q, qd, contact = w.step_arrays(_pd(w, q_ref, q, qd))
    gt = w.ground_truth()
    assert gt.body_on_ground
    assert not contact.any() and gt.stability_margin_mm == -np.inf
    # resting on the plate: its underside is on the floor
    assert gt.body_position_mm[2] == pytest.approx(w.params.plate_thickness_mm / 2, abs=0.5)


def test_step_wrapper_and_fast_path_agree():
    a, b = World(terrain=FLAT), World(terrain=FLAT)
    rng = np.random.default_rng(1)
    for _ in range(50):
        tau = rng.uniform(-0.3, 0.3, (6, 3))
        states = a.step([LegDrive(torque_nm=t) for t in tau])
        q, qd, c = b.step_arrays(tau)
        np.testing.assert_array_equal(np.array([s.q_rad for s in states]), q)
        np.testing.assert_array_equal(np.array([s.qd_rad_s for s in states]), qd)
        assert [s.foot_contact for s in states] == c.tolist()


def test_bad_torques_are_refused():
    w = World(terrain=FLAT)
    with pytest.raises(ValueError, match="shape"):
        w.step_arrays(np.zeros(18))
    bad = np.zeros((6, 3))
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="leg 5"):
        w.step_arrays(bad)
    with pytest.raises(ValueError, match="6 LegDrives"):
        w.step([LegDrive(np.zeros(3))] * 5)


def test_a_diverging_simulation_is_an_error_not_a_silent_reset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)             # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    w = World(terrain=FLAT)
    w.data.qvel[10] = np.inf
    with pytest.raises(RuntimeError, match="diverged.*BADQVEL"):
        w.step_arrays(np.zeros((6, 3)))


def _run(world, torques, every=1):
    log = []
    for k, tau in enumerate(torques):
        world.step_arrays(tau)
        if every and k % every == 0:
            log.append(world.ground_truth())
    return world.state_digest_bytes(), log


def test_same_torques_give_bit_identical_worlds_and_truth_reading_does_not_disturb():
    rng = np.random.default_rng(7)
    torques = rng.uniform(-0.5, 0.5, (400, 6, 3))
    a, b, c = World(terrain=FLAT), World(terrain=FLAT), World(terrain=FLAT)
    for w in (a, b, c):
        w.reset()
    da, _ = _run(a, torques)
    db, _ = _run(b, torques)
    dc, _ = _run(c, torques, every=0)        # never reads the ground truth
    assert da == db == dc
    assert np.array_equal(a.data.qpos, b.data.qpos)
    other = torques.copy()
    other[200, 3, 2] += 1e-9                 # one torque, one nano-N·m apart
    dd, _ = _run(World(terrain=FLAT), other)
    assert dd != da


def test_the_digest_is_the_same_in_another_process():
    import hashlib
    import subprocess
    import sys
    code = (
        "import hashlib, numpy as np\n"
        "from mrowa.plant import terrain as T\n"
        "from mrowa.plant.world import World\n"
        "w = World(terrain=T.flat(10.0, 600.0)); w.reset()\n"
        "rng = np.random.default_rng(11)\n"
        "for tau in rng.uniform(-0.5, 0.5, (300, 6, 3)): w.step_arrays(tau)\n"
        "print(hashlib.sha256(w.state_digest_bytes()).hexdigest())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         timeout=600)
    w = World(terrain=FLAT)
    w.reset()
    for tau in np.random.default_rng(11).uniform(-0.5, 0.5, (300, 6, 3)):
        w.step_arrays(tau)
    assert out.stdout.strip() == hashlib.sha256(w.state_digest_bytes()).hexdigest()


def test_a_long_quantum_is_its_timesteps_back_to_back():
    rng = np.random.default_rng(3)
    torques = rng.uniform(-0.3, 0.3, (100, 6, 3))
    short = World(terrain=FLAT, quantum_ns=1_000_000)
    long_ = World(terrain=FLAT, quantum_ns=2_000_000)
    for tau in torques:
        short.step_arrays(tau)
        short.step_arrays(tau)
        long_.step_arrays(tau)
    assert short.t_ns == long_.t_ns == 200_000_000
    assert short.state_digest_bytes() == long_.state_digest_bytes()


def test_ground_truth_log_collects_arrays(tmp_path):
    w = World(terrain=FLAT)
    log = GroundTruthLog()
    for _ in range(5):
        w.step_arrays(np.zeros((6, 3)))
        log.append(w.ground_truth())
    arr = log.as_arrays()
    assert arr["t_ns"].tolist() == [1_000_000 * k for k in range(1, 6)]
    assert arr["foot_position_mm"].shape == (5, 6, 3)
    assert arr["foot_contact"].dtype == bool
    log.save_npz(str(tmp_path / "truth.npz"), terrain=w.terrain)
    back = np.load(tmp_path / "truth.npz")
    assert back["terrain_height_mm"].shape == w.terrain.shape
    assert isinstance(log.records[0].as_json()["body_rpy_deg"], list)


def test_reset_across_the_step_puts_no_foot_into_the_ground_and_settles_stable():
    t = T.default()
    w = World(terrain=t)
    w.reset(InitialPose(y_mm=550.0), settle_ns=0)    # front feet on the step, the rest below
    gt = w.ground_truth()
    np.testing.assert_array_equal(gt.ground_under_feet_mm, [20.0, 0.0, 0.0, 20.0, 0.0, 0.0])
    clearance = gt.foot_position_mm[:, 2] - w.params.foot_radius_mm - gt.ground_under_feet_mm
    np.testing.assert_allclose(clearance, [0.0, 20.0, 20.0, 0.0, 20.0, 20.0], atol=1e-9)
    w.reset(InitialPose(y_mm=550.0))
    gt = w.ground_truth()
    # rigidly held legs: it tips back onto its front and rear feet, nose up
    assert gt.foot_contact.tolist() == [True, False, True, True, False, True]
    assert gt.stability_margin_mm > 50.0
    assert 3.0 < math.degrees(gt.body_rpy_rad[1]) < 8.0 and not gt.body_on_ground


_COURSE = World()


@settings(max_examples=40, deadline=None)
@given(st.floats(-300.0, 300.0), st.floats(-150.0, 2300.0), st.floats(-180.0, 180.0))
def test_reset_anywhere_on_the_course_touches_down_without_penetrating(x, y, yaw):
    _COURSE.reset(InitialPose(x, y, yaw), settle_ns=0)
    gt = _COURSE.ground_truth()
    clearance = gt.foot_position_mm[:, 2] - _COURSE.params.foot_radius_mm - gt.ground_under_feet_mm
    assert clearance.min() == pytest.approx(0.0, abs=1e-9)
    assert gt.body_rpy_rad[2] == pytest.approx(math.radians(yaw), abs=1e-9) or \
        abs(abs(yaw) - 180.0) < 1e-6
    np.testing.assert_allclose(gt.body_position_mm[:2], [x, y], atol=1e-9)
