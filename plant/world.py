"""The physical world of the cluster: the robot's mechanics and the ground, in MuJoCo.

Every quantum the legs' joint torques go in (N·m at the joint, after the gearbox), an
integer number of fixed MuJoCo timesteps runs, and the joints' angles, velocities and
foot contacts come out. The world also keeps the ground truth the host and the checks
compare against: body pose, foot positions, contacts, the terrain under the feet and
the static stability margin. Time is integer nanoseconds (DESIGN.md §3).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from mrowa.config import Where
from mrowa.firmware.kinematics import fk, leg_to_robot
from mrowa.geometry import Geometry
from mrowa.geometry import default as default_geometry
from mrowa.plant import model as model_mod
from mrowa.plant import terrain as terrain_mod
from mrowa.plant.imu.truth import TruthLog
from mrowa.plant.mechanics import InitialPose, LegDrive, LegMechanicalState
from mrowa.plant.model import ModelParams
from mrowa.plant.terrain import Terrain

LEGS = 6
JOINTS = 3
_FREE_QPOS = 7      # the free joint: position (3) + quaternion (4)
_FREE_QVEL = 6
# settling holds the joints at the neutral posture with stiff virtual springs (a hand
# holding the robot while it is put down): stiff against the weight, critically damped
# with the armature
_HOLD_STIFFNESS_NM_RAD = 50.0
_HOLD_DAMPING_NM_S_RAD = 1.5




@dataclass(frozen=True)
class GroundTruth:
    """What really happened at time t_ns, in the world frame (Z up), mm and rad.

    body_rpy_rad follows the seed's §4.3 naming: roll about the body's Y (forward) axis,
    pitch about its X (lateral) axis, yaw about world Z; R = Rz(yaw)·Rx(pitch)·Ry(roll).
    """

    t_ns: int
    body_position_mm: np.ndarray       # (3,) origin of O_R
    body_rpy_rad: np.ndarray           # (3,) roll, pitch, yaw
    com_mm: np.ndarray                 # (3,) whole-robot centre of mass
    foot_position_mm: np.ndarray       # (6, 3) foot sphere centres
    foot_contact: np.ndarray           # (6,) bool, as the LegMechanicalStates report
    foot_force_n: np.ndarray           # (6,) touch sensors' normal force
    ground_under_feet_mm: np.ndarray   # (6,) exact terrain height below each foot
    stability_margin_mm: float
    body_on_ground: bool               # the plate touches the ground: a fall

    def as_json(self) -> dict:
        return {
            "t_ns": self.t_ns,
            "body_position_mm": self.body_position_mm.tolist(),
            "body_rpy_deg": np.degrees(self.body_rpy_rad).tolist(),
            "com_mm": self.com_mm.tolist(),
            "foot_position_mm": self.foot_position_mm.tolist(),
            "foot_contact": self.foot_contact.tolist(),
            "foot_force_n": self.foot_force_n.tolist(),
            "ground_under_feet_mm": self.ground_under_feet_mm.tolist(),
            "stability_margin_mm": self.stability_margin_mm,
            "body_on_ground": self.body_on_ground,
        }


class GroundTruthLog:
    """A run's ground truth, one record per call to append(), as numpy arrays."""

    def __init__(self) -> None:
        self.records: list[GroundTruth] = []

    def append(self, gt: GroundTruth) -> None:
        self.records.append(gt)

    def __len__(self) -> int:
        return len(self.records)

    def as_arrays(self) -> dict[str, np.ndarray]:
        r = self.records
        return {
            "t_ns": np.array([g.t_ns for g in r], dtype=np.int64),
            "body_position_mm": np.array([g.body_position_mm for g in r]).reshape(-1, 3),
            "body_rpy_rad": np.array([g.body_rpy_rad for g in r]).reshape(-1, 3),
            "com_mm": np.array([g.com_mm for g in r]).reshape(-1, 3),
            "foot_position_mm": np.array([g.foot_position_mm for g in r]).reshape(-1, LEGS, 3),
            "foot_contact": np.array([g.foot_contact for g in r], dtype=bool).reshape(-1, LEGS),
            "ground_under_feet_mm": np.array([g.ground_under_feet_mm for g in r]).reshape(-1, LEGS),
            "stability_margin_mm": np.array([g.stability_margin_mm for g in r]),
            "body_on_ground": np.array([g.body_on_ground for g in r], dtype=bool),
        }

    def save_npz(self, path: str, terrain: Terrain | None = None) -> None:
        arrays = self.as_arrays()
        if terrain is not None:          # the terrain itself is part of the truth
            xs, ys = terrain.grid_mm()
            arrays.update(terrain_x_mm=xs, terrain_y_mm=ys, terrain_height_mm=terrain.heights_mm())
        np.savez_compressed(path, **arrays)


