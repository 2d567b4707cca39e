"""Why the windowed coupling maps the floor low: the host's mapped heights through a walk,
the odometry's provisional anchors, and the joints the legs report against the world's.

    python -m mrowa.tools.map_drift [--walk flat|turn|course] [--seed N]
                                    [--windows 1,5,10] [--fine-ms F] [--duration S] [--json]

Each window (1: tight coupling, the reference) is one hosted in-process twin run of a
coupling study walk (tools/coupling_study.py). Per run:

- `map_rmse_mm`, and the mean error of the mapped heights (the host's, less the terrain's
  true height there) over each sixth of the walk's touchdowns, in order: a drift shows as
  a trend;
- `provisional`: how often the odometry anchored a landing foot provisionally, because
  the other tripod's feet were floating (firmware/master/odometry.py, H6.1);
- `frame_dz_mm`: the foot height (leg frame) that a leg's joints give at the tick it
  takes each frame, less what the world's joints give then (windowed runs: what the
  leg's own prediction reports);
- `slide_mm`, `sink_mm`: the feet's slide over the ground while in contact, in all, and
  how deep the sphere sinks into the ground while in contact, on average (the walk
  itself).

`--fine-ms F` (windowed runs only) is a prototype of a coupling rule, not part of the
emulator: a window on the W grid is split into windows of F ms when, at its start, a
foot in the air is falling to within 2 mm of the ground within W, or a foot landed in
the 20 ms before. It is patched into this process's world loop for the study, and
docs/notes.md ("The map at the 10 ms window") gives its figures.

The measurements wrap, in this process only, the functions the run calls; they read and
leave the run as it is. That costs each run about a third of its speed again.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mrowa.commands.common import format_table, positive_number, seed_value
from mrowa.commands.experiment import parse_ints
from mrowa.errors import InputError

NEAR_M = 2e-3              # the prototype: a falling foot this close to the ground, within W
SETTLE_NS = 20_000_000     # and this long after a landing


@contextmanager
def _wrapped(cls, name: str, make):
    orig = getattr(cls, name)
    setattr(cls, name, make(orig))
    try:
        yield
    finally:
        setattr(cls, name, orig)


def _fine_windows(loop, fine_ns: int):
    """The prototype rule, on the world loop instance: its window_step chooses the window."""
    coarse = loop.window
    orig = loop.window_step
    state = {"prev": None, "until": -1, "fine": 0, "coarse": 0}

    def window_step():
        t0 = loop.t
        _q, qd, contact = loop.world.current_arrays()
        h, grad, body = loop.world.foot_clearance()
        rate = (grad * qd).sum(axis=1) + body
        if state["prev"] is not None and bool(((~state["prev"]) & contact).any()):
            state["until"] = t0 + SETTLE_NS
        state["prev"] = contact.copy()
        near = bool(((~contact) & (rate < 0) & (h + rate * coarse * 1e-9 < NEAR_M)).any())
        # off the W grid a boundary's frames are taken late in a window and answered after
        # the master's next gait tick: a split window stays split to the grid
        fine = near or t0 < state["until"] or t0 % coarse != 0
        loop.window = fine_ns if fine else coarse
        state["fine" if fine else "coarse"] += 1
        return orig()
    loop.window_step = window_step

    # the master still runs a whole W ahead
    loop._master_horizon = lambda t1: min(t1 + coarse - loop.quantum, loop.end_ns)
    return state


def measure(walk: str, seed: int, window_ms: int, fine_ms: float = 0.0,
            duration_s: float | None = None) -> dict:
    from mrowa.cluster import leg_node
    from mrowa.cluster.options import RunOptions
    from mrowa.firmware import kinematics
    from mrowa.firmware.leg import spi_slave
    from mrowa.firmware.master import odometry
    from mrowa.host import twin
    from mrowa.host.mapper import HeightMap
    from mrowa.plant import world as plant_world
    from mrowa.tools.coupling_study import WALKS

    heights, frames, world_q, feet = [], [], {}, []
    provisional = [0]
    ground = {}                    # the run's terrain, for the truth under a foot
    procs: dict[int, object] = {}

    def add(orig):
        def f(self, foot_mm, pose_ok=True):
            x, y = self.to_world(foot_mm[0], foot_mm[1])
            truth = float(ground["terrain"].height_mm(np.array([x]), np.array([y]))[0])
            heights.append(float(foot_mm[2]) - self.foot_radius_mm - truth)
            return orig(self, foot_mm, pose_ok)
        return f

    def update(orig):
        def f(self, t_ns, *a, **k):
            n = len(self.provisional)
            out = orig(self, t_ns, *a, **k)
            provisional[0] += max(0, len(self.provisional) - n)
            return out
        return f

    def init(orig):
        def f(self, leg, opts):
            orig(self, leg, opts)
            procs[id(self.slave)] = self
        return f

    def receive(orig):
        def f(self, frame, t_ns):
            p = procs.get(id(self))
            if p is not None and p._powered:
                j = p.joints
                frames.append((p.leg, j._t0_ns + round(j._since_s * 1e9), list(j.q)))
            return orig(self, frame, t_ns)
        return f

    def step(orig):
        def f(self, torque):
            out = orig(self, torque)
            t_us = round(self.data.time * 1e6)
            world_q[t_us] = self._q.copy()
            p = self.data.site_xpos[self._foot_sites] * 1e3
            clearance = p[:, 2] - self.params.foot_radius_mm - self.terrain.height_mm(p[:, 0], p[:, 1])
            feet.append((np.column_stack([p[:, :2], clearance]), self._contact.copy()))
            return out
        return f

    coupling = "tight" if window_ms == 1 else "windowed"
    text = WALKS[walk] + f"[cluster]\ncoupling = \"{coupling}\"\n" + (
        f"window_ms = {window_ms}\n" if coupling == "windowed" else "")
    with _wrapped(HeightMap, "add", add), _wrapped(odometry.LegOdometry, "update", update), \
            _wrapped(leg_node.LegProcess, "__init__", init), \
            _wrapped(spi_slave.SpiSlave, "receive", receive), \
            _wrapped(plant_world.World, "step_arrays", step), \
            tempfile.TemporaryDirectory(prefix="mrowa-map-drift-") as d:
        path = Path(d) / f"{walk}.toml"
        path.write_text(text)
        opts = RunOptions(scenario_path=str(path), seed=seed, duration_s=duration_s)
        ground["terrain"] = opts.scenario().terrain
        loop, finish = twin.loop(opts)
        fine = _fine_windows(loop, int(fine_ms * 1e6)) if fine_ms and coupling == "windowed" else None
        hosted = finish(loop.run())
        geoms = {i: opts.scenario().geometry.leg(i) for i in range(1, 7)}
    sixths = [float(np.mean(part)) for part in np.array_split(np.array(heights), 6)] if heights else []
    dz = [kinematics.fk(geoms[leg], np.array(q))[2] - kinematics.fk(geoms[leg], world_q[t // 1000][leg - 1])[2]
          for leg, t, q in frames if coupling == "windowed" and t // 1000 in world_q]
    pos = np.array([p for p, _ in feet])
    con = np.array([c for _, c in feet])
    both = con[1:] & con[:-1]
    d = np.diff(pos, axis=0)
    row = {"walk": walk, "seed": seed, "window_ms": window_ms, "digest": hosted.result["digest"],
           "map_rmse_mm": hosted.summary["map_rmse_mm"], "touchdowns": len(heights),
           "mapped_by_sixth_mm": sixths, "provisional": provisional[0],
           "frame_dz_mm": {"mean": float(np.mean(dz)), "sd": float(np.std(dz))} if dz else None,
           "slide_mm": float((np.hypot(d[..., 0], d[..., 1]) * both).sum()),
           "sink_mm": float(-pos[1:, :, 2][both].mean()) if both.any() else None}
    if fine is not None:
        row["fine_ms"] = fine_ms
        row["fine_share"] = fine["fine"] * fine_ms / (fine["fine"] * fine_ms + fine["coarse"] * window_ms)
        row["exchanges"] = fine["fine"] + fine["coarse"]
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.map_drift",
                                description="the windowed coupling's map drift, measured")
    p.add_argument("--walk", choices=("flat", "turn", "course"), default="flat")
    p.add_argument("--seed", type=seed_value, default=1, help="run seed (default 1)")
    p.add_argument("--windows", default="1,5,10", help="windows in ms, 1: tight (default 1,5,10)")
    p.add_argument("--fine-ms", type=positive_number("ms"), default=None,
                   help="the prototype: windows split to this around landings")
    p.add_argument("--duration", type=positive_number("s"), default=None,
                   help="run only the walk's first S simulated seconds")
    p.add_argument("--json", action="store_true", help="one JSON object per run")
    a = p.parse_args(argv)
    try:
        windows = parse_ints(a.windows, "--windows", lo=1, hi=1000)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rows = [measure(a.walk, a.seed, w, a.fine_ms or 0.0, a.duration) for w in windows]
    if a.json:
        for r in rows:
            print(json.dumps(r))
        return 0
    print(format_table(
        ["window", "map RMSE mm", "mapped height error by sixth of the touchdowns, mm", "provisional",
         "frame dz mm (mean, sd)", "slide mm", "sink mm", "fine share"],
        [["tight" if r["window_ms"] == 1 else f"{r['window_ms']} ms",
          f"{r['map_rmse_mm']:.3f}", " ".join(f"{v:+.2f}" for v in r["mapped_by_sixth_mm"]),
          str(r["provisional"]),
          "—" if r["frame_dz_mm"] is None else f"{r['frame_dz_mm']['mean']:+.4f}, {r['frame_dz_mm']['sd']:.4f}",
          f"{r['slide_mm']:.1f}", f"{r['sink_mm']:.3f}",
          f"{r['fine_share']:.0%}" if "fine_share" in r else "—"] for r in rows]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
