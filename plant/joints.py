"""The leg's side of its joints in windowed coupling (docs/node-link.md): the gearbox
the leg's motors turn, integrated by the leg node itself between the world's exchanges.

Per joint, at the output of the gearbox (SI):

    (J_gear + J_load) · dω/dt = τ_motor − b·ω − friction + τ_load(t)

J_gear is the reflected rotor inertia (the world's joint armature), b the gear's viscous
loss and the friction its Coulomb friction (the world's damping and frictionloss: one
gearbox, the same [drive] table). Everything else the robot does to the joint — the
links' inertia, gravity, the support spring, the feet's contacts, the body's motion —
comes from the world as the load: an inertia J_load and a torque τ_load(t) = τ0 + τ'·(t − t0)
over the window (the coupling rule, docs/node-link.md).

One step per quantum, semi-implicit as MuJoCo's implicitfast steps the world: the
damping implicit, then the friction as a hard Coulomb constraint (the joint sticks when
what drives it is within the friction), then the angle from the new velocity. Driven
with the world's own load every timestep, this reproduces the world's joint motion
(tests/test_leg_joints.py). J_load = inf is a clamped joint: it keeps its velocity.
"""

from __future__ import annotations

import math

JOINTS = 3


class LegJoints:
    __slots__ = ("gear_inertia", "damping", "friction", "q", "qd", "_inertia", "_load",
                 "_rate", "_t0_ns")

    def __init__(self, gear_inertia_kg_m2: float, damping_nm_s_rad: float, friction_nm: float):
        for name, v in (("gear_inertia_kg_m2", gear_inertia_kg_m2),
                        ("damping_nm_s_rad", damping_nm_s_rad), ("friction_nm", friction_nm)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")
        self.gear_inertia = gear_inertia_kg_m2
        self.damping = damping_nm_s_rad
        self.friction = friction_nm
        self.q = [0.0] * JOINTS
        self.qd = [0.0] * JOINTS
        self._inertia = [math.inf] * JOINTS
        self._load = [0.0] * JOINTS
        self._rate = [0.0] * JOINTS
        self._t0_ns = 0

    @classmethod
    def from_model(cls, params) -> "LegJoints":
        """From plant.model.ModelParams: the gearbox the world's joints have."""
        return cls(params.armature_kg_m2, params.gear_damping_nm_s_rad, params.gear_friction_nm)

    def start(self, t0_ns: int, q, qd, load_inertia, load_nm, load_rate_nm_s) -> None:
        """A window begins at t0_ns from the world's joint state, with its load."""
        self._t0_ns = t0_ns
        for j in range(JOINTS):
            self.q[j] = float(q[j])
            self.qd[j] = float(qd[j])
            li = float(load_inertia[j])
            if not li >= 0.0:                       # NaN or negative: not an inertia
                raise ValueError(f"joint {j + 1}: load inertia {li!r} kg·m² (must be >= 0)")
            self._inertia[j] = self.gear_inertia + li
            self._load[j] = float(load_nm[j])
            self._rate[j] = float(load_rate_nm_s[j])

    def step(self, torque_nm, t_ns: int, dt_ns: int) -> None:
        """Integrate over [t_ns, t_ns + dt_ns) with the motors' mean torques then."""
        h = dt_ns * 1e-9
        since = (t_ns - self._t0_ns) * 1e-9
        b = self.damping
        for j in range(JOINTS):
            inertia = self._inertia[j]
            if inertia == math.inf:                 # clamped: nothing moves it
                self.q[j] += h * self.qd[j]
                continue
            v = self.qd[j]
            m = inertia + h * b
            drive = float(torque_nm[j]) + self._load[j] + self._rate[j] * since - b * v
            free = v + h * drive / m               # the velocity without the friction
            grip = h * self.friction / m            # what the friction can take off it
            if free > grip:
                v = free - grip
            elif free < -grip:
                v = free + grip
            else:
                v = 0.0                             # stuck
            self.qd[j] = v
            self.q[j] += h * v
