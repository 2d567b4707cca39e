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

One step per quantum, as MuJoCo's implicitfast steps the world: the friction as MuJoCo's
soft frictionloss constraint (within the friction it takes a share d of what would
accelerate the joint and damps it at rate B, so a "stuck" joint creeps; beyond, it is the
Coulomb friction), the damping implicit, then the angle from the new velocity. Driven
with the world's own load every timestep this reproduces the world's joint velocities to
1e-4 rad/s; a hard Coulomb stick would be 0.07 rad/s off (tests/test_leg_joints.py).
J_load = inf is a clamped joint: it keeps its velocity.

The foot switch follows the same motion: the world gives the foot's clearance above the
ground h0, its gradient in the leg's joints and its rate from the body's own motion, so
the leg predicts h = h0 + ∂h/∂q·(q − q0) + ḣ_body·(t − t0) as its joints move. The
switch, closed or open at the window's start as the world saw it, closes when h falls
below the ground (or below h0, for a foot already touching unloaded): a landing, which
the prediction places to the tick. It opens when the foot rises OPEN_M above where it
stood: a foot mostly unloads before it moves, which the world's next window reports; the
margin is above what the prediction drifts in stance (0.37 mm at most in 10 ms windows
on the flat walk). Without the prediction the firmware would see a touchdown up to a
window late, which moves the master's touchdown-gated lifts (docs/node-link.md).
"""

from __future__ import annotations

import math

JOINTS = 3
# MuJoCo's frictionloss softness at its defaults, which plant/model.py keeps: solimp d
# = 0.9 (the constraint takes 90 % of what would move a stuck joint), solref time
# constant 0.02 s, critically damped: B = 2 / (d_max · timeconst) with d_max 0.95
FRICTION_IMPEDANCE = 0.9
FRICTION_DAMPING_S = 2.0 / (0.95 * 0.02)
OPEN_M = 5e-4          # a standing foot's switch opens when it rises this much (0.5 mm)


class LegJoints:
    __slots__ = ("gear_inertia", "damping", "friction", "q", "qd", "_inertia", "_load",
                 "_rate", "_t0_ns", "_q0", "_grad", "_contact", "_switch_at", "_body_rate",
                 "_since_s")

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
        self._q0 = [0.0] * JOINTS
        self._grad = [0.0] * JOINTS
        self._contact = False
        self._switch_at = 0.0            # the clearance (m, less h0) at which the switch changes
        self._body_rate = 0.0            # m/s, the clearance's change with the joints held
        self._since_s = 0.0              # time into the window of the joints' state

    @classmethod
    def from_model(cls, params) -> "LegJoints":
        """From plant.model.ModelParams: the gearbox the world's joints have."""
        return cls(params.armature_kg_m2, params.gear_damping_nm_s_rad, params.gear_friction_nm)

    def start(self, t0_ns: int, q, qd, load_inertia, load_nm, load_rate_nm_s,
              contact=False, clearance_m: float = 0.0, clearance_per_rad=(0.0, 0.0, 0.0),
              clearance_rate_m_s: float = 0.0) -> None:
        """A window begins at t0_ns from the world's joint state, with its load and the
        foot switch as the world had it."""
        self._t0_ns = t0_ns
        if not (math.isfinite(clearance_m) and math.isfinite(clearance_rate_m_s)):
            raise ValueError(f"foot clearance {clearance_m!r} m, rate {clearance_rate_m_s!r} m/s "
                             f"(must be finite)")
        self._contact = bool(contact)
        # the change of clearance at which the switch changes (relative to h0)
        at = max(clearance_m, 0.0) + OPEN_M if contact else min(clearance_m, 0.0)
        self._switch_at = at - clearance_m
        self._body_rate = float(clearance_rate_m_s)
        self._since_s = 0.0
        for j in range(JOINTS):
            for name, v in (("angle", q[j]), ("velocity", qd[j]), ("load torque", load_nm[j]),
                            ("load rate", load_rate_nm_s[j])):
                if not math.isfinite(v):
                    raise ValueError(f"joint {j + 1}: {name} {v!r} (must be finite)")
            self.q[j] = self._q0[j] = float(q[j])
            self.qd[j] = float(qd[j])
            g = float(clearance_per_rad[j])
            if not math.isfinite(g):
                raise ValueError(f"joint {j + 1}: clearance gradient {g!r} m/rad (must be finite)")
            self._grad[j] = g
            li = float(load_inertia[j])
            if not li >= 0.0:                       # NaN or negative: not an inertia
                raise ValueError(f"joint {j + 1}: load inertia {li!r} kg·m² (must be >= 0)")
            self._inertia[j] = self.gear_inertia + li
            self._load[j] = float(load_nm[j])
            self._rate[j] = float(load_rate_nm_s[j])

    def contact(self) -> bool:
        """The foot switch's mechanical state for the joints as they are now."""
        q, q0, g = self.q, self._q0, self._grad
        dh = (g[0] * (q[0] - q0[0]) + g[1] * (q[1] - q0[1]) + g[2] * (q[2] - q0[2])
              + self._body_rate * self._since_s)
        if self._contact:
            return dh <= self._switch_at
        return dh < self._switch_at

    def step(self, torque_nm, t_ns: int, dt_ns: int) -> None:
        """Integrate over [t_ns, t_ns + dt_ns) with the motors' mean torques then."""
        h = dt_ns * 1e-9
        since = (t_ns - self._t0_ns) * 1e-9
        self._since_s = since + h
        b, limit = self.damping, self.friction
        q, qd, inertias, load, rate = self.q, self.qd, self._inertia, self._load, self._rate
        inf = math.inf
        for j in range(JOINTS):
            inertia = inertias[j]
            if inertia == inf:                      # clamped: nothing moves it
                q[j] += h * qd[j]
                continue
            v = qd[j]
            drive = float(torque_nm[j]) + load[j] + rate[j] * since - b * v
            f = -FRICTION_IMPEDANCE * (drive + inertia * FRICTION_DAMPING_S * v)
            if f > limit:
                f = limit
            elif f < -limit:
                f = -limit
            v += h * (drive + f) / (inertia + h * b)
            qd[j] = v
            q[j] += h * v
