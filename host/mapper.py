"""The terrain mapper: foot touchdowns -> a height map on a grid, per cell the mean,
count and spread (Welford) of the ground heights the feet found, in the world frame.

A touchdown gives the foot sphere's centre in the master's odometry frame; the ground
is one foot radius below it (exact on level ground; on a slope θ the centre stands
r/cos θ above the ground below it: 0.14 mm at 10°). The odometry frame is the robot's
start pose, which the host knows (the scenario's [start]); `start` maps it to the world.
Touchdowns placed after the master lost its pose (pose_ok false) are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class HeightMap:
    cell_mm: float = 20.0
    foot_radius_mm: float = 9.0
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)     # x_mm, y_mm, yaw_deg
    cells: dict[tuple[int, int], list[float]] = field(default_factory=dict)  # n, mean, M2
    rejected: int = 0

    def to_world(self, x: float, y: float) -> tuple[float, float]:
        x0, y0, yaw = self.start
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        return x0 + c * x - s * y, y0 + s * x + c * y

    def add(self, foot_mm, pose_ok: bool = True) -> None:
        if not pose_ok:
            self.rejected += 1
            return
        x, y = self.to_world(foot_mm[0], foot_mm[1])
        h = float(foot_mm[2]) - self.foot_radius_mm
        key = (math.floor(x / self.cell_mm), math.floor(y / self.cell_mm))
        c = self.cells.setdefault(key, [0, 0.0, 0.0])
        c[0] += 1
        d = h - c[1]
        c[1] += d / c[0]
        c[2] += d * (h - c[1])

    def add_event(self, ev) -> None:
        """A host_messages.TouchdownEvent (or anything with foot_mm and pose_ok)."""
        self.add(ev.foot_mm, ev.pose_ok)

    # -- as arrays -------------------------------------------------------------------
    def extent(self) -> tuple[int, int, int, int]:
        ks = np.array(list(self.cells)) if self.cells else np.zeros((1, 2), dtype=int)
        return int(ks[:, 0].min()), int(ks[:, 0].max()), int(ks[:, 1].min()), int(ks[:, 1].max())

    def arrays(self) -> dict[str, np.ndarray]:
        """mean_mm, count, spread_mm (NaN/0 where no foot landed), x_mm, y_mm (centres)."""
        i0, i1, j0, j1 = self.extent()
        nx, ny = i1 - i0 + 1, j1 - j0 + 1
        mean = np.full((ny, nx), np.nan)
        spread = np.full((ny, nx), np.nan)
        count = np.zeros((ny, nx), dtype=np.int64)
        for (i, j), (n, m, m2) in self.cells.items():
            count[j - j0, i - i0] = n
            mean[j - j0, i - i0] = m
            spread[j - j0, i - i0] = math.sqrt(m2 / n)
        xs = (np.arange(i0, i1 + 1) + 0.5) * self.cell_mm
        ys = (np.arange(j0, j1 + 1) + 0.5) * self.cell_mm
        return {"mean_mm": mean, "count": count, "spread_mm": spread, "x_mm": xs, "y_mm": ys}

    def compare(self, terrain) -> dict[str, float | int]:
        """RMSE of the cell means against terrain.height_mm at the cell centres, over the
        cells walked (>= 1 touchdown); coverage = those cells over the cells of the
        touchdowns' bounding box. The same over the cells a foot in them cannot touch a
        step's edge from (`map_rmse_off_edges_mm`): at an edge the ground under a foot is
        not one height (terrain.edge_mask)."""
        a = self.arrays()
        walked = a["count"] > 0
        if not walked.any():
            return {"map_rmse_mm": float("nan"), "map_coverage": 0.0, "map_cells": 0,
                    "map_max_error_mm": float("nan"), "map_rmse_off_edges_mm": float("nan"),
                    "map_edge_cells": 0}
        gx, gy = np.meshgrid(a["x_mm"], a["y_mm"])
        err = a["mean_mm"] - terrain.height_mm(gx, gy)
        e = err[walked]
        edge = terrain.edge_mask(gx, gy, self.cell_mm / 2, self.foot_radius_mm) & walked
        off = err[walked & ~edge]
        return {"map_rmse_mm": float(np.sqrt(np.mean(e * e))),
                "map_coverage": float(walked.mean()),
                "map_cells": int(walked.sum()),
                "map_max_error_mm": float(np.abs(e).max()),
                "map_rmse_off_edges_mm": float(np.sqrt(np.mean(off * off))) if off.size else float("nan"),
                "map_edge_cells": int(edge.sum())}

    def profile(self, y_lo_mm: float, y_hi_mm: float) -> tuple[float, float, int]:
        """A straight line through the mapped heights of the cells whose centres lie in
        [y_lo, y_hi) (world frame): (height at y = 0 mm, rise per mm along +Y, cells), by
        least squares over the cell means. The map's own reading of a slope or a level;
        nothing of the terrain's truth goes in."""
        a = self.arrays()
        gx, gy = np.meshgrid(a["x_mm"], a["y_mm"])
        sel = (a["count"] > 0) & (gy >= y_lo_mm) & (gy < y_hi_mm)
        n = int(sel.sum())
        if n < 2:
            return float("nan"), float("nan"), n
        slope, icpt = np.polyfit(gy[sel], a["mean_mm"][sel], 1)
        return float(icpt), float(slope), n

    def error_array(self, terrain) -> np.ndarray:
        a = self.arrays()
        gx, gy = np.meshgrid(a["x_mm"], a["y_mm"])
        return a["mean_mm"] - terrain.height_mm(gx, gy)

    # -- files -----------------------------------------------------------------------
    def save(self, out_dir: str | Path, terrain=None,
             files: dict[str, str] | None = None) -> dict[str, str]:
        """map.npy (a structured dict: mean, count, spread, centres), map_axes.npy,
        map.png and, with the terrain, map_error.png; each whole under its name or not
        at all (mrowa/outfiles.py), added to `files` as written. OutputError on the
        first that cannot be written."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from mrowa.outfiles import replacing
        out = Path(out_dir)
        a = self.arrays()
        files = {} if files is None else files
        stack = np.stack([a["mean_mm"], a["count"].astype(float), a["spread_mm"]])
        with replacing(out / "map.npy") as tmp:
            np.save(tmp, stack)                   # [mean, count, spread], rows along +Y
        files["map_npy"] = str(out / "map.npy")
        with replacing(out / "map_axes.npy") as tmp:
            np.save(tmp, np.concatenate([[self.cell_mm], a["x_mm"], a["y_mm"]]))
        ext = [a["x_mm"][0] - self.cell_mm / 2, a["x_mm"][-1] + self.cell_mm / 2,
               a["y_mm"][0] - self.cell_mm / 2, a["y_mm"][-1] + self.cell_mm / 2]
        for name, data, cmap, label in (
                ("map_png", a["mean_mm"], "viridis", "ground height, mm"),
                ("map_error_png", None, "coolwarm", "map - truth, mm")):
            if name == "map_error_png":
                if terrain is None:
                    continue
                data = self.error_array(terrain)
            path = out / ("map.png" if name == "map_png" else "map_error.png")
            fig, ax = plt.subplots(figsize=(5, 7))
            kw = {}
            if name == "map_error_png":
                err = np.abs(data[np.isfinite(data)])     # no cells yet: nothing to scale
                lim = max(1.0, float(err.max())) if err.size else 1.0
                kw = {"vmin": -lim, "vmax": lim}
            im = ax.imshow(data, origin="lower", extent=ext, cmap=cmap, **kw)
            from mpl_toolkits.axes_grid1 import make_axes_locatable
            # the colour bar as tall as the map drawn, beside it
            cax = make_axes_locatable(ax).append_axes("right", size="5%", pad=0.08)
            fig.colorbar(im, cax=cax, label=label)
            ax.set_xlabel("world x, mm")
            ax.set_ylabel("world y, mm")
            ax.set_title(f"terrain map, {self.cell_mm:g} mm cells" if name == "map_png"
                         else "map - ground truth", fontsize=10)
            fig.tight_layout()
            try:
                with replacing(path) as tmp:
                    fig.savefig(tmp, dpi=100)
            finally:
                plt.close(fig)
            files[name] = str(path)
        return files


def touchdowns_from_ground_truth(gt: dict[str, np.ndarray]):
    """(t_ns, leg, true foot centre) at each rising edge of foot contact in a run's
    ground_truth.npz: the mapper's input without any estimation error."""
    fc = np.asarray(gt["foot_contact"], dtype=bool)
    fp = np.asarray(gt["foot_position_mm"], dtype=float)
    t = np.asarray(gt["t_ns"])
    out = []
    for k in range(fc.shape[0]):
        for leg in range(6):
            if fc[k, leg] and (k == 0 or not fc[k - 1, leg]):
                out.append((int(t[k]), leg + 1, tuple(fp[k, leg])))
    return out
