"""The test stand: one leg alone, its body clamped (DESIGN §6). The femur-tibia plane
is simulated in pymunk (links with mass, gravity, the seed's support spring, hard stops,
a ground block the foot presses on, the foot switch from the contact force); the coxa
is a 1-DOF rotating inertia with friction. It offers a leg node what the world will:

    state = stand.advance(t_end_ns, drive)    # joint torques in, LegMechanicalState out

Units SI (m, kg, s, rad, N·m) inside; the pymunk plane is x = radial outward from the
coxa axis, y = up; the q2 axis sits at the origin. Angles follow the seed's DH
convention: femur angle = q2 (positive lifts the foot), tibia angle = q2 + q3.

Each motor is geared to its link through the gearbox's stiffness: the rotor (its
inertia reflected, J_rotor·N², with the gear's Coulomb friction) is its own 1-DOF
state, and a torsional spring-damper (stiff: 1° ≈ 1 N·m) carries the torque to the
links. This is how a reflected inertia on the *relative* knee angle enters a
maximal-coordinates engine such as pymunk, whose joints cannot carry one; the
encoder, behind the servo, reads the link. docs/leg-node.md "Test stand".
"""

from __future__ import annotations

import operator

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from mrowa.firmware.kinematics import LegGeometry

from .mechanics import LegDrive, LegMechanicalState
from .motor import MotorParams

FOOT_TYPE = 1
GROUND_TYPE = 2


