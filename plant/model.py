"""The robot as a MuJoCo model (MJCF), generated from the geometry and mrowa/data/model.toml.

Frames (docs/world.md): the free body `body` is the robot frame O_R (Z up, X lateral,
Y along the body). Each leg is a chain coxa → femur → tibia whose hinge angles equal the
seed's joint angles q1, q2, q3 exactly, so the foot site sits at
leg_to_robot(leg, fk(leg, q)). MuJoCo works in SI units; the geometry is in mm.

The seed writes 1T2 = Rot(X, −π/2)·Trans(X, d1)·Rot(Z, q2), but its Eq. (2) has
z = s2·d2 + s23·d3, i.e. a positive q2 lifts the foot. Eq. (2) is what the firmware
computes, so it is the reference: the femur and tibia hinges turn about −y of the coxa
frame (a right-handed turn about −y takes x towards +z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np

from mrowa.config import (Where, as_float, as_floats, as_int, as_str, deep_merge,
                          reject_unknown, table)
from mrowa.firmware.kinematics import ik
from mrowa.geometry import Geometry

if TYPE_CHECKING:                 # only the world imports MuJoCo (load_model)
    import mujoco

DEFAULTS_NAME = "mrowa/data/model.toml"
MM = 1e-3
GRAVITY_M_S2 = 9.81
TESLA_PER_GAUSS = 1e-4
INTEGRATORS = {"euler": "Euler", "implicitfast": "implicitfast", "implicit": "implicit",
               "rk4": "RK4"}


@dataclass(frozen=True)
class ModelParams:
    plate_size_mm: tuple[float, float]
    plate_thickness_mm: float
    plexiglass_density_kg_m3: float
    electronics_mass_kg: float
    coxa_mass_kg: float
    femur_mass_kg: float
    tibia_mass_kg: float
    link_radius_mm: tuple[float, float, float]
    servo_mass_kg: float
    servo_size_mm: tuple[float, float, float]
    rotor_inertia_kg_m2: float
    gear_ratio: float
    gear_friction_nm: float
    gear_damping_nm_s_rad: float
    torque_limit_nm: float
    spring_femur_share: float
    spring_femur_stiffness_nm_rad: float
    foot_radius_mm: float
    foot_mass_kg: float
    foot_friction: float
    touch_threshold_n: float
    ground_friction: float
    body_friction: float
    contact_timeconst_s: float
    contact_dampratio: float
    contact_solimp: tuple[float, float, float]
    contact_cone: str
    contact_impratio: float
    timestep_ns: int
    integrator: str
    solver_iterations: int
    imu_position_mm: tuple[float, float, float]
    earth_field_gauss: tuple[float, float, float]

    @property
    def armature_kg_m2(self) -> float:
        """Reflected rotor inertia at the joint: J_rotor · N²."""
        return self.rotor_inertia_kg_m2 * self.gear_ratio ** 2

    @property
    def plate_mass_kg(self) -> float:
        x, y = self.plate_size_mm
        return x * y * self.plate_thickness_mm * 1e-9 * self.plexiglass_density_kg_m3

    @property
    def total_mass_kg(self) -> float:
        per_leg = (3 * self.servo_mass_kg + self.coxa_mass_kg + self.femur_mass_kg
                   + self.tibia_mass_kg + self.foot_mass_kg)
        return self.plate_mass_kg + self.electronics_mass_kg + 6 * per_leg

    def as_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


# section -> {key: (field name, reader)}
# Every number has an upper bound too, generous for a tabletop robot (the defaults are
# far inside): past them MuJoCo's model overflows or stops being a robot.
def _pos(hi):
    return lambda v, w: as_float(v, w, positive=True, hi=hi)


def _nonneg(hi):
    return lambda v, w: as_float(v, w, lo=0.0, hi=hi)


def _pos_list(n, hi=1000.0):
    def read(v, w):
        vals = as_floats(v, n, w)
        for i, x in enumerate(vals):
            if not 0 < x <= hi:
                raise (w / i).error(f"must be > 0 and <= {hi:g}, got {x!r}")
        return vals
    return read


def _share(v, w):
    return as_float(v, w, lo=0.0, hi=1.0)


def _solimp(v, w):
    d0, dwidth, width = as_floats(v, 3, w)
    if not (0.0 < d0 < 1.0 and 0.0 < dwidth < 1.0 and width > 0.0):
        raise w.error("expected [dmin, dmax, width] with 0 < dmin, dmax < 1 and width > 0")
    return d0, dwidth, width


def _bounded_list(n, bound):
    def read(v, w):
        vals = as_floats(v, n, w)
        for i, x in enumerate(vals):
            if not -bound <= x <= bound:
                raise (w / i).error(f"must be within ±{bound:g}, got {x!r}")
        return vals
    return read


def _integrator(v, w):
    return as_str(v, w, set(INTEGRATORS))


_SCHEMA: dict[str, dict[str, tuple[str, Any]]] = {
    "body": {
        "plate_size_mm": ("plate_size_mm", _pos_list(2)),
        "plate_thickness_mm": ("plate_thickness_mm", _pos(100.0)),
        "plexiglass_density_kg_m3": ("plexiglass_density_kg_m3", _pos(25_000.0)),
        "electronics_mass_kg": ("electronics_mass_kg", _nonneg(100.0)),
    },
    "links": {
        "coxa_mass_kg": ("coxa_mass_kg", _pos(100.0)),
        "femur_mass_kg": ("femur_mass_kg", _pos(100.0)),
        "tibia_mass_kg": ("tibia_mass_kg", _pos(100.0)),
        "radius_mm": ("link_radius_mm", _pos_list(3)),
    },
    "servo": {
        "mass_kg": ("servo_mass_kg", _pos(100.0)),
        "size_mm": ("servo_size_mm", _pos_list(3)),
    },
    "drive": {
        "rotor_inertia_kg_m2": ("rotor_inertia_kg_m2", _nonneg(1.0)),
        "gear_ratio": ("gear_ratio", _pos(100_000.0)),
        "friction_nm": ("gear_friction_nm", _nonneg(1000.0)),
        "damping_nm_s_rad": ("gear_damping_nm_s_rad", _nonneg(1000.0)),
        "torque_limit_nm": ("torque_limit_nm", _pos(10_000.0)),
    },
    "spring": {
        "femur_share": ("spring_femur_share", _share),
        "femur_stiffness_nm_rad": ("spring_femur_stiffness_nm_rad", _nonneg(1000.0)),
    },
    "foot": {
        "radius_mm": ("foot_radius_mm", _pos(100.0)),
        "mass_kg": ("foot_mass_kg", _pos(100.0)),
        "friction": ("foot_friction", _pos(100.0)),
        "touch_threshold_n": ("touch_threshold_n", _pos(1000.0)),
    },
    "contact": {
        "ground_friction": ("ground_friction", _pos(100.0)),
        "body_friction": ("body_friction", _pos(100.0)),
        "timeconst_s": ("contact_timeconst_s", _pos(1.0)),
        "dampratio": ("contact_dampratio", _pos(100.0)),
        "solimp": ("contact_solimp", _solimp),
        "cone": ("contact_cone", lambda v, w: as_str(v, w, {"pyramidal", "elliptic"})),
        "impratio": ("contact_impratio", lambda v, w: as_float(v, w, lo=1.0, hi=100.0)),
    },
    "simulation": {
        "timestep_ns": ("timestep_ns", lambda v, w: as_int(v, w, lo=10_000, hi=10_000_000)),
        "integrator": ("integrator", _integrator),
        "solver_iterations": ("solver_iterations", lambda v, w: as_int(v, w, lo=1, hi=1000)),
    },
    "imu": {
        "position_mm": ("imu_position_mm", _bounded_list(3, 500.0)),
        "earth_field_gauss": ("earth_field_gauss", _bounded_list(3, 10.0)),
    },
}


def default_table() -> dict[str, Any]:
    import tomllib
    text = resources.files("mrowa").joinpath("data/model.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def build_params(raw: dict[str, Any], where: Where) -> ModelParams:
    """Validate a full model table (defaults merged) into ModelParams."""
    reject_unknown(raw, set(_SCHEMA), where)
    values: dict[str, Any] = {}
    for section, keys in _SCHEMA.items():
        sw = where / section
        sec = table(raw.get(section, {}), sw)
        reject_unknown(sec, set(keys), sw)
        for key, (name, read) in keys.items():
            if key not in sec:
                raise (sw / key).error("missing")
            values[name] = read(sec[key], sw / key)
    p = ModelParams(**values)
    if p.contact_timeconst_s * 1e9 < 2 * p.timestep_ns:
        # MuJoCo would silently raise it to 2 timesteps: say so instead
        raise (where / "contact" / "timeconst_s").error(
            f"must be >= 2 timesteps ({2 * p.timestep_ns * 1e-9:g} s)")
    return p


def load_params(override: dict[str, Any] | None = None, where: Where | None = None) -> ModelParams:
    """The default model parameters with an optional override table (a scenario's
    [model]); `where` names the override's file and key for error messages."""
    where = where or Where(DEFAULTS_NAME)
    raw = default_table()
    if override:
        reject_unknown(table(override, where), set(_SCHEMA), where)
        raw = deep_merge(raw, override)
    return build_params(raw, where)


