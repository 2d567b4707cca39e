"""The pymunk test stand: an unpowered leg falls, the spring carries what it is set to,
contact toggles the (debounced) foot switch."""

import math

import numpy as np
import pytest

from mrowa import geometry
from mrowa.firmware import kinematics
from mrowa.firmware.leg.commands import MoveFoot
from mrowa.plant.bench import StandRun
from mrowa.plant.board import BoardConfig
from mrowa.plant.mechanics import LegDrive
from mrowa.plant.motor import MotorParams
from mrowa.plant.stand import StandParams, TestStand

LEG = geometry.default().leg(1)
Q0 = kinematics.ik(LEG, LEG.neutral_foot_mm)
MS = 1_000_000


def test_unpowered_leg_falls_to_its_stop():
    """Torque off: the bridges are disabled, nothing holds the femur but the gear
    friction, which the spring and gravity overcome; it falls to the hard stop."""
    run = StandRun(LEG, Q0, stand=StandParams(ground_z_mm=None), torque_on=False)
    tr = run.run(1500)
    q2 = [p[1] for p in tr.position]
    assert all(abs(c[1]) == 0.0 for c in tr.current)              # unpowered
    assert q2[200] < q2[0] - 100                                 # falling: 9 deg in 0.2 s
    lo = LEG.joint_ranges_rad[1][0] - math.radians(StandParams().hard_stop_margin_deg)
    q2_end = run.state.q_rad[1]
    # fallen far, come to rest (the gear friction holds it below the spring's rest
    # angle plus gravity), never through the hard stop
    assert lo - 0.01 <= q2_end < Q0[1] - math.radians(40)
    assert run.state.qd_rad_s[1] == pytest.approx(0.0, abs=1e-3)


def test_unpowered_fall_without_friction_is_gravity_and_spring():
    """No gear friction, no spring: the femur's initial angular acceleration is what
    the torque of gravity over the inertia about the q2 axis gives."""
    motor = MotorParams(friction_nm=0.0)
    p = StandParams(ground_z_mm=None, spring_nm_per_rad=0.0)
    q0 = (0.0, 0.0, -math.pi / 2)              # femur horizontal, tibia hanging down
    st = TestStand(LEG, motor, p, q0)
    st.advance(100 * MS, LegDrive(np.zeros(3)))
    q2 = st.state().q_rad[1]
    d2, d3 = LEG.d2_mm / 1000, LEG.d3_mm / 1000
    mf, mt = p.femur_mass_kg, p.tibia_mass_kg
    torque = 9.81 * (mf * p.femur_com_fraction * d2 + mt * d2)
    inertia = (mf * d2 ** 2 / 12 + mf * (p.femur_com_fraction * d2) ** 2
               + mt * d3 ** 2 / 12 + mt * (d2 ** 2 + (p.tibia_com_fraction * d3) ** 2)
               + motor.reflected_inertia_kgm2)          # the femur's rotor rides along
    expected = -0.5 * torque / inertia * 0.1 ** 2
    assert q2 < 0
    assert q2 == pytest.approx(expected, rel=0.1)      # (the gear's spring rings a little)


def test_spring_carries_the_load_it_is_set_to():
    """Gravity and friction off, the leg held by its PD: the femur motor's mean torque
    balances the support spring, -k·(q2 - rest); with the spring off it is ~0."""
    motor = MotorParams(friction_nm=0.0)
    for k in (0.12, 0.0):
        p = StandParams(ground_z_mm=None, gravity_m_s2=0.0, spring_nm_per_rad=k)
        run = StandRun(LEG, Q0, board=BoardConfig(motor=motor), stand=p)
        tr = run.run(1500)
        torque = motor.k_nm_per_a * np.mean([c[1] for c in tr.current[-500:]])
        spring = run.stand.spring_torque_nm()
        assert spring == pytest.approx(-k * (run.state.q_rad[1] - math.radians(-60.0)))
        assert torque + spring == pytest.approx(0.0, abs=0.01)
        if k:
            assert torque > 0.1                      # the motor lifts against the spring


def test_contact_toggles_the_foot_switch():
    p = StandParams(ground_z_mm=-110.0)
    run = StandRun(LEG, Q0, stand=p)
    run.run(200)
    assert not run.state.foot_contact and not run.node.status().foot_contact
    run.node.command(MoveFoot(100.0, 0.0, -105.2, 300))     # foot bottom 0.2 mm into the block
    tr = run.run(500)
    assert run.stand.contact_force_n > p.switch_force_n
    st = run.node.status()
    assert st.foot_contact and not any(j.overcurrent for j in st.joints)
    first = tr.contact.index(True)
    # the switch chattered for 2 ms; the debounced state changed once
    assert sum(a != b for a, b in zip(tr.contact, tr.contact[1:])) == 1
    run.node.command(MoveFoot(100.0, 0.0, -100.0, 300))
    tr = run.run(500)
    assert not run.node.status().foot_contact
    assert first > 200                                      # only once the foot got there


def test_stand_is_deterministic():
    def go():
        run = StandRun(LEG, Q0, seed=7)
        run.node.command(MoveFoot(120.0, 20.0, -90.0, 300))
        tr = run.run(400)
        return tr.position, tr.current, run.state.q_rad.tolist()
    assert go() == go()


def test_coxa_is_a_rotating_inertia_with_friction():
    """A constant torque: below the gear friction nothing moves; above it the coxa
    accelerates at (τ - friction) / (J_rotor·N² + J_leg)."""
    motor = MotorParams()
    p = StandParams()
    st = TestStand(LEG, motor, p, Q0)
    st.advance(100 * MS, LegDrive(np.array([0.9 * motor.friction_nm, 0.0, 0.0])))
    assert st.state().q_rad[0] == 0.0
    tau = 0.3
    st.advance(200 * MS, LegDrive(np.array([tau, 0.0, 0.0])))
    j = motor.reflected_inertia_kgm2 + p.coxa_link_inertia_kgm2
    assert st.state().qd_rad_s[0] == pytest.approx((tau - motor.friction_nm) / j * 0.1, rel=1e-3)