def body_rpy_rad(xmat: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) from a body rotation matrix, R = Rz(yaw)·Rx(pitch)·Ry(roll)."""
    r = np.asarray(xmat, dtype=float).reshape(3, 3)
    pitch = math.asin(max(-1.0, min(1.0, r[2, 1])))
    roll = math.atan2(-r[2, 0], r[2, 2])
    yaw = math.atan2(-r[0, 1], r[1, 1])
    return np.array([roll, pitch, yaw])


def _convex_hull(points) -> list[tuple[float, float]]:
    """Andrew's monotone chain; counter-clockwise, no collinear points. Plain floats:
    for six feet numpy's per-call overhead would cost more than the work."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _segment_distance(px: float, py: float, a, b) -> float:
    abx, aby = b[0] - a[0], b[1] - a[1]
    L2 = abx * abx + aby * aby
    t = 0.0 if L2 == 0.0 else min(1.0, max(0.0, ((px - a[0]) * abx + (py - a[1]) * aby) / L2))
    return math.hypot(px - a[0] - t * abx, py - a[1] - t * aby)


def support_margin_mm(com_xy, feet_xy) -> float:
    """Static stability margin: the signed distance from the centre of mass's ground
    projection to the edge of the support polygon (the convex hull of the feet in
    contact), positive inside. With fewer than three non-collinear feet the polygon has
    no inside and the margin is minus the distance to the hull (a point or a segment);
    with no feet it is −inf."""
    px, py = float(com_xy[0]), float(com_xy[1])
    hull = _convex_hull((p[0], p[1]) for p in feet_xy)
    if not hull:
        return -math.inf
    if len(hull) == 1:
        return -math.hypot(px - hull[0][0], py - hull[0][1])
    if len(hull) == 2:
        return -_segment_distance(px, py, hull[0], hull[1])
    n = len(hull)
    inside = True
    edge_dist = math.inf
    for i in range(n):
        a, b = hull[i], hull[(i + 1) % n]
        abx, aby = b[0] - a[0], b[1] - a[1]
        # counter-clockwise hull: the inside is to the left of every edge
        signed = (abx * (py - a[1]) - aby * (px - a[0])) / math.hypot(abx, aby)
        if signed < 0:
            inside = False
        edge_dist = min(edge_dist, signed)
    if inside:
        return edge_dist
    return -min(_segment_distance(px, py, hull[i], hull[(i + 1) % n]) for i in range(n))


GROUND_CLEARANCE_MM = 1.0      # a foot this close to the ground stands on it (feet_on_ground)


