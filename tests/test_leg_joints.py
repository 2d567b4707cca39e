"""The leg's own joints in windowed coupling (plant/joints.py) against the world's
(plant/world.py): the load the world reports is what makes them agree, and the foot
switch rule follows the foot's predicted clearance."""

import math

import mujoco
import numpy as np
import pytest

from mrowa.plant import model
from mrowa.plant.joints import OPEN_M, LegJoints
from mrowa.plant.world import World

MS = 1_000_000


@pytest.fixture(scope="module")
def world():
    w = World()
    w.reset()
    return w


def test_driven_with_the_worlds_own_load_the_leg_reproduces_the_worlds_joints(world):
    """Each timestep: the same torques on both sides, the world's load of that step in;
    the leg's joint velocities after the step are the world's (MuJoCo integrates the
    whole robot and its constraints together, the leg one joint at a time: they agree to
    3e-4 rad/s, measured 1.1e-4, against velocity steps of up to 0.1 rad/s)."""
    rng = np.random.default_rng(4)
    legs = [LegJoints.from_model(world.params) for _ in range(6)]
    worst = biggest = 0.0
    torque = np.zeros((6, 3))
    for k in range(300):
        torque = 0.9 * torque + rng.normal(0.0, 0.05, (6, 3))
        q, qd, _ = world.current_arrays()
        q0, qd0 = q.copy(), qd.copy()
        world.step_arrays(torque)
        # MuJoCo's forces of the step just taken (from its start)
        inertia, load = world.joint_load()
        for i, leg in enumerate(legs):
            leg.start(world.t_ns - MS, q0[i], qd0[i], inertia[i], load[i], (0.0,) * 3)
            leg.step(torque[i], world.t_ns - MS, MS)
            worst = max(worst, float(np.max(np.abs(np.array(leg.qd) - world.current_arrays()[1][i]))))
        biggest = max(biggest, float(np.max(np.abs(world.current_arrays()[1] - qd0))))
    assert worst < 3e-4 and biggest > 0.05, (worst, biggest)


def test_the_worlds_gear_friction_is_mujocos_default_softness(world):
    """plant/joints.py copies MuJoCo's frictionloss softness at its defaults."""
    from mrowa.plant import joints
    m = world.model
    assert np.allclose(m.dof_solref[6:], [0.02, 1.0])
    assert np.allclose(m.dof_solimp[6:, :2], [joints.FRICTION_IMPEDANCE, 0.95])


def test_the_world_reports_the_armature_apart_from_the_links_inertia(world):
    inertia, _ = world.joint_load()
    p = model.load_params()
    diag = world.data.M[world.model.M_rowadr + world.model.M_rownnz - 1][6:].reshape(6, 3)
    assert np.allclose(inertia + p.armature_kg_m2, diag)
    assert (inertia > 0).all() and (inertia < p.armature_kg_m2).all()   # the gear dominates


def test_the_foot_clearance_and_its_gradient_are_the_geometry_s():
    w = World()
    w.reset()
    h, grad, body = w.foot_clearance()
    assert np.all(np.abs(h) < 1e-4)                      # standing: the feet on the ground
    assert np.all(np.abs(body) < 1e-2)                   # and the body nearly still
    eps = 1e-6
    for i in range(6):
        for j in range(3):
            d = w.data
            saved = d.qpos.copy()
            d.qpos[7 + 3 * i + j] += eps
            h2, _, _ = w.foot_clearance()
            d.qpos[:] = saved
            assert (h2[i] - h[i]) / eps == pytest.approx(grad[i, j], abs=1e-4)
    mujoco.mj_kinematics(w.model, w.data)


def test_a_clamped_joint_does_not_move_whatever_drives_it():
    leg = LegJoints(4e-3, 0.005, 0.138)
    leg.start(0, (0.1, 0.2, 0.3), (0.0, 0.0, 0.0), (math.inf,) * 3, (5.0,) * 3, (1.0,) * 3)
    for k in range(10):
        leg.step((3.0, -3.0, 1.0), k * MS, MS)
    assert leg.q == [0.1, 0.2, 0.3] and leg.qd == [0.0, 0.0, 0.0]


