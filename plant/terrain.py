"""The ground the robot walks on, as data: a scenario's [terrain] table → an exact
ground-truth height function and the MuJoCo height field sampled from it.

Features add up: each contributes a height over its region (a step raises everything
beyond its edge, a ramp rises linearly over its length and then holds, a box raises a
rectangle, flat lifts everything). World frame: Z up; the robot starts at the origin
walking along +Y (docs/world.md). Lengths in mm, angles in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from mrowa.config import (Where, as_float, as_floats, as_range, as_str, reject_unknown, table)

DEFAULTS_NAME = "mrowa/data/terrain.toml"
KINDS = ("flat", "step", "ramp", "box")
DIRECTIONS = ("+x", "-x", "+y", "-y")
MAX_GRID_POINTS = 4_000_000      # ~16 MB of float32 elevation: more is a typo, not a plan
MAX_HEIGHT_MM = 2000.0
MAX_EXTENT_MM = 1e7                # 10 km: a bound on every position, so the grid arithmetic stays finite
# The height field is cut into strips along Y, each its own MuJoCo hfield with its own
# height range: a body geom above a strip's highest point is dismissed at once, and the
# broadphase skips strips the robot is not over. One field spanning the ramp would make
# MuJoCo test every cell under the body plate every step (~40 % of the step's cost).
TILE_MM = 200.0
_KEYS = {"cell_mm", "x_range_mm", "y_range_mm", "base_depth_mm", "features"}
_FEATURE_KEYS = {
    "flat": {"kind", "height_mm"},
    "step": {"kind", "direction", "start_mm", "height_mm"},
    "ramp": {"kind", "direction", "start_mm", "slope_deg", "length_mm"},
    "box": {"kind", "center_mm", "size_mm", "height_mm"},
}
_REQUIRED = {k: v - {"direction"} for k, v in _FEATURE_KEYS.items()}   # direction: "+y"


@dataclass(frozen=True)
class Feature:
    kind: str
    height_mm: float = 0.0           # flat, step, box
    direction: str = "+y"            # step, ramp: the way the feature rises
    start_mm: float = 0.0            # step, ramp: edge position along the direction
    slope_deg: float = 0.0           # ramp
    length_mm: float = 0.0           # ramp: horizontal length of the rise
    center_mm: tuple[float, float] = (0.0, 0.0)   # box
    size_mm: tuple[float, float] = (0.0, 0.0)     # box: full extents in X, Y

    def height_mm_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.kind == "flat":
            return np.full(np.broadcast(x, y).shape, self.height_mm)
        if self.kind == "box":
            cx, cy = self.center_mm
            inside = (np.abs(x - cx) <= self.size_mm[0] / 2) & (np.abs(y - cy) <= self.size_mm[1] / 2)
            return np.where(inside, self.height_mm, 0.0)
        s = self.along(x, y)
        if self.kind == "step":
            return np.where(s >= self.start_mm, self.height_mm, 0.0)
        # ramp
        run = np.clip(s - self.start_mm, 0.0, self.length_mm)
        return run * math.tan(math.radians(self.slope_deg))


    def along(self, x, y):
        """A step's or ramp's coordinate s along its direction (its edge at start_mm)."""
        axis = x if self.direction[1] == "x" else y
        return axis if self.direction[0] == "+" else -axis


@dataclass(frozen=True)
class HField:
    """The height field as MuJoCo wants it (SI). Node (r, c) sits at
    x = x_lo + c·cell, y = y_lo + r·cell; `normalised` is (nrow, ncol) in [0, 1],
    row 0 at the low y, and the surface is z0 + normalised · elevation_z."""

    nrow: int
    ncol: int
    radius_x_m: float
    radius_y_m: float
    elevation_z_m: float
    base_z_m: float
    center_x_m: float
    center_y_m: float
    z0_m: float
    normalised: np.ndarray


@dataclass(frozen=True)
class Terrain:
    cell_mm: float
    x_range_mm: tuple[float, float]
    y_range_mm: tuple[float, float]
    base_depth_mm: float
    features: tuple[Feature, ...]

    @property
    def shape(self) -> tuple[int, int]:
        """(nrow, ncol): rows along Y, columns along X."""
        return (_count(self.y_range_mm, self.cell_mm), _count(self.x_range_mm, self.cell_mm))

    def grid_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """Node coordinates: xs (ncol,), ys (nrow,)."""
        nrow, ncol = self.shape
        xs = self.x_range_mm[0] + self.cell_mm * np.arange(ncol)
        ys = self.y_range_mm[0] + self.cell_mm * np.arange(nrow)
        return xs, ys

    def height_mm(self, x_mm, y_mm):
        """The exact ground height (mm) at (x, y) (mm); scalars or numpy arrays. Outside
        the terrain's extent the features continue (the height field does not)."""
        x = np.asarray(x_mm, dtype=float)
        y = np.asarray(y_mm, dtype=float)
        h = np.zeros(np.broadcast(x, y).shape)
        for f in self.features:
            h = h + f.height_mm_at(x, y)
        return float(h) if h.ndim == 0 else h

    def over_ramp(self, x_mm: float, y_mm: float) -> bool:
        """(x, y) is over a ramp or past its start (its rise, or the plateau it leads to)."""
        return any(f.kind == "ramp" and f.along(x_mm, y_mm) >= f.start_mm for f in self.features)

    def edge_mask(self, x_mm, y_mm, half_width_mm: float, reach_mm: float) -> np.ndarray:
        """For square cells centred at (x, y) of the given half width: True where a foot of
        radius `reach_mm` standing in the cell can touch a step's or box's edge — the
        height field's band that smooths it, one terrain cell on the low side. There the
        ground under a foot is not one height ("cells straddling the step's edge")."""
        x, y = np.broadcast_arrays(np.asarray(x_mm, dtype=float), np.asarray(y_mm, dtype=float))
        out = np.zeros(x.shape, dtype=bool)
        w = half_width_mm + reach_mm
        c = self.cell_mm
        for f in self.features:
            if f.kind == "step":
                s = f.along(x, y)
                lo, hi = (f.start_mm - c, f.start_mm) if f.height_mm >= 0 else (f.start_mm, f.start_mm + c)
                out |= (s + w >= lo) & (s - w <= hi)
            elif f.kind == "box":
                cx, cy = f.center_mm
                hx, hy = f.size_mm[0] / 2, f.size_mm[1] / 2
                near_x = (np.abs(np.abs(x - cx) - hx) <= w + c) & (np.abs(y - cy) <= hy + w + c)
                near_y = (np.abs(np.abs(y - cy) - hy) <= w + c) & (np.abs(x - cx) <= hx + w + c)
                out |= near_x | near_y
        return out

    def contains(self, x_mm: float, y_mm: float) -> bool:
        return (self.x_range_mm[0] <= x_mm <= self.x_range_mm[1]
                and self.y_range_mm[0] <= y_mm <= self.y_range_mm[1])

    def heights_mm(self) -> np.ndarray:
        """(nrow, ncol) heights at the nodes."""
        xs, ys = self.grid_mm()
        return self.height_mm(xs[None, :], ys[:, None])

    def hfield(self) -> HField:
        """The whole grid as one height field."""
        cached = self.__dict__.get("_hfield")
        if cached is None:
            cached = self._hfield_rows(self.heights_mm(), 0)
            object.__setattr__(self, "_hfield", cached)    # frozen dataclass: cache by hand
        return cached

    def hfield_tiles(self) -> tuple[HField, ...]:
        """The grid as strips along Y of about TILE_MM, neighbours sharing their
        boundary row of nodes, so the surface is continuous across them."""
        cached = self.__dict__.get("_tiles")
        if cached is None:
            h = self.heights_mm()
            nrow = h.shape[0]
            step = max(1, int(round(TILE_MM / self.cell_mm)))
            starts = list(range(0, nrow - 1, step))
            cached = tuple(self._hfield_rows(h[r0:min(r0 + step, nrow - 1) + 1], r0) for r0 in starts)
            object.__setattr__(self, "_tiles", cached)
        return cached

    def _hfield_rows(self, h: np.ndarray, row0: int) -> HField:
        lo, hi = float(h.min()), float(h.max())
        span = hi - lo
        # MuJoCo needs elevation_z > 0; a flat field is all zeros over any span
        norm = (h - lo) / span if span > 0 else np.zeros_like(h)
        nrow, ncol = h.shape
        (x0, x1) = self.x_range_mm
        y0 = self.y_range_mm[0] + row0 * self.cell_mm
        y1 = y0 + (nrow - 1) * self.cell_mm
        return HField(nrow=nrow, ncol=ncol,
                      radius_x_m=(x1 - x0) / 2e3, radius_y_m=(y1 - y0) / 2e3,
                      elevation_z_m=(span if span > 0 else 1.0) / 1e3,
                      base_z_m=self.base_depth_mm / 1e3,
                      center_x_m=(x0 + x1) / 2e3, center_y_m=(y0 + y1) / 2e3, z0_m=lo / 1e3,
                      normalised=np.ascontiguousarray(norm, dtype=np.float32))

    def as_json(self) -> dict[str, Any]:
        return {
            "cell_mm": self.cell_mm, "x_range_mm": list(self.x_range_mm),
            "y_range_mm": list(self.y_range_mm), "base_depth_mm": self.base_depth_mm,
            "features": [_feature_json(f) for f in self.features],
        }