class World:
    """The MuJoCo world: the robot generated from the geometry, on the terrain.

    quantum_ns must be a whole number of timesteps. step_arrays() is the fast path
    (arrays in, the world's own arrays out, overwritten by the next step); step() the
    convenience wrapper with LegDrive / LegMechanicalState.
    """

    def __init__(self, geometry: Geometry | None = None, model_params: ModelParams | None = None,
                 terrain: Terrain | None = None, *, quantum_ns: int = 1_000_000,
                 timestep_ns: int | None = None, where: Where | None = None):
        self.geometry = geometry or default_geometry()
        self.params = model_params or model_mod.load_params()
        self.terrain = terrain or terrain_mod.default()
        where = where or Where("<world>")
        if timestep_ns is not None:
            if isinstance(timestep_ns, bool) or not isinstance(timestep_ns, int) or timestep_ns <= 0:
                raise (where / "timestep_ns").error(f"expected a positive integer, got {timestep_ns!r}")
            if self.params.contact_timeconst_s * 1e9 < 2 * timestep_ns:
                raise (where / "timestep_ns").error(
                    f"{timestep_ns} ns is more than half the contact time constant "
                    f"({self.params.contact_timeconst_s:g} s)")
            self.params = dataclasses.replace(self.params, timestep_ns=timestep_ns)
        if isinstance(quantum_ns, bool) or not isinstance(quantum_ns, int) or quantum_ns <= 0:
            raise (where / "quantum_ns").error(f"expected a positive integer, got {quantum_ns!r}")
        ts = self.params.timestep_ns
        if quantum_ns % ts:
            raise (where / "quantum_ns").error(
                f"{quantum_ns} ns is not a whole number of {ts} ns timesteps")
        self.quantum_ns = quantum_ns
        self.timestep_ns = ts
        self.substeps = quantum_ns // ts

        self.mjcf, self.model = model_mod.build_model(self.geometry, self.params, self.terrain)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._body_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "body")
        self._plate_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "plate")
        self._foot_geoms = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"foot{g.leg}")
                                     for g in self.geometry.legs])
        self._foot_sites = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"foot{g.leg}")
                                     for g in self.geometry.legs])
        # the generated model puts the leg joints after the free joint, leg by leg
        for i, g in enumerate(self.geometry.legs):
            for j in range(JOINTS):
                jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"q{g.leg}_{j + 1}")
                assert m.jnt_qposadr[jid] == _FREE_QPOS + 3 * i + j
                assert m.jnt_dofadr[jid] == _FREE_QVEL + 3 * i + j
        self.neutral_q_rad = model_mod.neutral_q_rad(self.geometry)
        # numpy views into MuJoCo's memory, made once: the step reads and writes them
        d = self.data
        self._ctrl = d.ctrl
        self._qpos_legs = d.qpos[_FREE_QPOS:].reshape(LEGS, JOINTS)
        self._qvel_legs = d.qvel[_FREE_QVEL:].reshape(LEGS, JOINTS)
        self._touch = d.sensordata[:LEGS]
        # the IMU site's sensors (plant/imu/truth.py), logged after every timestep
        adr = {name: int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)])
               for name in ("imu_accel", "imu_gyro", "imu_magn")}
        self._imu_accel = d.sensordata[adr["imu_accel"]:adr["imu_accel"] + 3]
        self._imu_gyro = d.sensordata[adr["imu_gyro"]:adr["imu_gyro"] + 3]
        self._imu_magn = d.sensordata[adr["imu_magn"]:adr["imu_magn"] + 3]
        self.imu_truth = TruthLog()
        # live view of MuJoCo's bad-qpos/qvel/qacc warning counters (contiguous enums)
        bad = sorted(int(b) for b in self._BAD)
        assert bad == list(range(bad[0], bad[0] + len(bad)))
        self._bad_counts = d.warning.number[bad[0]:bad[-1] + 1]
        # the leg joints' diagonal of the (sparse) mass matrix, their gear armature, and
        # their gear-friction rows in the constraint arrays (joint_load)
        dofs = np.arange(_FREE_QVEL, _FREE_QVEL + LEGS * JOINTS)
        self._leg_dofs = dofs
        self._m_diag = (m.M_rowadr + m.M_rownnz - 1)[dofs]
        self._armature = m.dof_armature[dofs].copy()
        # the feet's site Jacobians, one (3, nv) block per leg, filled in place; each
        # leg's own three columns of the vertical row, and the body's six
        self._foot_jacs = np.zeros((LEGS, 3, m.nv))
        self._foot_jac_blocks = [(self._foot_jacs[i], int(site))
                                 for i, site in enumerate(self._foot_sites)]
        self._own_columns = _FREE_QVEL + 3 * np.arange(LEGS)[:, None] + np.arange(JOINTS)
        self._q = np.zeros((LEGS, JOINTS))
        self._qd = np.zeros((LEGS, JOINTS))
        self._contact = np.zeros(LEGS, dtype=bool)
        self._threshold_n = self.params.touch_threshold_n
        self.t_ns = 0
        self.reset(settle_ns=0)

    # -- setting up -------------------------------------------------------------------

    def reset(self, initial_pose: InitialPose = InitialPose(), *, settle_ns: int = 300_000_000,
              where: Where | None = None) -> list[LegMechanicalState]:
        """Put the robot down at `initial_pose` in its neutral posture, the lowest-reaching foot
        touching the ground, at rest. With settle_ns > 0 the joints are then held at the
        neutral posture (stiff virtual springs) while the body settles onto its feet for
        that long, and released. The clock restarts at 0 afterwards."""
        where = where or Where("<world>", "initial_pose")
        m, d = self.model, self.data
        pose = initial_pose
        mujoco.mj_resetData(m, d)
        yaw = math.radians(pose.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        model_mod.check_start(pose, self.geometry, self.params, self.terrain, where)
        feet_body_mm = np.array([leg_to_robot(g, fk(g, self.neutral_q_rad[i]))
                                 for i, g in enumerate(self.geometry.legs)])
        feet_x = pose.x_mm + c * feet_body_mm[:, 0] - s * feet_body_mm[:, 1]
        feet_y = pose.y_mm + s * feet_body_mm[:, 0] + c * feet_body_mm[:, 1]
        ground = self.terrain.height_mm(feet_x, feet_y)
        body_z_mm = float(np.max(ground + self.params.foot_radius_mm - feet_body_mm[:, 2]))
        d.qpos[0:3] = (pose.x_mm * 1e-3, pose.y_mm * 1e-3, body_z_mm * 1e-3)
        d.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        self._qpos_legs[:] = self.neutral_q_rad
        mujoco.mj_forward(m, d)
        if isinstance(settle_ns, bool) or not isinstance(settle_ns, int):
            raise where.error(f"settle_ns must be an integer, got {settle_ns!r}")
        if settle_ns:
            if settle_ns < 0 or settle_ns % self.timestep_ns:
                raise where.error(f"settle_ns = {settle_ns} is not a whole number of timesteps")
            stiffness, springref, damping = (m.jnt_stiffness.copy(), m.qpos_spring.copy(),
                                             m.dof_damping.copy())
            try:
                m.jnt_stiffness[1:] = _HOLD_STIFFNESS_NM_RAD
                m.qpos_spring[_FREE_QPOS:] = self.neutral_q_rad.ravel()
                m.dof_damping[_FREE_QVEL:] = _HOLD_DAMPING_NM_S_RAD
                self._ctrl[:] = 0.0
                mujoco.mj_step(m, d, settle_ns // self.timestep_ns)
            finally:
                m.jnt_stiffness[:] = stiffness
                m.qpos_spring[:] = springref
                m.dof_damping[:] = damping
            self._check_warnings()
            d.time = 0.0
            mujoco.mj_forward(m, d)
        self.t_ns = 0
        self.imu_truth = TruthLog()
        self._read_out()
        return self.leg_states()

    # -- stepping ---------------------------------------------------------------------

    def step_arrays(self, torque_nm) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply the (6, 3) joint torques (N·m; row i is leg i+1, columns q1..q3) for one
        quantum. Returns (q_rad (6, 3), qd_rad_s (6, 3), foot_contact (6,) bool): the
        world's own arrays, overwritten by the next step (copy to keep)."""
        t = np.asarray(torque_nm, dtype=float)
        if t.shape != (LEGS, JOINTS):
            raise ValueError(f"torque_nm must have shape (6, 3), got {t.shape}")
        if np.count_nonzero(np.isfinite(t)) != t.size:     # (count_nonzero: .all() costs 1 µs more)
            leg = int(np.argwhere(~np.isfinite(t))[0][0]) + 1
            raise ValueError(f"leg {leg}: joint torque is not finite: {t[leg - 1].tolist()}")
        self._ctrl[:] = t.ravel()
        m, d, log, ts = self.model, self.data, self.imu_truth, self.timestep_ns
        for k in range(self.substeps):
            mujoco.mj_step(m, d)
            # MuJoCo computes the sensors at the step's start, from the state then and
            # the accelerations of the step: the record holds from the step's start time
            log.append(self.t_ns + k * ts, self._imu_accel, self._imu_gyro, self._imu_magn)
        self._check_warnings()
        self.t_ns += self.quantum_ns
        self._read_out()
        return self._q, self._qd, self._contact

    def joint_load(self) -> tuple[np.ndarray, np.ndarray]:
        """What the rest of the robot puts on each leg joint, as the last timestep had it
        (the windowed coupling's load, docs/node-link.md): (inertia (6, 3) kg·m², torque
        (6, 3) N·m). The inertia is the joint's diagonal of the mass matrix less its gear
        armature; the torque is everything on the joint but its motor and its gear (the
        armature's inertia, friction, damping): M_jj·q̈_j − τ_motor − τ_damping −
        τ_friction, with q̈ and the forces from the timestep's start. A leg integrating
        its gear against these reproduces the joint's motion (tests/test_leg_joints.py)."""
        d = self.data
        dofs = self._leg_dofs
        n = LEGS * JOINTS
        # the joints' friction rows come first; a gear without friction has none
        if d.ne or d.nf not in (0, n):
            raise RuntimeError(f"expected {n} joint-friction rows first (or none), got "
                               f"ne {d.ne}, nf {d.nf}")
        friction = d.efc_force[:n] if d.nf else 0.0
        m_jj = d.M[self._m_diag]
        torque = (m_jj * d.qacc[dofs] - d.qfrc_actuator[dofs] - d.qfrc_damper[dofs]
                  - friction)
        return (m_jj - self._armature).reshape(LEGS, JOINTS), torque.reshape(LEGS, JOINTS)

    def foot_clearance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each foot's height above the ground below it, how its own leg's joints move
        it, and how the body does (the windowed coupling's foot-switch rule,
        docs/node-link.md): (clearance (6,) m, the sphere's lowest point above the exact
        terrain under its centre; d clearance / dq (6, 3) m/rad, the foot's vertical
        Jacobian in its leg's joints; the clearance's rate with the joints held (6,)
        m/s, the body's motion at the foot)."""
        self._positions()
        m, d = self.model, self.data
        feet = d.site_xpos[self._foot_sites] * 1e3
        clearance = (feet[:, 2] - self.params.foot_radius_mm
                     - self.terrain.height_mm(feet[:, 0], feet[:, 1])) * 1e-3
        jacs = self._foot_jacs
        for block, site in self._foot_jac_blocks:
            mujoco.mj_jacSite(m, d, block, None, site)
        grad = jacs[np.arange(LEGS)[:, None], 2, self._own_columns]
        # the body's share, Σ_j J[2, j]·qvel[j] over the free joint's six, summed in order
        # (as floats: a BLAS dot's order is the library's)
        body_qvel = d.qvel[:_FREE_QVEL].tolist()
        body_rate = np.array([sum(j * v for j, v in zip(row, body_qvel))
                              for row in jacs[:, 2, :_FREE_QVEL].tolist()])
        return clearance, grad, body_rate

    def step(self, drives: list[LegDrive]) -> list[LegMechanicalState]:
        """One quantum with one LegDrive per leg (legs 1..6 in order)."""
        if len(drives) != LEGS:
            raise ValueError(f"expected {LEGS} LegDrives, got {len(drives)}")
        self.step_arrays(np.array([d.torque_nm for d in drives], dtype=float).reshape(LEGS, JOINTS))
        return self.leg_states()

    def current_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, foot_contact) now, as step_arrays() returns them (the world's own arrays)."""
        return self._q, self._qd, self._contact

    def leg_states(self) -> list[LegMechanicalState]:
        return [LegMechanicalState(q_rad=self._q[i].copy(), qd_rad_s=self._qd[i].copy(),
                         foot_contact=bool(self._contact[i])) for i in range(LEGS)]

    def _read_out(self) -> None:
        np.copyto(self._q, self._qpos_legs)
        np.copyto(self._qd, self._qvel_legs)
        # the touch sensors were computed at the start of the last timestep (MuJoCo
        # evaluates acceleration-stage sensors before integrating): ≤ 1 timestep stale
        np.greater(self._touch, self._threshold_n, out=self._contact)

    _BAD = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
            mujoco.mjtWarning.mjWARN_BADQACC)

    def _check_warnings(self) -> None:
        # MuJoCo resets the state by itself when it diverges: never let that pass
        # silently as a teleported robot
        if np.count_nonzero(self._bad_counts):      # every timestep: .any() costs 4x as much
            names = [b.name for b, n in zip(sorted(self._BAD, key=int), self._bad_counts) if n]
            raise RuntimeError(f"physics diverged at t = {self.t_ns} ns "
                               f"(MuJoCo warning {', '.join(names)})")

    # -- ground truth -----------------------------------------------------------------

    def _positions(self) -> None:
        # positions for the current qpos (mj_step leaves them one timestep behind);
        # they are derived data only, so the next step's bits do not change
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def foot_positions_mm(self) -> np.ndarray:
        self._positions()
        return self.data.site_xpos[self._foot_sites] * 1e3

    def feet_on_ground(self) -> np.ndarray:
        """(6,) bool: the foot stands on the ground: a MuJoCo contact, however light, or
        less than GROUND_CLEARANCE_MM between sphere and terrain. The support polygon is
        made of these. The foot switch (foot_contact) closes only above its force
        threshold, and a stance foot that starts its push can leave the ground by a few
        µm for a few ms as the soft contact rebounds; neither takes it out of support."""
        c = self.data.contact
        touching = np.isin(self._foot_geoms, np.concatenate([c.geom1, c.geom2]))
        feet = self.data.site_xpos[self._foot_sites] * 1e3
        clearance = (feet[:, 2] - self.params.foot_radius_mm
                     - self.terrain.height_mm(feet[:, 0], feet[:, 1]))
        return touching | (clearance < GROUND_CLEARANCE_MM)

    def static_stability_margin_mm(self) -> float:
        """support_margin_mm() of the whole robot's centre of mass over the feet on the
        ground now (feet_on_ground)."""
        self._positions()
        com = self.data.subtree_com[self._body_id] * 1e3
        feet = self.data.site_xpos[self._foot_sites] * 1e3
        return support_margin_mm(com[:2], feet[self.feet_on_ground(), :2])

    def body_on_ground(self) -> bool:
        """The plate touches the ground (contacts of the last timestep)."""
        c = self.data.contact
        # the terrain never touches itself: any contact with the plate is with the ground
        return bool(np.any((c.geom1 == self._plate_geom) | (c.geom2 == self._plate_geom)))

    def ground_truth(self) -> GroundTruth:
        self._positions()
        d = self.data
        feet = d.site_xpos[self._foot_sites] * 1e3
        com = d.subtree_com[self._body_id] * 1e3
        contact = self._contact.copy()
        return GroundTruth(
            t_ns=self.t_ns,
            body_position_mm=d.xpos[self._body_id] * 1e3,
            body_rpy_rad=body_rpy_rad(d.xmat[self._body_id]),
            com_mm=com.copy(),
            foot_position_mm=feet.copy(),
            foot_contact=contact,
            foot_force_n=self._touch.copy(),
            ground_under_feet_mm=np.asarray(self.terrain.height_mm(feet[:, 0], feet[:, 1])),
            stability_margin_mm=support_margin_mm(com[:2], feet[self.feet_on_ground(), :2]),
            body_on_ground=self.body_on_ground(),
        )

    def state_digest_bytes(self) -> bytes:
        """The mechanical state, bit for bit, for the run digest: time, qpos, qvel."""
        return (self.t_ns.to_bytes(8, "little") + self.data.qpos.tobytes()
                + self.data.qvel.tobytes())


__all__ = ["World", "InitialPose", "GroundTruth", "GroundTruthLog", "support_margin_mm",
           "body_rpy_rad"]