def test_friction_all_but_holds_a_joint_until_the_drive_exceeds_it():
    from mrowa.plant.joints import FRICTION_IMPEDANCE
    leg = LegJoints(4e-3, 0.005, 0.138)
    leg.start(0, (0.0,) * 3, (0.0,) * 3, (1e-3,) * 3, (0.0,) * 3, (0.0,) * 3)
    leg.step((0.13, -0.13, 0.0), 0, MS)
    # within the friction the soft constraint takes 90 % of the drive: a creep
    assert leg.qd[0] == pytest.approx(1e-3 * 0.13 * (1 - FRICTION_IMPEDANCE) / (5e-3 + 5e-6))
    assert leg.qd[1] == -leg.qd[0] and leg.qd[2] == 0.0
    leg.start(0, (0.0,) * 3, (0.0,) * 3, (1e-3,) * 3, (0.0,) * 3, (0.0,) * 3)
    leg.step((0.2, -0.2, 0.0), 0, MS)
    # beyond it, the Coulomb friction: (0.2 - 0.138) N·m over 5e-3 kg·m² for 1 ms
    assert leg.qd[0] == pytest.approx(1e-3 * 0.062 / (5e-3 + 1e-3 * 0.005))


def test_a_load_that_changes_over_the_window_is_followed():
    a, b = LegJoints(4e-3, 0.0, 0.0), LegJoints(4e-3, 0.0, 0.0)
    a.start(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.1,) * 3, (0.0,) * 3)
    b.start(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.1,) * 3, (10.0,) * 3)     # +10 N·m/s
    for k in range(10):
        a.step((0.0,) * 3, k * MS, MS)
        b.step((0.0,) * 3, k * MS, MS)
    # the ramp adds 10 N·m/s × Σ k ms over the steps' starts: 0.45 mN·s, over 4e-3 kg·m²
    assert b.qd[0] - a.qd[0] == pytest.approx(10.0 * 45e-6 / 4e-3)


def test_the_foot_switch_follows_the_predicted_clearance():
    leg = LegJoints(4e-3, 0.0, 0.0)
    # 1 mm up, the femur lowers the foot by 70 mm/rad: closes once 1/70 rad down
    leg.start(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
              contact=False, clearance_m=1e-3, clearance_per_rad=(0.0, 0.07, 0.0))
    leg.q[1] = -0.0142
    assert not leg.contact()
    leg.q[1] = -0.0144
    assert leg.contact()
    # standing: it opens only once the foot is OPEN_M above where it stood
    leg.start(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
              contact=True, clearance_m=-5e-6, clearance_per_rad=(0.0, 0.07, 0.0))
    leg.q[1] = OPEN_M / 0.07 * 0.99
    assert leg.contact()
    leg.q[1] = OPEN_M / 0.07 * 1.02
    assert not leg.contact()
    # the body's own motion moves the foot too: rising at 0.1 m/s, open after 5 ms
    leg.start(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3,
              contact=True, clearance_m=0.0, clearance_per_rad=(0.0, 0.07, 0.0),
              clearance_rate_m_s=0.1)
    states = []
    for k in range(8):
        leg.step((0.0,) * 3, k * MS, MS)
        states.append(leg.contact())
    assert states == [True] * 5 + [False] * 3       # past 0.5 mm after the 6th ms


@pytest.mark.parametrize("kw, field", [({"load_inertia": (math.nan, 0.0, 0.0)}, "load inertia"),
                                       ({"load_inertia": (-1.0, 0.0, 0.0)}, "load inertia"),
                                       ({"q": (0.0, math.nan, 0.0)}, "joint 2: angle"),
                                       ({"qd": (0.0, 0.0, math.inf)}, "joint 3: velocity"),
                                       ({"load": (math.nan, 0.0, 0.0)}, "joint 1: load torque"),
                                       ({"rate": (0.0, -math.inf, 0.0)}, "joint 2: load rate"),
                                       ({"clearance_m": math.inf}, "foot clearance")])
def test_bad_window_inputs_are_refused_naming_them(kw, field):
    args = {"q": (0.0,) * 3, "qd": (0.0,) * 3, "load_inertia": (0.0,) * 3, "load": (0.0,) * 3,
            "rate": (0.0,) * 3, **kw}
    leg = LegJoints(4e-3, 0.0, 0.0)
    with pytest.raises(ValueError, match=field):
        leg.start(0, args["q"], args["qd"], args["load_inertia"], args["load"], args["rate"],
                  clearance_m=kw.get("clearance_m", 0.0))


def test_a_gear_without_friction_runs_windowed(tmp_path):
    """[model.drive] friction_nm = 0: MuJoCo makes no friction rows, and the load is
    everything but the motor and the damping."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    sc = tmp_path / "frictionless.toml"
    sc.write_text("[scenario]\nduration_s = 0.5\n[model.drive]\nfriction_nm = 0.0\n")
    r = inprocess.run(RunOptions(scenario_path=str(sc)))
    assert r["coupling"] == "windowed" and r["problems"] == [] and r["falls"] == 0