def _feature_json(f: Feature) -> dict[str, Any]:
    out: dict[str, Any] = {"kind": f.kind}
    for k in sorted(_FEATURE_KEYS[f.kind] - {"kind"}):
        v = getattr(f, k)
        out[k] = list(v) if isinstance(v, tuple) else v
    return out


def _count(rng: tuple[float, float], cell: float) -> int:
    return int(round((rng[1] - rng[0]) / cell)) + 1


def _feature(raw: Any, where: Where) -> Feature:
    raw = table(raw, where)
    if "kind" not in raw:
        raise (where / "kind").error(f"missing (one of {', '.join(KINDS)})")
    kind = as_str(raw["kind"], where / "kind", set(KINDS))
    reject_unknown(raw, _FEATURE_KEYS[kind], where)
    for k in sorted(_REQUIRED[kind]):
        if k not in raw:
            raise (where / k).error(f"missing (a {kind} needs {', '.join(sorted(_REQUIRED[kind] - {'kind'}))})")
    args: dict[str, Any] = {"kind": kind}
    if "height_mm" in raw:
        args["height_mm"] = as_float(raw["height_mm"], where / "height_mm",
                                     lo=-MAX_HEIGHT_MM, hi=MAX_HEIGHT_MM)
    if "direction" in raw:
        args["direction"] = as_str(raw["direction"], where / "direction", set(DIRECTIONS))
    if "start_mm" in raw:
        args["start_mm"] = as_float(raw["start_mm"], where / "start_mm",
                                    lo=-MAX_EXTENT_MM, hi=MAX_EXTENT_MM)
    if kind == "ramp":
        args["slope_deg"] = as_float(raw["slope_deg"], where / "slope_deg", lo=-45.0, hi=45.0)
        args["length_mm"] = as_float(raw["length_mm"], where / "length_mm", positive=True)
        rise = abs(args["length_mm"] * math.tan(math.radians(args["slope_deg"])))
        if rise > MAX_HEIGHT_MM:
            raise (where / "length_mm").error(
                f"the ramp rises {rise:.0f} mm, more than {MAX_HEIGHT_MM:.0f} mm")
    if kind == "box":
        args["center_mm"] = as_floats(raw["center_mm"], 2, where / "center_mm")
        for i, c in enumerate(args["center_mm"]):
            if abs(c) > MAX_EXTENT_MM:
                raise (where / "center_mm" / i).error(f"must be within ±{MAX_EXTENT_MM:g}, got {c!r}")
        size = as_floats(raw["size_mm"], 2, where / "size_mm")
        for i, s in enumerate(size):
            if not 0 < s <= 2 * MAX_EXTENT_MM:
                raise (where / "size_mm" / i).error(f"must be > 0 and <= {2 * MAX_EXTENT_MM:g}, got {s!r}")
        args["size_mm"] = size
    return Feature(**args)


