"""Path planning over the host's height map (docs/host-link.md H10): a grid A* for the
robot's centre, with the terrain's cells turned into costs and obstacles from the step
height and the slope the robot can take.

- Terrain cells (the map's 20 mm cells, world frame) are **obstacles** where the ground
  rises more than `max_step_mm` above a mapped neighbour (8-neighbourhood), where it
  slopes more than `max_slope_deg` over both `SLOPE_BASE_CELLS` cells (100 mm) and twice
  that (a step's edge rises once, a ramp on: `terrain`), and where a foot struck
  something it could not step onto (`strikes`, host/navigator.py).
- The robot walks without turning (a hexapod steps in any direction), so its footprint,
  the feet's reach with their stride and a margin, keeps its heading: a centre cell is
  **blocked** when an obstacle lies inside the footprint around it (the obstacles dilated
  by the footprint's box in the world, which holds it at any heading). Its **cost** per
  cell length is 1, plus `unknown_cost` times the share of the footprint's cells no foot
  has touched yet, plus the worst step and slope under the footprint as a share of their
  limits: known, level ground is preferred, unknown ground is not refused.
- A* over the centre cells, 8-connected, no corner cut past a blocked cell, the octile
  distance as heuristic (admissible: no cell costs less than 1). A path never enters a
  blocked cell from a free one; a start that is blocked (the robot stands too near
  something it has just found) may leave through blocked cells, at `ESCAPE_COST` times
  their cost, so the way out is the shortest. Ties are broken by insertion order: the
  same map gives the same path.
- The cells are then cut to waypoints by line of sight (a shortcut may cross only free
  cells no dearer than the cells it replaces), so open ground gives a straight line
  rather than an 8-connected staircase.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

SLOPE_BASE_CELLS = 5          # 100 mm at 20 mm cells
ESCAPE_COST = 10.0
SQRT2 = math.sqrt(2.0)
MOVES = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
         (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2))


@dataclass(frozen=True)
class RobotLimits:
    """What the robot can walk over, and how big it is (`limits_for` from a scenario)."""

    max_step_mm: float = 22.0        # the 20 mm step it climbs, + 2 mm of the map's noise
    max_slope_deg: float = 15.0      # the 10° ramp it climbs, with a margin
    half_width_mm: float = 210.0     # footprint about the centre, body X (lateral)
    half_length_mm: float = 190.0    # ... body Y (along), the stride included
    unknown_cost: float = 0.5        # extra cost of ground no foot has touched
    step_cost: float = 1.0           # extra cost at the step limit (linear below it)
    slope_cost: float = 1.0          # extra cost at the slope limit


def limits_for(geometry, foot_radius_mm: float, max_step_mm: float, offset_up_mm: float,
               margin_mm: float = 20.0) -> RobotLimits:
    """The footprint from the neutral feet (every leg), a stride of `max_step_mm` each way
    along and across, the foot's radius and `margin_mm`; the step limit 2 mm above the
    20 mm step the robot is known to climb (the map's noise at a step), and at least
    8 mm below its foot lift `offset_up_mm`: a foot lifted 30 mm that meets a face it
    cannot clear touches it 23-30 mm up (host/navigator.py, strikes)."""
    from mrowa.firmware.kinematics import leg_to_robot
    feet = np.array([leg_to_robot(g, g.neutral_foot_mm)[:2] for g in geometry.legs])
    reach = max_step_mm + foot_radius_mm + margin_mm
    step = max(5.0, min(22.0, offset_up_mm - 8.0))
    return RobotLimits(max_step_mm=step,
                       half_width_mm=float(np.abs(feet[:, 0]).max() + reach),
                       half_length_mm=float(np.abs(feet[:, 1]).max() + reach))


@dataclass(frozen=True)
class Grid:
    """A window of the map's cells: cell (i, j) spans [i·c, (i+1)·c) × [j·c, (j+1)·c) mm;
    arrays are indexed [j - j0, i - i0] (rows along +Y, as HeightMap.arrays)."""

    cell_mm: float
    i0: int
    j0: int
    nx: int
    ny: int

    @classmethod
    def around(cls, cell_mm: float, points_mm, pad_mm: float) -> "Grid":
        xs = [p[0] for p in points_mm]
        ys = [p[1] for p in points_mm]
        i0 = math.floor((min(xs) - pad_mm) / cell_mm)
        i1 = math.floor((max(xs) + pad_mm) / cell_mm)
        j0 = math.floor((min(ys) - pad_mm) / cell_mm)
        j1 = math.floor((max(ys) + pad_mm) / cell_mm)
        return cls(cell_mm, i0, j0, i1 - i0 + 1, j1 - j0 + 1)

    def index(self, x_mm: float, y_mm: float) -> tuple[int, int]:
        """(row, col) of the cell holding a point, clipped into the window."""
        c = min(max(math.floor(x_mm / self.cell_mm) - self.i0, 0), self.nx - 1)
        r = min(max(math.floor(y_mm / self.cell_mm) - self.j0, 0), self.ny - 1)
        return r, c

    def centre(self, rc: tuple[int, int]) -> tuple[float, float]:
        return ((rc[1] + self.i0 + 0.5) * self.cell_mm, (rc[0] + self.j0 + 0.5) * self.cell_mm)

    def heights(self, hmap) -> np.ndarray:
        """The map's cell means in this window, NaN where no foot has landed."""
        h = np.full((self.ny, self.nx), np.nan)
        for (i, j), v in hmap.cells.items():
            c, r = i - self.i0, j - self.j0
            if 0 <= r < self.ny and 0 <= c < self.nx:
                h[r, c] = v[1]
        return h


def _shifted(a: np.ndarray, dr: int, dc: int, fill) -> np.ndarray:
    """a moved by (dr, dc): out[r, c] = a[r - dr, c - dc], `fill` where that is outside."""
    out = np.full_like(a, fill)
    ny, nx = a.shape
    rs, rd = (slice(0, ny - dr), slice(dr, ny)) if dr >= 0 else (slice(-dr, ny), slice(0, ny + dr))
    cs, cd = (slice(0, nx - dc), slice(dc, nx)) if dc >= 0 else (slice(-dc, nx), slice(0, nx + dc))
    if rs.start < rs.stop and cs.start < cs.stop:
        out[rd, cd] = a[rs, cs]
    return out


def _rise(h: np.ndarray, known: np.ndarray, k: int, cell_mm: float, slope: bool) -> np.ndarray:
    """How far each cell stands above a mapped cell k cells away along a row, column or
    diagonal, at most (slope: as an angle, degrees); 0 where none is mapped or none is
    lower. Only the upper cell of a rise counts: a foot may stand at a wall's foot."""
    out = np.zeros_like(h)
    for dr, dc, d in MOVES:
        both = _shifted(known, k * dr, k * dc, False) & known
        v = np.maximum(h - _shifted(h, k * dr, k * dc, 0.0), 0.0)
        if slope:
            v = np.degrees(np.arctan(v / (k * cell_mm * d)))
        out = np.where(both, np.maximum(out, v), out)
    return out


def terrain(heights: np.ndarray, cell_mm: float, limits: RobotLimits):
    """Per terrain cell: (step_mm, slope_deg, obstacle). Step: how far the cell stands
    above its lowest mapped 8-neighbour. Slope: the steepest rise to a mapped cell
    SLOPE_BASE_CELLS away and to one twice as far, the smaller of the two: a ramp rises
    on over both, a step's edge (or a foot's reading on a face) once, so it is not read
    as a slope 100 mm around it. Both 0 where unknown."""
    known = np.isfinite(heights)
    h = np.where(known, heights, 0.0)
    step = _rise(h, known, 1, cell_mm, False)
    k = SLOPE_BASE_CELLS
    slope = np.minimum(_rise(h, known, k, cell_mm, True), _rise(h, known, 2 * k, cell_mm, True))
    obstacle = (step > limits.max_step_mm) | (slope > limits.max_slope_deg)
    return step, slope, obstacle


def _box(a: np.ndarray, hr: int, hc: int, op) -> np.ndarray:
    """op (np.maximum or np.add) over the (2hr+1) × (2hc+1) box around each cell
    (outside the window: 0 / False)."""
    out = a.copy()
    for dc in range(1, hc + 1):
        out = op(op(out, _shifted(a, 0, dc, 0)), _shifted(a, 0, -dc, 0))
    rows = out.copy()
    for dr in range(1, hr + 1):
        out = op(op(out, _shifted(rows, dr, 0, 0)), _shifted(rows, -dr, 0, 0))
    return out


def footprint_cells(limits: RobotLimits, cell_mm: float, yaw_deg: float) -> tuple[int, int]:
    """Half sizes in cells (rows, cols) of the world box that holds the footprint turned
    by the heading."""
    c, s = abs(math.cos(math.radians(yaw_deg))), abs(math.sin(math.radians(yaw_deg)))
    hx = c * limits.half_width_mm + s * limits.half_length_mm
    hy = s * limits.half_width_mm + c * limits.half_length_mm
    return math.ceil(hy / cell_mm), math.ceil(hx / cell_mm)


def centre_costs(heights: np.ndarray, obstacle: np.ndarray, step: np.ndarray, slope: np.ndarray,
                 cell_mm: float, limits: RobotLimits, yaw_deg: float = 0.0):
    """(cost, blocked) for the robot's centre in each cell (module docstring)."""
    hr, hc = footprint_cells(limits, cell_mm, yaw_deg)
    blocked = _box(obstacle, hr, hc, np.logical_or)
    unknown = _box((~np.isfinite(heights)).astype(float), hr, hc, np.add) / ((2 * hr + 1) * (2 * hc + 1))
    worst_step = _box(np.minimum(step / limits.max_step_mm, 1.0), hr, hc, np.maximum)
    worst_slope = _box(np.minimum(slope / limits.max_slope_deg, 1.0), hr, hc, np.maximum)
    cost = (1.0 + limits.unknown_cost * unknown + limits.step_cost * worst_step
            + limits.slope_cost * worst_slope)
    return cost, blocked


def astar(cost: np.ndarray, blocked: np.ndarray, start: tuple[int, int],
          goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """The cheapest 8-connected path of cells (row, col) from start to goal, both
    included, or None if there is none (module docstring: blocked cells, escape)."""
    ny, nx = cost.shape
    if blocked[goal] and goal != start:
        return None
    gr, gc = goal

    def h(r: int, c: int) -> float:
        dr, dc = abs(r - gr), abs(c - gc)
        return (dr + dc) + (SQRT2 - 2.0) * min(dr, dc)

    g = {start: 0.0}
    came: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(h(*start), 0, start)]
    n = 0
    done = set()
    while heap:
        _f, _n, cur = heapq.heappop(heap)
        if cur in done:
            continue
        if cur == goal:
            out = [cur]
            while cur in came:
                cur = came[cur]
                out.append(cur)
            return out[::-1]
        done.add(cur)
        r, c = cur
        here_blocked = bool(blocked[r, c])
        for dr, dc, d in MOVES:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < ny and 0 <= cc < nx) or (rr, cc) in done:
                continue
            if not here_blocked and (blocked[rr, cc] or (dr and dc and (blocked[r, cc] or blocked[rr, c]))):
                continue
            w = d * 0.5 * (cost[r, c] + cost[rr, cc])
            if here_blocked:
                w *= ESCAPE_COST
            ng = g[cur] + w
            if ng < g.get((rr, cc), math.inf):
                g[(rr, cc)] = ng
                came[(rr, cc)] = cur
                n += 1
                heapq.heappush(heap, (ng + h(rr, cc), n, (rr, cc)))
    return None


