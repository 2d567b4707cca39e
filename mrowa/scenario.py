"""Scenarios: TOML files (stdlib tomllib) with defaults built in, validated strictly.

A scenario has these top-level tables, each optional:
  [scenario]   name, seed, duration_s (at most MAX_SIM_S, a day)
  [geometry]   overrides of mrowa/data/geometry.toml (body, leg, legs.N)
  [gait]       default step parameters and stage durations
  [cluster]    quantum_us, coupling, window_ms, load, contact
  [master]     gait_tick_hz, k_ticks, max_step_mm, max_turn_deg, kp, kd, turn_kp,
               turn_kd, watchdog_ms, imu (the IMU on CS6), levelling
  [[commands]] at_s and one of walk_mm (+ direction_deg), turn_deg, pose, stop; a walk
               or turn may name its gait (tripod, the default, or wave)
  [bus]        crc, bit_rate_hz, [[bus.faults]] (bus/faults.py)
  [terrain]    the ground (plant/terrain.py; replaces the default whole)
  [model]      the robot's mechanics (plant/model.py; mrowa/data/model.toml)
  [start]      where the robot is put down: x_mm, y_mm, yaw_deg
  [host]       a scripted host session over the UART (host/session.py)
  [expect]     what a good run is: falls, halts, min_/max_distance_mm,
               min_/max_heading_deg, min_margin_mm (docs/cluster.md "Run outcomes")
Each subsystem validates its own table; an unknown key anywhere is an error naming the
file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mrowa import geometry as geometry_mod
from mrowa.config import (Where, as_bool, as_float, as_int, as_str, as_time_s,
                          load_toml, reject_unknown, table, timed_choice)
from mrowa.firmware import gait
from mrowa.firmware.master import walk

SECTIONS = {"scenario", "geometry", "gait", "cluster", "master", "commands", "bus", "terrain",
            "model", "start", "host", "expect"}


@dataclass(frozen=True)
class GaitConfig:
    step: gait.StepParams = gait.StepParams(offset_y_mm=30.0)
    timing: gait.GaitTiming = field(default_factory=gait.GaitTiming)


COUPLINGS = ("windowed", "tight")
LOAD_RULES = ("hold", "mean", "extrapolate")
CONTACT_RULES = ("predict", "hold")
# the window the accuracy study chose (of 2, 5 and 10 ms): at 10 ms, the longest the
# master allows (half its 20 ms gait tick), the odometry's height drifts low, a foot's
# brief float unseen in a window; 5 ms holds the map on the walks and the course matrix,
# at 13 % of the cluster's speed (docs/cluster.md, "Windowed coupling")
DEFAULT_WINDOW_NS = 5_000_000
# [gait] bounds (docs/cluster.md, "Scenario files"): a stage lasts at most a minute, a
# step's offsets are at most the master's longest step (max_step_mm's bound), a foot is
# lifted at most this high, and then only if every leg reaches its lifted neutral foot
MAX_STAGE_MS = 60_000.0
MAX_OFFSET_MM = 100.0
MAX_LIFT_MM = 200.0


@dataclass(frozen=True)
class ClusterConfig:
    quantum_ns: int = 1_000_000
    # how the world and the legs trade (docs/node-link.md): "windowed", one exchange per
    # window, each leg integrating its own joints against the load the world reports
    # (held by `load`); "tight", the 1 ms torque exchange every quantum
    coupling: str = "windowed"
    window_ns: int = DEFAULT_WINDOW_NS
    load: str = "hold"
    contact: str = "predict"           # the foot switch in a window: predicted, or held


@dataclass(frozen=True)
class MasterConfig:
    gait_tick_ns: int = 20_000_000     # 50 Hz
    k_ticks: int = 10                  # bad ticks in a row before a leg is declared failed
    limits: walk.WalkLimits = walk.WalkLimits()
    watchdog_ms: int = 200             # the legs' receive timeout, set at start-up
    kp: float = 32.0                   # walking gains sent to the legs at start-up (8.8)
    kd: float = 3.0
    turn_kp: float = 12.0              # ... and while turning (firmware/master/central.py)
    turn_kd: float = 3.0
    imu: bool = True                   # the localisation module on CS6 (docs/imu.md)
    levelling: bool = True             # level the body on the IMU's attitude


@dataclass(frozen=True)
class BusConfig:
    crc: str                           # the CRC's catalogue name (or custom: parameters)
    bit_rate_hz: int = 1_000_000
    faults: tuple = ()                 # bus.faults.FaultSpec, in configured order


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    seed: int
    duration_s: float
    geometry: geometry_mod.Geometry
    gait: GaitConfig
    cluster: ClusterConfig
    master: MasterConfig
    commands: tuple[walk.Command, ...]
    bus: BusConfig
    terrain: Any                       # plant.terrain.Terrain
    model: Any                         # plant.model.ModelParams
    initial_pose: Any                  # plant.world.InitialPose
    raw: dict[str, Any]
    host: Any = None                   # host.session.HostSessionConfig, None without [host]
    expect: "Expect" = None            # [expect]; from_table fills it in (no table: Expect())

    @property
    def duration_ns(self) -> int:
        return int(round(self.duration_s * 1e9))


# The built-in default: a flat start, the 20 mm step, the 10° ramp (terrain in the
# [terrain] table); walk ahead over both: the tripod on the flat start, the wave gait
# (five feet down) from before the step to the plateau (docs/cluster.md)
DEFAULT_COMMANDS = ({"at_s": 0.5, "walk_mm": 450.0},
                    {"at_s": 0.5, "walk_mm": 1950.0, "gait": "wave"})


def _cluster(t: dict[str, Any], where: Where, gait_tick_ns: int) -> ClusterConfig:
    reject_unknown(t, {"quantum_us", "coupling", "window_ms", "load", "contact"}, where)
    q_us = as_int(t.get("quantum_us", 1000), where / "quantum_us", lo=100, hi=100_000)
    quantum = q_us * 1000
    coupling = as_str(t.get("coupling", "windowed"), where / "coupling", set(COUPLINGS))
    load = as_str(t.get("load", "hold"), where / "load", set(LOAD_RULES))
    contact = as_str(t.get("contact", "predict"), where / "contact", set(CONTACT_RULES))
    if "window_ms" in t:
        window = as_int(t["window_ms"], where / "window_ms", lo=1, hi=1000) * 1_000_000
        if window % quantum:
            raise (where / "window_ms").error(
                f"{window // 1_000_000} ms is not a whole number of {q_us} µs quanta")
        # the master reads at its gait tick what the legs answered at the one before; a
        # window of at most half a tick lets the world run the master a window ahead of
        # the legs and still have those answers (docs/node-link.md)
        if 2 * window > gait_tick_ns:
            raise (where / "window_ms").error(
                f"{window // 1_000_000} ms is more than half the gait tick "
                f"({gait_tick_ns / 1e6:g} ms)")
    else:                                # the default, in whole quanta, within that bound
        window = max(quantum, min(DEFAULT_WINDOW_NS, gait_tick_ns // 2) // quantum * quantum)
    return ClusterConfig(quantum, coupling, window, load, contact)


def _master(t: dict[str, Any], where: Where, g: GaitConfig) -> MasterConfig:
    reject_unknown(t, {"gait_tick_hz", "k_ticks", "max_step_mm", "max_turn_deg", "watchdog_ms",
                       "kp", "kd", "turn_kp", "turn_kd", "imu", "levelling"}, where)
    hz = as_float(t.get("gait_tick_hz", 50.0), where / "gait_tick_hz", lo=1.0, hi=1000.0)
    tick_ns = int(round(1e9 / hz))            # the tick period, rounded to whole ns
    k = as_int(t.get("k_ticks", 10), where / "k_ticks", lo=1, hi=1000)
    wd = as_int(t.get("watchdog_ms", 200), where / "watchdog_ms", lo=1, hi=10_000)
    limits = walk.WalkLimits(
        as_float(t.get("max_step_mm", 30.0), where / "max_step_mm", positive=True, hi=100.0),
        as_float(t.get("max_turn_deg", 10.0), where / "max_turn_deg", positive=True, hi=30.0),
        g.step.offset_up_mm,
    )
    kp = as_float(t.get("kp", 32.0), where / "kp", lo=0.0, hi=127.99)
    kd = as_float(t.get("kd", 3.0), where / "kd", lo=0.0, hi=127.99)
    tkp = as_float(t.get("turn_kp", 12.0), where / "turn_kp", lo=0.0, hi=127.99)
    tkd = as_float(t.get("turn_kd", 3.0), where / "turn_kd", lo=0.0, hi=127.99)
    imu = as_bool(t.get("imu", True), where / "imu")
    levelling = as_bool(t.get("levelling", True), where / "levelling")
    if levelling and not imu:
        raise (where / "levelling").error("levelling needs the IMU: set imu = true, or levelling = false")
    return MasterConfig(tick_ns, k, limits, wd, kp, kd, tkp, tkd, imu, levelling)


def _bus(t: dict[str, Any], where: Where) -> BusConfig:
    from mrowa.bus.faults import parse_faults
    from mrowa.firmware.protocol.crc import DEFAULT_NAME, parse_crc
    reject_unknown(t, {"crc", "bit_rate_hz", "faults"}, where)
    crc = parse_crc(t.get("crc", DEFAULT_NAME), where / "crc")
    rate = as_int(t.get("bit_rate_hz", 1_000_000), where / "bit_rate_hz", lo=1_000, hi=25_000_000)
    faults = tuple(parse_faults(t.get("faults", []), where / "faults"))
    name = crc.name if not crc.name.startswith("custom") else t["crc"]
    return BusConfig(name if isinstance(name, str) else crc.name, rate, faults)


def _start(t: dict[str, Any], where: Where):
    from mrowa.plant.mechanics import InitialPose
    reject_unknown(t, {"x_mm", "y_mm", "yaw_deg"}, where)
    # the terrain bounds the position (checked with the robot's footprint in from_table);
    # this bound only keeps the numbers sane before that check
    return InitialPose(as_float(t.get("x_mm", 0.0), where / "x_mm", lo=-1e7, hi=1e7),
                       as_float(t.get("y_mm", 0.0), where / "y_mm", lo=-1e7, hi=1e7),
                       as_float(t.get("yaw_deg", 0.0), where / "yaw_deg", lo=-180, hi=180))


def _pose(t: Any, where: Where) -> gait.BodyPose:
    t = table(t, where)
    reject_unknown(t, {"roll_deg", "pitch_deg", "height_mm"}, where)
    return gait.BodyPose(
        math.radians(as_float(t.get("roll_deg", 0.0), where / "roll_deg", lo=-20, hi=20)),
        math.radians(as_float(t.get("pitch_deg", 0.0), where / "pitch_deg", lo=-20, hi=20)),
        as_float(t.get("height_mm", 0.0), where / "height_mm", lo=-50, hi=50))


def _gait_name(t: dict[str, Any], where: Where, kind: str) -> str:
    if "gait" not in t:
        return walk.TRIPOD
    if kind not in ("walk_mm", "turn_deg"):
        raise (where / "gait").error("only a walk_mm or turn_deg command takes a gait")
    name = as_str(t["gait"], where / "gait")
    if name not in walk.GAITS:
        raise (where / "gait").error(f"expected one of {', '.join(walk.GAITS)}, got {name!r}")
    return name


def _commands(items: Any, where: Where) -> tuple[walk.Command, ...]:
    if not isinstance(items, list):
        raise where.error("expected an array of tables [[commands]]")
    kinds = ("walk_mm", "turn_deg", "pose", "stop")
    out = []
    for i, t in enumerate(items):
        w = where / i
        t = table(t, w)
        at_ns, k = timed_choice(t, w, kinds, extra={"gait"})
        g = _gait_name(t, w, k)
        if k == "walk_mm":
            out.append(walk.Command(at_ns, walk.WALK,
                                    distance_mm=as_float(t[k], w / k, lo=-100_000, hi=100_000),
                                    direction_deg=as_float(t.get("direction_deg", 0.0),
                                                           w / "direction_deg", lo=-180, hi=180),
                                    gait=g))
        elif k == "turn_deg":
            out.append(walk.Command(at_ns, walk.TURN, angle_deg=as_float(t[k], w / k,
                                                                          lo=-3600, hi=3600),
                                    gait=g))
        elif k == "pose":
            out.append(walk.Command(at_ns, walk.POSE, pose=_pose(t[k], w / k)))
        else:
            if t[k] is not True:
                raise (w / k).error("write stop = true")
            out.append(walk.Command(at_ns, walk.STOP))
    return tuple(out)


def _gait(t: dict[str, Any], where: Where, geom: geometry_mod.Geometry) -> GaitConfig:
    keys = {"offset_x_mm", "offset_y_mm", "alpha_z_deg", "offset_up_mm", "stroke_ms", "lift_ms"}
    reject_unknown(t, keys, where)
    d = GaitConfig()
    step = gait.StepParams(
        as_float(t.get("offset_x_mm", d.step.offset_x_mm), where / "offset_x_mm",
                 lo=-MAX_OFFSET_MM, hi=MAX_OFFSET_MM),
        as_float(t.get("offset_y_mm", d.step.offset_y_mm), where / "offset_y_mm",
                 lo=-MAX_OFFSET_MM, hi=MAX_OFFSET_MM),
        math.radians(as_float(t.get("alpha_z_deg", math.degrees(d.step.alpha_z_rad)),
                              where / "alpha_z_deg", lo=-45, hi=45)),
        as_float(t.get("offset_up_mm", d.step.offset_up_mm), where / "offset_up_mm", lo=0.0,
                 hi=MAX_LIFT_MM),
    )
    _check_lift(geom, step.offset_up_mm, where / "offset_up_mm")
    timing = gait.GaitTiming(
        int(round(as_float(t.get("stroke_ms", d.timing.stroke_ns / 1e6), where / "stroke_ms",
                           positive=True, hi=MAX_STAGE_MS) * 1e6)),
        int(round(as_float(t.get("lift_ms", d.timing.lift_ns / 1e6), where / "lift_ms",
                           positive=True, hi=MAX_STAGE_MS) * 1e6)),
    )
    return GaitConfig(step, timing)


def _check_lift(geom: geometry_mod.Geometry, up_mm: float, where: Where) -> None:
    """Every leg must reach its neutral foot lifted by `up_mm`: a swing goes there."""
    from mrowa.firmware.kinematics import KinematicsError, ik
    for leg in geom.legs:
        x, y, z = leg.neutral_foot_mm
        try:
            ik(leg, (x, y, z + up_mm))
        except KinematicsError as e:
            raise where.error(f"leg {leg.leg} cannot lift its foot {up_mm:g} mm: "
                              f"{e.limit}") from None


def from_table(raw: dict[str, Any], source: str) -> Scenario:
    where = Where(source)
    reject_unknown(raw, SECTIONS, where)
    head = table(raw.get("scenario", {}), where / "scenario")
    reject_unknown(head, {"name", "seed", "duration_s"}, where / "scenario")
    name = as_str(head.get("name", "default"), where / "scenario" / "name")
    seed = as_int(head.get("seed", 1), where / "scenario" / "seed", lo=0, hi=2**63 - 1)
    duration = as_time_s(head.get("duration_s", 180.0), where / "scenario" / "duration_s",
                         positive=True)
    geo_over = table(raw.get("geometry", {}), where / "geometry")
    geom = geometry_mod.load(geo_over, where / "geometry")
    g = _gait(table(raw.get("gait", {}), where / "gait"), where / "gait", geom)
    master = _master(table(raw.get("master", {}), where / "master"), where / "master", g)
    cluster = _cluster(table(raw.get("cluster", {}), where / "cluster"), where / "cluster",
                       master.gait_tick_ns)
    cmds = _commands(raw.get("commands", list(DEFAULT_COMMANDS)), where / "commands")
    bus = _bus(table(raw.get("bus", {}), where / "bus"), where / "bus")
    from mrowa.plant import model as model_mod, terrain as terrain_mod
    terrain = terrain_mod.load(table(raw["terrain"], where / "terrain") if "terrain" in raw
                               else None, where / "terrain")
    model = model_mod.load_params(table(raw.get("model", {}), where / "model") or None,
                                  where / "model")
    start = _start(table(raw.get("start", {}), where / "start"), where / "start")
    # the world makes the same check when it puts the robot down: made here, a robot off
    # the terrain is an error of the file before any process starts
    model_mod.check_start(start, geom, model, terrain, where / "start")
    host = None
    if "host" in raw:
        from mrowa.host.session import parse_host_session
        host = parse_host_session(raw["host"], where / "host")
    expect = _expect(raw, where / "expect")
    return Scenario(name, source, seed, duration, geom, g, cluster, master, cmds, bus, terrain,
                    model, start, raw, host, expect)


# -- [expect]: what a good run of the scenario is (docs/cluster.md "Run outcomes") ----------

@dataclass(frozen=True)
class Expect:
    """The bounds a run is judged by (mrowa/cluster/outcome.py); None is unbounded. Falls
    and halts are allowances, 0 without a table: a run that falls or halts has failed
    unless its scenario says it may. Distance and heading are judged on a run that
    reached its end (the scenario's duration, or its commands done), the rest always."""

    falls: int = 0                     # falls allowed
    halts: int = 0                     # the master stopping the walk (0 or 1: it stops once)
    min_distance_mm: float | None = None     # the body's displacement, its starting frame
    max_distance_mm: float | None = None
    min_heading_deg: float | None = None     # its yaw change, unwrapped
    max_heading_deg: float | None = None
    min_margin_mm: float | None = None       # the least static stability margin
    stated: bool = False               # the scenario has an [expect] table


EXPECT_KEYS = ("falls", "halts", "min_distance_mm", "max_distance_mm", "min_heading_deg",
               "max_heading_deg", "min_margin_mm")
# the default course's good run: no fall, no halt, up the ramp onto the plateau (2.369 m
# walked of the 2.4 m commanded; a stall on the ramp ends short of 2.1 m), the heading kept
# within 20° (the tight reference ends at -17.1°, windowed at +0.2°). The stability margin
# is not bounded: the course dips below zero (-6.0 mm at 119 gait ticks, docs/cluster.md),
# a known open item
DEFAULT_EXPECT = {"falls": 0, "halts": 0, "min_distance_mm": 2200.0, "max_distance_mm": 2600.0,
                  "min_heading_deg": -20.0, "max_heading_deg": 20.0}


def _expect(raw: dict[str, Any], where: Where) -> Expect:
    if "expect" not in raw:
        return Expect()
    t = table(raw["expect"], where)
    reject_unknown(t, set(EXPECT_KEYS), where)
    kw: dict[str, Any] = {"stated": True}
    if "falls" in t:
        kw["falls"] = as_int(t["falls"], where / "falls", lo=0, hi=1_000_000)
    if "halts" in t:
        kw["halts"] = as_int(t["halts"], where / "halts", lo=0, hi=1)
    for key in EXPECT_KEYS[2:]:          # the bounds: mm or degrees, far past any walk
        if key in t:
            kw[key] = as_float(t[key], where / key, lo=-1e6, hi=1e6)
    for k in ("distance_mm", "heading_deg"):
        lo, hi = kw.get(f"min_{k}"), kw.get(f"max_{k}")
        if lo is not None and hi is not None and lo > hi:
            raise (where / f"max_{k}").error(f"{hi:g} is below min_{k} = {lo:g}")
    return Expect(**kw)


def load(path: str) -> Scenario:
    return from_table(load_toml(path), path)


def default() -> Scenario:
    return from_table({"expect": DEFAULT_EXPECT}, "built-in default scenario")