def build(raw: Any, where: Where) -> Terrain:
    """Validate a [terrain] table into a Terrain."""
    raw = table(raw, where)
    reject_unknown(raw, _KEYS, where)
    for k in ("cell_mm", "x_range_mm", "y_range_mm"):
        if k not in raw:
            raise (where / k).error("missing")
    cell = as_float(raw["cell_mm"], where / "cell_mm", lo=1.0, hi=100.0)
    ranges = {}
    for k in ("x_range_mm", "y_range_mm"):
        lo, hi = as_range(raw[k], where / k)
        if not -MAX_EXTENT_MM <= lo < hi <= MAX_EXTENT_MM:
            raise (where / k).error(f"must lie within ±{MAX_EXTENT_MM:g} mm, got {raw[k]!r}")
        n = (hi - lo) / cell
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise (where / k).error(f"the extent {hi - lo:g} mm is not a whole number of "
                                    f"cells of {cell:g} mm")
        if not (lo <= 0.0 <= hi):
            raise (where / k).error("must contain 0: the robot starts at the origin")
        ranges[k] = (lo, hi)
    base = as_float(raw.get("base_depth_mm", 50.0), where / "base_depth_mm", positive=True,
                    hi=MAX_HEIGHT_MM)
    feats = raw.get("features", [])
    if not isinstance(feats, list):
        raise (where / "features").error(
            f"expected an array of tables ([[terrain.features]]), got {type(feats).__name__}")
    features = tuple(_feature(f, where / "features" / i) for i, f in enumerate(feats))
    t = Terrain(cell, ranges["x_range_mm"], ranges["y_range_mm"], base, features)
    nrow, ncol = t.shape
    if nrow * ncol > MAX_GRID_POINTS:
        raise (where / "cell_mm").error(
            f"{nrow} × {ncol} = {nrow * ncol} height-field points, more than {MAX_GRID_POINTS}")
    return t


def default_table() -> dict[str, Any]:
    import tomllib
    text = resources.files("mrowa").joinpath("data/terrain.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)["terrain"]


def load(raw: dict[str, Any] | None = None, where: Where | None = None) -> Terrain:
    """A scenario's [terrain] table (replacing the default as a whole: terrains do not
    merge feature by feature), or the default terrain if None."""
    if raw is None:
        return build(default_table(), Where(DEFAULTS_NAME, "terrain"))
    return build(raw, where or Where("<terrain>"))


_DEFAULT: Terrain | None = None


def default() -> Terrain:
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load()
    return _DEFAULT


def flat(cell_mm: float = 10.0, half_width_mm: float = 1000.0) -> Terrain:
    """A flat floor around the origin (tests, benches)."""
    return Terrain(cell_mm, (-half_width_mm, half_width_mm), (-half_width_mm, half_width_mm),
                   50.0, ())