def _line(a: tuple[int, int], b: tuple[int, int]) -> list[tuple[int, int]]:
    """Every cell the segment between two cell centres passes through (sampled at a
    quarter cell, so no corner is skipped by much)."""
    (r0, c0), (r1, c1) = a, b
    n = max(1, 4 * max(abs(r1 - r0), abs(c1 - c0)))
    out: list[tuple[int, int]] = []
    for k in range(n + 1):
        u = k / n
        rc = (math.floor(r0 + 0.5 + u * (r1 - r0)), math.floor(c0 + 0.5 + u * (c1 - c0)))
        if not out or out[-1] != rc:
            out.append(rc)
    return out


def shortcut(path: list[tuple[int, int]], cost: np.ndarray, blocked: np.ndarray) -> list[tuple[int, int]]:
    """The path's cells cut to waypoints by line of sight (module docstring). The part
    that leaves a blocked start is kept as it is."""
    k = 0
    while k < len(path) - 1 and blocked[path[k]]:
        k += 1
    out = list(path[:k + 1])
    i = k
    while i < len(path) - 1:
        j, worst = i + 1, max(cost[path[i]], cost[path[i + 1]])
        for m in range(i + 2, len(path)):
            worst = max(worst, cost[path[m]])
            if not all(not blocked[p] and cost[p] <= worst + 1e-9 for p in _line(path[i], path[m])):
                break
            j = m
        out.append(path[j])
        i = j
    return out