def neutral_q_rad(geometry: Geometry) -> np.ndarray:
    """(6, 3) joint angles of the neutral posture: IK of every leg's neutral foot."""
    return np.array([ik(g, g.neutral_foot_mm) for g in geometry.legs])


def check_start(pose, geometry: Geometry, params: ModelParams, terrain, where: Where) -> None:
    """The robot put down at `pose` (x_mm, y_mm, yaw_deg) must stand on `terrain`: its
    plate's corners with a margin of five cells, and every neutral foot. An InputError
    at `where` otherwise (the world checks it when it puts the robot down; a scenario
    checks it when it is read)."""
    from mrowa.firmware.kinematics import leg_to_robot
    yaw = math.radians(pose.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    feet = [leg_to_robot(g, g.neutral_foot_mm) for g in geometry.legs]
    reach = max(params.plate_size_mm) / 2 + 5 * terrain.cell_mm
    points = [(pose.x_mm + dx, pose.y_mm + dy) for dx in (-reach, reach) for dy in (-reach, reach)]
    points += [(pose.x_mm + c * float(f[0]) - s * float(f[1]),
                pose.y_mm + s * float(f[0]) + c * float(f[1])) for f in feet]
    for x, y in points:
        if not terrain.contains(x, y):
            raise where.error(f"the robot at ({pose.x_mm:g}, {pose.y_mm:g}) mm does not fit "
                              f"on the terrain (x {terrain.x_range_mm}, y {terrain.y_range_mm} mm)")


def femur_spring_ref_rad(geometry: Geometry, params: ModelParams) -> np.ndarray:
    """Per-leg spring rest angle: the spring torque at the neutral q2 is the share of
    the static femur torque with the weight spread over six feet. A positive q2 lifts
    the foot, the ground pushes q2 up, so the spring pushes down: rest below neutral."""
    q = neutral_q_rad(geometry)
    out = np.empty(6)
    k = params.spring_femur_stiffness_nm_rad
    for i, g in enumerate(geometry.legs):
        x, y, _ = g.neutral_foot_mm
        lever_m = (math.hypot(x, y) - g.d1_mm) * MM   # femur axis to foot, horizontal
        tau_nm = params.spring_femur_share * params.total_mass_kg * GRAVITY_M_S2 / 6 * lever_m
        out[i] = q[i, 1] - (tau_nm / k if k > 0 else 0.0)
    return out


def _f(v: float) -> str:
    return repr(float(v))


def _v(*vals: float) -> str:
    return " ".join(_f(v) for v in vals)


# The terrain is in geom group 2 alone, so a ray can ask for the ground only.
# contype/conaffinity: robot geoms have contype 1 and conaffinity 0, the terrain
# contype 0 and conaffinity 1, so the robot touches the ground but never itself.
_ROBOT_COLLIDES = 'contype="1" conaffinity="0"'
_NO_COLLISION = 'contype="0" conaffinity="0"'


def build_mjcf(geometry: Geometry, params: ModelParams, terrain, *,
               embed_elevation: bool = False) -> str:
    """The MJCF XML of the robot on `terrain` (plant.terrain.Terrain). The height field
    is declared by size and grid only (strips along Y, plant.terrain.TILE_MM);
    load_model() writes their elevation data. With embed_elevation the data go into the
    XML too, so the file stands alone (for MuJoCo's viewer)."""
    p = params
    r_coxa, r_femur, r_tibia = (r * MM for r in p.link_radius_mm)
    sx, sy, sz = (s * MM / 2 for s in p.servo_size_mm)
    refs = femur_spring_ref_rad(geometry, p)
    solref = _v(p.contact_timeconst_s, p.contact_dampratio)
    solimp = _v(*p.contact_solimp)
    tiles = terrain.hfield_tiles()
    out: list[str] = []
    w = out.append
    w('<mujoco model="mrowa">')
    w('  <compiler angle="radian" autolimits="true"/>')
    w(f'  <option timestep="{_f(p.timestep_ns * 1e-9)}" integrator="{INTEGRATORS[p.integrator]}" '
      f'iterations="{p.solver_iterations}" cone="{p.contact_cone}" '
      f'impratio="{_f(p.contact_impratio)}" gravity="0 0 {_f(-GRAVITY_M_S2)}" '
      f'magnetic="{_v(*(b * TESLA_PER_GAUSS for b in p.earth_field_gauss))}"/>')
    w('  <size memory="4M"/>')
    w('  <asset>')
    for k, hf in enumerate(tiles):
        data = ""
        if embed_elevation and hf.normalised.any():
            # MJCF lists the top row (+y) first; MuJoCo rescales XML data to [0, 1],
            # which ours already spans, so the compiled field is the same
            data = ' elevation="' + " ".join(repr(float(v)) for v in hf.normalised[::-1].ravel()) + '"'
        w(f'    <hfield name="terrain{k}" nrow="{hf.nrow}" ncol="{hf.ncol}" '
          f'size="{_v(hf.radius_x_m, hf.radius_y_m, hf.elevation_z_m, hf.base_z_m)}"{data}/>')
    w('  </asset>')
    w('  <default>')
    w(f'    <geom solref="{solref}" solimp="{solimp}" condim="3" friction="{_f(p.body_friction)} 0.005 0.0001"/>')
    w(f'    <joint armature="{_f(p.armature_kg_m2)}" frictionloss="{_f(p.gear_friction_nm)}" '
      f'damping="{_f(p.gear_damping_nm_s_rad)}" limited="true"/>')
    w(f'    <motor ctrlrange="{_v(-p.torque_limit_nm, p.torque_limit_nm)}" gear="1"/>')
    w('  </default>')
    w('  <worldbody>')
    for k, hf in enumerate(tiles):
        w(f'    <geom name="terrain{k}" type="hfield" hfield="terrain{k}" '
          f'pos="{_v(hf.center_x_m, hf.center_y_m, hf.z0_m)}" contype="0" conaffinity="1" group="2" '
          f'friction="{_f(p.ground_friction)} 0.005 0.0001" rgba="0.55 0.6 0.5 1"/>')
    w('    <light pos="0 0 3" dir="0 0 -1" directional="true"/>')
    w('    <body name="body" pos="0 0 0.2">')
    w('      <freejoint name="root"/>')
    px, py = (s * MM / 2 for s in p.plate_size_mm)
    w(f'      <geom name="plate" type="box" size="{_v(px, py, p.plate_thickness_mm * MM / 2)}" '
      f'mass="{_f(p.plate_mass_kg)}" {_ROBOT_COLLIDES} rgba="0.8 0.85 0.9 0.6"/>')
    if p.electronics_mass_kg > 0:
        w(f'      <geom name="electronics" type="box" size="0.04 0.05 0.005" pos="0 0 0.0075" '
          f'mass="{_f(p.electronics_mass_kg)}" {_NO_COLLISION} rgba="0.1 0.5 0.2 1"/>')
    # the localisation module's IMU (plant/imu): its axes are O_R's
    w(f'      <site name="imu" type="box" size="0.005 0.005 0.002" '
      f'pos="{_v(*(c * MM for c in p.imu_position_mm))}" rgba="0.9 0.6 0.1 1"/>')
    for i, g in enumerate(geometry.legs):
        n = g.leg
        # q1 servo: fixed to the body at the mount, shaft vertical
        w(f'      <geom name="servo{n}_1" type="box" size="{_v(sx, sy, sz)}" '
          f'pos="{_v(g.l1_mm * MM, g.l2_mm * MM, 0.0)}" mass="{_f(p.servo_mass_kg)}" '
          f'{_NO_COLLISION} rgba="0.1 0.1 0.1 1"/>')
        # Rot(Z, π) as the exact quaternion (0, 0, 0, 1): no 1e-16 residue
        quat = "0 0 0 1" if g.rot_z_pi else "1 0 0 0"
        lo1, hi1 = g.joint_ranges_rad[0]
        lo2, hi2 = g.joint_ranges_rad[1]
        lo3, hi3 = g.joint_ranges_rad[2]
        d1, d2, d3 = g.d1_mm * MM, g.d2_mm * MM, g.d3_mm * MM
        w(f'      <body name="coxa{n}" pos="{_v(g.l1_mm * MM, g.l2_mm * MM, 0.0)}" quat="{quat}">')
        w(f'        <joint name="q{n}_1" type="hinge" axis="0 0 1" range="{_v(lo1, hi1)}"/>')
        w(f'        <geom name="coxa{n}" type="capsule" fromto="{_v(0, 0, 0, d1, 0, 0)}" '
          f'size="{_f(r_coxa)}" mass="{_f(p.coxa_mass_kg)}" {_NO_COLLISION} rgba="0.9 0.9 0.95 1"/>')
        # q2 servo on the coxa, its shaft the femur axis
        w(f'        <geom name="servo{n}_2" type="box" size="{_v(sx, sz, sy)}" pos="{_v(d1, 0, 0)}" '
          f'mass="{_f(p.servo_mass_kg)}" {_NO_COLLISION} rgba="0.1 0.1 0.1 1"/>')
        w(f'        <body name="femur{n}" pos="{_v(d1, 0, 0)}">')
        w(f'          <joint name="q{n}_2" type="hinge" axis="0 -1 0" range="{_v(lo2, hi2)}" '
          f'stiffness="{_f(p.spring_femur_stiffness_nm_rad)}" springref="{_f(refs[i])}"/>')
        w(f'          <geom name="femur{n}" type="capsule" fromto="{_v(0, 0, 0, d2, 0, 0)}" '
          f'size="{_f(r_femur)}" mass="{_f(p.femur_mass_kg)}" {_NO_COLLISION} rgba="0.9 0.9 0.95 1"/>')
        w(f'          <geom name="servo{n}_3" type="box" size="{_v(sx, sz, sy)}" pos="{_v(d2, 0, 0)}" '
          f'mass="{_f(p.servo_mass_kg)}" {_NO_COLLISION} rgba="0.1 0.1 0.1 1"/>')
        w(f'          <body name="tibia{n}" pos="{_v(d2, 0, 0)}">')
        w(f'            <joint name="q{n}_3" type="hinge" axis="0 -1 0" range="{_v(lo3, hi3)}"/>')
        w(f'            <geom name="tibia{n}" type="capsule" fromto="{_v(0, 0, 0, d3, 0, 0)}" '
          f'size="{_f(r_tibia)}" mass="{_f(p.tibia_mass_kg)}" {_ROBOT_COLLIDES} rgba="0.9 0.9 0.95 1"/>')
        w(f'            <geom name="foot{n}" type="sphere" pos="{_v(d3, 0, 0)}" '
          f'size="{_f(p.foot_radius_mm * MM)}" mass="{_f(p.foot_mass_kg)}" {_ROBOT_COLLIDES} '
          f'friction="{_f(p.foot_friction)} 0.005 0.0001" rgba="0.2 0.2 0.2 1"/>')
        # the switch's sensing volume: a little larger than the foot, so contact points
        # (mid-penetration) always fall inside
        w(f'            <site name="foot{n}" type="sphere" pos="{_v(d3, 0, 0)}" '
          f'size="{_f(p.foot_radius_mm * MM * 1.25)}" rgba="1 0 0 0.3"/>')
        w('          </body>')
        w('        </body>')
        w('      </body>')
    w('    </body>')
    w('  </worldbody>')
    w('  <actuator>')
    for g in geometry.legs:
        for j in (1, 2, 3):
            w(f'    <motor name="m{g.leg}_{j}" joint="q{g.leg}_{j}"/>')
    w('  </actuator>')
    w('  <sensor>')
    for g in geometry.legs:
        w(f'    <touch name="touch{g.leg}" site="foot{g.leg}"/>')
    # after the touch sensors, in this order: sensordata[6:15] (plant/world.py)
    w('    <accelerometer name="imu_accel" site="imu"/>')
    w('    <gyro name="imu_gyro" site="imu"/>')
    w('    <magnetometer name="imu_magn" site="imu"/>')
    w('  </sensor>')
    w('</mujoco>')
    return "\n".join(out) + "\n"


def load_model(mjcf: str, terrain) -> mujoco.MjModel:
    """Compile the MJCF and write the terrain's elevation into the height fields
    (MuJoCo stores each row-major, row 0 at −radius_y, in [0, 1] of elevation_z)."""
    # imported here: the scenario (and so every leg and master process) reads the model
    # parameters, but only the world needs MuJoCo itself
    import mujoco
    try:
        model = mujoco.MjModel.from_xml_string(mjcf)
    except ValueError as e:
        raise RuntimeError(f"generated MJCF does not compile: {e}") from None
    tiles = terrain.hfield_tiles()
    assert model.nhfield == len(tiles)
    for k, hf in enumerate(tiles):
        adr = model.hfield_adr[k]
        model.hfield_data[adr:adr + hf.nrow * hf.ncol] = hf.normalised.ravel()
    return model


def build_model(geometry: Geometry, params: ModelParams, terrain) -> tuple[str, mujoco.MjModel]:
    mjcf = build_mjcf(geometry, params, terrain)
    return mjcf, load_model(mjcf, terrain)
