"""The robot's geometry as data: mrowa/data/geometry.toml, overridable by a scenario's
[geometry] table. Validated strictly; every leg must reach its neutral foot."""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from typing import Any

from mrowa.config import (Where, as_float, as_floats, as_range, deep_merge, load_toml,
                          reject_unknown, table)
from mrowa.firmware.kinematics import KinematicsError, LegGeometry, ik

LEG_IDS = (1, 2, 3, 4, 5, 6)
_BODY_KEYS = {"a1_mm", "a2_mm", "a3_mm"}
_LEG_KEYS = {"d1_mm", "d2_mm", "d3_mm", "q1_range_deg", "q2_range_deg", "q3_range_deg",
             "neutral_foot_mm"}
_PER_LEG_KEYS = {"q1_range_deg", "q2_range_deg", "q3_range_deg", "neutral_foot_mm"}
DEFAULTS_NAME = "mrowa/data/geometry.toml"
# bounds on every length (mm) and joint-range end (deg): the robot is a tabletop one
# (the defaults are 30..110 mm); beyond these numbers the world's model is not a robot
MAX_LENGTH_MM = 1000.0
MAX_JOINT_DEG = 180.0


@dataclass(frozen=True)
class Geometry:
    a1_mm: float
    a2_mm: float
    a3_mm: float
    d1_mm: float
    d2_mm: float
    d3_mm: float
    legs: tuple[LegGeometry, ...]      # legs[i - 1] is leg i

    def leg(self, i: int) -> LegGeometry:
        return self.legs[i - 1]

    def as_json(self) -> dict[str, Any]:
        return {
            "a1": self.a1_mm, "a2": self.a2_mm, "a3": self.a3_mm,
            "d1": self.d1_mm, "d2": self.d2_mm, "d3": self.d3_mm,
            "units": "mm, deg",
            "legs": [{
                "leg": g.leg,
                "l1": g.l1_mm, "l2": g.l2_mm,
                "rot_z_pi": g.rot_z_pi,
                "joint_ranges_deg": g.joint_ranges_deg,
                "neutral_foot_mm": list(g.neutral_foot_mm),
            } for g in self.legs],
        }


def default_table() -> dict[str, Any]:
    text = resources.files("mrowa").joinpath("data/geometry.toml").read_text(encoding="utf-8")
    import tomllib
    return tomllib.loads(text)


def mount_of(leg: int, a1: float, a2: float, a3: float) -> tuple[float, float, bool]:
    """(l1, l2, rot_z_pi) of leg 1..6 per Eq. (1): legs 1-3 at -X turned by π,
    legs 4-6 at +X; legs 1 and 4 at +Y (l2 = a3), 2 and 5 at 0, 3 and 6 at -Y."""
    side = -1.0 if leg <= 3 else 1.0
    row = (leg - 1) % 3          # 0: the +Y pair, 1: the middle pair, 2: the -Y pair
    l1 = side * (a2 if row == 1 else a1)
    l2 = (a3, 0.0, -a3)[row]
    return l1, l2, leg <= 3


def build(raw: dict[str, Any], where: Where) -> Geometry:
    """Validate a full geometry table (defaults already merged) and build it."""
    reject_unknown(raw, {"body", "leg", "legs"}, where)
    body = table(raw.get("body", {}), where / "body")
    leg = table(raw.get("leg", {}), where / "leg")
    per_leg = table(raw.get("legs", {}), where / "legs")
    reject_unknown(body, _BODY_KEYS, where / "body")
    reject_unknown(leg, _LEG_KEYS, where / "leg")
    for k in _BODY_KEYS:
        if k not in body:
            raise (where / "body" / k).error("missing")
    for k in _LEG_KEYS:
        if k not in leg:
            raise (where / "leg" / k).error("missing")
    a1, a2, a3 = (as_float(body[k], where / "body" / k, lo=0.0, hi=MAX_LENGTH_MM)
                  for k in ("a1_mm", "a2_mm", "a3_mm"))
    d1 = as_float(leg["d1_mm"], where / "leg" / "d1_mm", lo=0.0, hi=MAX_LENGTH_MM)
    d2 = as_float(leg["d2_mm"], where / "leg" / "d2_mm", positive=True, hi=MAX_LENGTH_MM)
    d3 = as_float(leg["d3_mm"], where / "leg" / "d3_mm", positive=True, hi=MAX_LENGTH_MM)
    for k in per_leg:
        if k not in {str(i) for i in LEG_IDS}:
            raise (where / "legs" / k).error("unknown leg (legs are 1..6)")
    legs = []
    for i in LEG_IDS:
        over = table(per_leg.get(str(i), {}), where / "legs" / str(i))
        reject_unknown(over, _PER_LEG_KEYS, where / "legs" / str(i))
        merged = {k: over.get(k, leg[k]) for k in _PER_LEG_KEYS}
        ranges = []
        for j in (1, 2, 3):
            key = f"q{j}_range_deg"
            kw = (where / "legs" / str(i) / key) if key in over else (where / "leg" / key)
            lo, hi = as_range(merged[key], kw)
            if not -MAX_JOINT_DEG <= lo < hi <= MAX_JOINT_DEG:
                raise kw.error(f"must lie within [-{MAX_JOINT_DEG:g}, {MAX_JOINT_DEG:g}] deg, "
                               f"got {merged[key]!r}")
            ranges.append((math.radians(lo), math.radians(hi)))
        q1lo, q1hi = ranges[0]
        if not (-math.pi / 2 < q1lo and q1hi < math.pi / 2):
            k = "q1_range_deg"
            raise ((where / "legs" / str(i) / k) if k in over else (where / "leg" / k)).error(
                "q1 must stay inside (-90, 90) deg: beyond it the leg hits the body")
        nk = "neutral_foot_mm"
        nwhere = (where / "legs" / str(i) / nk) if nk in over else (where / "leg" / nk)
        neutral = as_floats(merged[nk], 3, nwhere)
        l1, l2, rz = mount_of(i, a1, a2, a3)
        g = LegGeometry(leg=i, l1_mm=l1, l2_mm=l2, rot_z_pi=rz, d1_mm=d1, d2_mm=d2, d3_mm=d3,
                        joint_ranges_rad=tuple(ranges), neutral_foot_mm=neutral)
        try:
            ik(g, neutral)
        except KinematicsError as e:
            raise nwhere.error(f"leg {i} cannot reach its neutral foot position: {e.limit}") from None
        legs.append(g)
    return Geometry(a1, a2, a3, d1, d2, d3, tuple(legs))


def load(override: dict[str, Any] | None = None, where: Where | None = None) -> Geometry:
    """The default geometry with an optional override table (a scenario's [geometry]);
    `where` names the override's file and key for error messages."""
    where = where or Where(DEFAULTS_NAME)
    raw = default_table()
    if override:
        reject_unknown(override, {"body", "leg", "legs"}, where)
        raw = deep_merge(raw, override)
    return build(raw, where)


def load_file(path: str) -> Geometry:
    """A geometry file (tables body, leg, legs laid over the defaults), or a scenario
    file (validated whole; its [geometry] table is used)."""
    raw = load_toml(path)
    if set(raw) <= {"body", "leg", "legs"}:
        return load(raw, Where(path))
    from mrowa import scenario
    return scenario.from_table(raw, path).geometry


DEFAULT: Geometry | None = None


def default() -> Geometry:
    global DEFAULT
    if DEFAULT is None:
        DEFAULT = load()
    return DEFAULT