@dataclass
class Plan:
    """A plan in the world frame: waypoints (start first, goal last), its length, and
    whether the goal could be reached at all."""

    reachable: bool
    waypoints_mm: list[tuple[float, float]] = field(default_factory=list)
    length_mm: float = 0.0
    cells_mm: list[tuple[float, float]] = field(default_factory=list)   # A*'s cells, centres

    def as_json(self) -> dict:
        return {"reachable": self.reachable, "length_mm": round(self.length_mm, 1),
                "waypoints_mm": [[round(x, 1), round(y, 1)] for x, y in self.waypoints_mm]}


def plan(hmap, start_mm: tuple[float, float], goal_mm: tuple[float, float],
         limits: RobotLimits, yaw_deg: float = 0.0,
         strikes: frozenset[tuple[int, int]] | set = frozenset(), pad_mm: float = 600.0) -> Plan:
    """Plan from the robot's centre to the goal over `hmap` (host/mapper.HeightMap) and
    the struck cells (map cell indices (i, j)). The window holds start, goal and every
    mapped cell, padded by `pad_mm` so a way round what blocks the straight line fits."""
    c = hmap.cell_mm
    pts = [start_mm, goal_mm] + [((i + 0.5) * c, (j + 0.5) * c) for i, j in hmap.cells]
    pts += [((i + 0.5) * c, (j + 0.5) * c) for i, j in strikes]
    grid = Grid.around(c, pts, pad_mm)
    hts = grid.heights(hmap)
    step, slope, obstacle = terrain(hts, c, limits)
    for i, j in strikes:
        r, cc = j - grid.j0, i - grid.i0
        if 0 <= r < grid.ny and 0 <= cc < grid.nx:
            obstacle[r, cc] = True
    cost, blocked = centre_costs(hts, obstacle, step, slope, c, limits, yaw_deg)
    a, b = grid.index(*start_mm), grid.index(*goal_mm)
    cells = astar(cost, blocked, a, b)
    if cells is None:
        return Plan(False)
    way = [grid.centre(rc) for rc in shortcut(cells, cost, blocked)]
    way[0], way[-1] = tuple(start_mm), tuple(goal_mm)
    length = sum(math.dist(p, q) for p, q in zip(way, way[1:]))
    return Plan(True, way, length, [grid.centre(rc) for rc in cells])