@dataclass(frozen=True)
class StandParams:
    femur_mass_kg: float = 0.075        # ASSUMED: plexi link + the knee's MG995 (55 g)
    femur_com_fraction: float = 0.6     # CoM along d2 from the q2 axis (servo at the knee)
    tibia_mass_kg: float = 0.030        # ASSUMED: plexi link + foot switch
    tibia_com_fraction: float = 0.5
    coxa_link_inertia_kgm2: float = 1.2e-3   # the leg about the vertical axis, neutral pose
    foot_radius_m: float = 0.005
    gravity_m_s2: float = 9.81
    # the seed's support spring: a torsion spring body-femur pressing the foot down
    spring_nm_per_rad: float = 0.12     # ASSUMED: ~30 % of a stance load, docs
    spring_rest_deg: float = -60.0      # ASSUMED: torque -k(q2 - rest) < 0: presses the foot down
    gear_stiffness_nm_per_rad: float = 60.0   # ASSUMED gearbox + horn compliance
    gear_damping_nms_per_rad: float = 0.08   # ASSUMED: ζ ≈ 0.3 for the link against the rotor
    hard_stop_margin_deg: float = 5.0   # mechanical stops this far outside the joint ranges
    ground_z_mm: float | None = None    # top of the ground block in O_i (mm); None: no block
    ground_friction: float = 0.8
    switch_force_n: float = 0.3         # the foot switch closes above this contact force
    substep_ns: int = 250_000

    def __post_init__(self):
        for name in ("femur_mass_kg", "tibia_mass_kg", "coxa_link_inertia_kgm2", "foot_radius_m",
                     "gear_stiffness_nm_per_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"stand {name}: must be a finite number > 0, got {v!r}")
        if not (isinstance(self.substep_ns, int) and 10_000 <= self.substep_ns <= 2_000_000):
            raise ValueError(f"stand substep_ns: must be an integer 10000..2000000, got {self.substep_ns!r}")


class _Rotor:
    """A motor's rotor reflected to the joint: J = J_rotor·N², Coulomb gear friction."""

    __slots__ = ("j", "friction", "angle", "omega")

    def __init__(self, inertia: float, friction: float, angle: float):
        self.j = inertia
        self.friction = friction
        self.angle = angle
        self.omega = 0.0

    def step(self, torque: float, dt: float) -> None:
        w = self.omega + dt * torque / self.j
        dw = self.friction * dt / self.j       # what friction can take in one step
        if -dw <= w <= dw:
            w = 0.0                            # it sticks
        elif w > 0.0:
            w -= dw
        else:
            w += dw
        self.omega = w
        self.angle += w * dt


class TestStand:
    __test__ = False        # not a pytest class

    def __init__(self, geom: LegGeometry, motor: MotorParams | None = None,
                 params: StandParams | None = None, q0_rad=None):
        self.geom = geom
        self.motor = motor or MotorParams()
        self.p = p = params or StandParams()
        q0 = [float(v) for v in (q0_rad if q0_rad is not None else (0.0, 0.0, -math.pi / 2))]
        self.t_ns = 0
        self.d2 = geom.d2_mm / 1000.0
        self.d3 = geom.d3_mm / 1000.0
        j_refl = self.motor.reflected_inertia_kgm2
        fr = self.motor.friction_nm
        self.coxa = _Rotor(j_refl + p.coxa_link_inertia_kgm2, fr, q0[0])
        self.rotor2 = _Rotor(j_refl, fr, q0[1])
        self.rotor3 = _Rotor(j_refl, fr, q0[2])
        self.dt = p.substep_ns * 1e-9
        self.spring_k = p.spring_nm_per_rad
        self.spring_rest = math.radians(p.spring_rest_deg)
        self.kg = p.gear_stiffness_nm_per_rad
        self.cg = p.gear_damping_nms_per_rad

        s = self.space = pymunk.Space()
        s.gravity = (0.0, -p.gravity_m_s2)
        s.collision_slop = 1e-4            # 0.1 mm: the default 0.1 would be 10 cm here
        s.collision_persistence = 1        # contact forces read from total_impulse/dt
        s.iterations = 20
        static = s.static_body

        d2, d3 = self.d2, self.d3
        # femur: origin at the q2 axis, pointing along +x at angle 0
        mf = p.femur_mass_kg
        self.femur = femur = pymunk.Body(mf, mf * d2 * d2 / 12.0)
        femur.center_of_gravity = (p.femur_com_fraction * d2, 0.0)
        femur.angle = q0[1]             # angle first: setting it turns the body about its CoG
        femur.position = (0.0, 0.0)
        fshape = pymunk.Segment(femur, (0.0, 0.0), (d2, 0.0), 0.004)
        fshape.filter = pymunk.ShapeFilter(group=1)
        # tibia: origin at the knee
        mt = p.tibia_mass_kg
        self.tibia = tibia = pymunk.Body(mt, mt * d3 * d3 / 12.0)
        tibia.center_of_gravity = (p.tibia_com_fraction * d3, 0.0)
        tibia.angle = q0[1] + q0[2]
        tibia.position = (d2 * math.cos(q0[1]), d2 * math.sin(q0[1]))
        tshape = pymunk.Segment(tibia, (0.0, 0.0), (d3, 0.0), 0.004)
        tshape.filter = pymunk.ShapeFilter(group=1)
        self.foot = foot = pymunk.Circle(tibia, p.foot_radius_m, (d3, 0.0))
        foot.filter = pymunk.ShapeFilter(group=1)
        foot.collision_type = FOOT_TYPE
        foot.friction = p.ground_friction
        s.add(femur, fshape, tibia, tshape, foot)
        s.add(pymunk.PivotJoint(static, femur, (0.0, 0.0)))
        s.add(pymunk.PivotJoint(femur, tibia, tibia.position))
        m = math.radians(p.hard_stop_margin_deg)
        (lo2, hi2), (lo3, hi3) = geom.joint_ranges_rad[1], geom.joint_ranges_rad[2]
        # RotaryLimitJoint bounds b.angle - a.angle
        s.add(pymunk.RotaryLimitJoint(static, femur, lo2 - m, hi2 + m))
        s.add(pymunk.RotaryLimitJoint(femur, tibia, lo3 - m, hi3 + m))
        self.ground = None
        if p.ground_z_mm is not None:
            self.set_ground(p.ground_z_mm)
        self.contact_force_n = 0.0
        self._torque = (0.0, 0.0, 0.0)
        self._lock = [False, False, False]

    def set_ground(self, top_z_mm: float | None) -> None:
        """Put the ground block's top at top_z_mm (O_i), or take it away (None)."""
        if self.ground is not None:
            self.space.remove(self.ground)
            self.ground = None
        if top_z_mm is None:
            return
        top = top_z_mm / 1000.0
        g = pymunk.Poly(self.space.static_body,
                        [(-0.05, top - 0.05), (0.40, top - 0.05), (0.40, top), (-0.05, top)])
        g.collision_type = GROUND_TYPE
        g.friction = self.p.ground_friction
        self.space.add(g)
        self.ground = g

    # ---- the mechanics interface ----------------------------------------------------
    def state(self) -> LegMechanicalState:
        f, t = self.femur, self.tibia
        q = np.array([self.coxa.angle, f.angle, t.angle - f.angle])
        qd = np.array([self.coxa.omega, f.angular_velocity, t.angular_velocity - f.angular_velocity])
        return LegMechanicalState(q, qd, self.contact_force_n > self.p.switch_force_n)

    def advance(self, t_end_ns: int, drive: LegDrive) -> LegMechanicalState:
        """Apply the joint torques (N·m at each joint, after the gearbox) until t_end_ns."""
        try:
            t_end_ns = operator.index(t_end_ns)
        except TypeError:
            raise ValueError(f"t_end_ns must be an integer (ns), got {t_end_ns!r}") from None
        if t_end_ns <= self.t_ns:
            raise ValueError(f"t_end_ns must be after {self.t_ns}, got {t_end_ns}")
        tau1, tau2, tau3 = (float(v) for v in drive.torque_nm)
        dt = self.dt
        step_ns = self.p.substep_ns
        femur, tibia = self.femur, self.tibia
        r2, r3, coxa = self.rotor2, self.rotor3, self.coxa
        kg, cg = self.kg, self.cg
        ks, rest = self.spring_k, self.spring_rest
        space = self.space
        while self.t_ns < t_end_ns:
            h = min(step_ns, t_end_ns - self.t_ns)
            dt = h * 1e-9
            q2, w2 = femur.angle, femur.angular_velocity
            q3 = tibia.angle - q2
            w3 = tibia.angular_velocity - w2
            c2 = kg * (r2.angle - q2) + cg * (r2.omega - w2)     # gear torque into the links
            c3 = kg * (r3.angle - q3) + cg * (r3.omega - w3)
            spring = -ks * (q2 - rest)
            femur.torque = c2 - c3 + spring
            tibia.torque = c3
            space.step(dt)
            if not self._lock[0]:
                coxa.step(tau1, dt)
            if not self._lock[1]:
                r2.step(tau2 - c2, dt)
            if not self._lock[2]:
                r3.step(tau3 - c3, dt)
            self.t_ns += h
        self.contact_force_n = self._foot_force(dt)
        return self.state()

    def _foot_force(self, dt: float) -> float:
        total = [0.0]

        def add(arb):
            a, b = arb.shapes
            if self.foot in (a, b):
                imp = arb.total_impulse
                total[0] += math.hypot(imp.x, imp.y) / dt
        self.tibia.each_arbiter(add)
        return total[0]

    def lock_joint(self, joint: int, locked: bool = True) -> None:
        """Lock (or free) joint 1..3's motor output, as a stalled or blocked joint:
        the rotor stops; the link stays held through the gear's stiffness."""
        if joint not in (1, 2, 3):
            raise ValueError(f"joint must be 1..3, got {joint!r}")
        self._lock[joint - 1] = locked
        rotor = (self.coxa, self.rotor2, self.rotor3)[joint - 1]
        rotor.omega = 0.0

    def spring_torque_nm(self, q2_rad: float | None = None) -> float:
        """The support spring's torque on the femur joint (negative: presses the foot down)."""
        q2 = self.femur.angle if q2_rad is None else q2_rad
        return -self.spring_k * (q2 - self.spring_rest)

    def foot_position_mm(self) -> tuple[float, float]:
        """The foot centre in the femur-tibia plane: (radial from the coxa axis, z), mm."""
        p = self.tibia.local_to_world((self.d3, 0.0))
        return (p.x * 1000.0 + self.geom.d1_mm, p.y * 1000.0)
