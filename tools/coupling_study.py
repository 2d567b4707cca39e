"""How far windowed coupling moves a run from the tight reference (docs/cluster.md).

    python -m mrowa.tools.coupling_study [--walks flat,turn,course] [--windows 2,5,10]
                                         [--load hold] [--contact predict] [--seeds 1]
                                         [--jobs N] [--out FILE] [--json]

Each walk runs with `--coupling tight` and windowed at each window W (and load rule),
same seed, in the in-process twin with the host attached (bit for bit the eight-process
run). A row compares a
windowed run with its tight twin: the distance walked (relative difference), the final
heading, the joint angles at every gait tick (RMS difference per joint, the worst of the
18), the host's map RMSE, and the run's own figures (margin, falls). A 1 ms window is the
tight run bit for bit (tests/test_cluster.py), so it is not run again.

The joint angles are compared twice: at the same virtual time, and at the same point of
the master's plan. A lift waits a gait tick (20 ms) whenever the tripod it follows has
not reported its touchdown (docs/cluster.md), so a landing a millisecond later can move
the rest of a run by a tick; at equal plan time (virtual time less the ticks the plan
has been held, which the study reads off the master's planner) that shift is taken out.

The walks: `flat`, 600 mm ahead on flat ground (tripod); `turn`, 90° on the spot;
`course`, the default scenario (flat, the 20 mm step, the 10° ramp; tripod then wave),
whose map of the touchdowns covers the whole course (docs/imu.md).
Runs go through the sweep runner (tools/experiments/sweep.py): parallel workers, and with
--out a JSON-lines file that a re-run resumes from.
"""

from __future__ import annotations

import argparse
import base64
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mrowa.commands.common import format_table, non_negative_int
from mrowa.commands.experiment import parse_ints
from mrowa.errors import InputError, OutputError
from mrowa.scenario import CONTACT_RULES, LOAD_RULES
from mrowa.tools.experiments import sweep

FLAT_TERRAIN = """
[terrain]
cell_mm = 10.0
x_range_mm = [-800.0, 800.0]
y_range_mm = [-800.0, 1600.0]
base_depth_mm = 50.0
features = []
"""
WALKS = {
    "flat": ("[scenario]\nname = \"flat\"\nduration_s = 25.0\n" + FLAT_TERRAIN
             + "[[commands]]\nat_s = 0.2\nwalk_mm = 600.0\n"),
    "turn": ("[scenario]\nname = \"turn\"\nduration_s = 20.0\n" + FLAT_TERRAIN
             + "[[commands]]\nat_s = 0.2\nturn_deg = 90.0\n"),
    "course": "",                                  # the built-in default scenario
}
FIELDS = ("sim_s", "distance_m", "heading_deg", "falls", "min_stability_margin_mm",
          "stability_ticks", "stability_ticks_below_zero", "body_rise_mm", "map_rmse_mm",
          "map_cells", "problems", "digest",
          # the attitude's figures (docs/imu.md, "What the course shows")
          "attitude_rms_deg", "attitude_max_error_deg", "heading_rms_deg",
          "body_tilt_ramp_max_deg", "body_tilt_max_deg", "imu")


def study_point(params: dict) -> dict:
    """One walk in one coupling, in the in-process twin with the host (its map), as
    `mrowa run` runs it."""
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    walk = params["walk"]
    cluster = f"[cluster]\ncoupling = \"{params['coupling']}\"\n"
    if params["coupling"] == "windowed":
        cluster += (f"window_ms = {int(params['window_ms'])}\nload = \"{params['load']}\"\n"
                    f"contact = \"{params.get('contact', 'predict')}\"\n")
    with tempfile.TemporaryDirectory(prefix="mrowa-study-") as d:
        path = Path(d) / f"{walk}.toml"
        path.write_text(WALKS[walk] + cluster)
        cpu0 = time.process_time()
        lp, finish = twin.loop(RunOptions(scenario_path=str(path), seed=params["seed"],
                                          duration_s=params.get("duration_s")))
        holds = _record_holds(lp)
        hosted = finish(lp.run())
        r = {**hosted.result, **hosted.summary}
        cpu = time.process_time() - cpu0
    q = np.degrees(np.array([s[3] for s in lp.stats.samples], dtype=float)).astype(np.float32)
    out = {k: r.get(k) for k in FIELDS}
    out["cpu_s"] = cpu
    out["joints_deg_f32"] = base64.b64encode(q.tobytes()).decode()
    out["sample_t_ns"] = [s[0] for s in lp.stats.samples]
    out["holds"] = holds
    return out


def _record_holds(lp) -> list[tuple[int, int]]:
    """(ns from which, ns by which the plan was moved) for every hold of the master's
    plan: the in-process master's planner, wrapped on this instance only."""
    planner = lp.master.on_advance.__self__.unit.planner
    holds: list[tuple[int, int]] = []
    delay = planner.delay

    def recorded(from_ns, by_ns, *a, **k):
        holds.append((from_ns, by_ns))
        return delay(from_ns, by_ns, *a, **k)
    planner.delay = recorded
    return holds


def plan_times(row: dict) -> np.ndarray:
    """Each sample's time on the master's plan: its virtual time less the holds before."""
    t = np.array(row["sample_t_ns"], dtype=np.int64)
    held = np.zeros_like(t)
    for at, by in row["holds"]:
        held[t >= at] += by
    return t - held


def _at_plan_times(row: dict) -> dict[int, np.ndarray]:
    q = joints(row)
    out: dict[int, np.ndarray] = {}
    for p, qk in zip(plan_times(row).tolist(), q):
        out.setdefault(p, qk)                  # the first sample at each point of the plan
    return out


def joints(row: dict) -> np.ndarray:
    """The joint angles at the gait ticks, (n, 6, 3) degrees."""
    return np.frombuffer(base64.b64decode(row["joints_deg_f32"]), np.float32).reshape(-1, 6, 3)


def compare(windowed: dict, tight: dict) -> dict:
    """A windowed run against its tight twin."""
    a, b = joints(windowed), joints(tight)
    n = min(len(a), len(b))
    rms = np.sqrt(np.mean((a[:n].astype(float) - b[:n]) ** 2, axis=0))     # (6, 3)
    leg, joint = np.unravel_index(int(np.argmax(rms)), rms.shape)
    pa, pb = _at_plan_times(windowed), _at_plan_times(tight)
    common = sorted(set(pa) & set(pb))
    d = np.array([pa[k].astype(float) - pb[k] for k in common]).reshape(-1, 6, 3)
    plan_rms = np.sqrt(np.mean(d ** 2, axis=0)) if len(d) else np.full((6, 3), np.nan)
    pleg, pjoint = np.unravel_index(int(np.nanargmax(plan_rms)), plan_rms.shape)
    dt = tight["distance_m"]
    ma, mb = windowed.get("map_rmse_mm"), tight.get("map_rmse_mm")
    map_diff = (ma - mb) if ma is not None and mb is not None and math.isfinite(ma) and math.isfinite(mb) else None
    return {
        "distance_diff_pct": 100.0 * (windowed["distance_m"] - dt) / dt if dt else None,
        "heading_diff_deg": windowed["heading_deg"] - tight["heading_deg"],
        "joint_rms_max_deg": float(rms.max()),
        "joint_rms_worst": f"leg {leg + 1} q{joint + 1}",
        "joint_rms_median_deg": float(np.median(rms)),
        "plan_joint_rms_max_deg": float(np.nanmax(plan_rms)),
        "plan_joint_rms_worst": f"leg {pleg + 1} q{pjoint + 1}",
        "holds": len(windowed["holds"]), "tight_holds": len(tight["holds"]),
        "map_rmse_diff_mm": map_diff,
        "ticks_compared": int(n),
    }


def points(walks: list[str], windows: list[int], loads: list[str], seeds: list[int],
           contacts: list[str] = ("predict",)) -> list[dict]:
    out = []
    for walk in walks:
        for seed in seeds:
            out.append({"walk": walk, "coupling": "tight", "seed": seed})
            for w in windows:
                for load in loads:
                    for contact in contacts:
                        p = {"walk": walk, "coupling": "windowed", "window_ms": w, "load": load,
                             "seed": seed}
                        if contact != "predict":      # the default stays out of the key
                            p["contact"] = contact
                        out.append(p)
    return out


def table_rows(records: list[dict]) -> list[dict]:
    """Each windowed run beside its tight twin."""
    tight = {(r["params"]["walk"], r["params"]["seed"]): r["result"] for r in records
             if r.get("status") == "ok" and r["params"]["coupling"] == "tight"}
    rows = []
    for r in records:
        p = r["params"]
        if r.get("status") != "ok":
            continue
        ref = tight.get((p["walk"], p["seed"]))
        row = {**p, **{k: v for k, v in r["result"].items()
                       if k not in ("joints_deg_f32", "sample_t_ns", "holds")}}
        row["holds"] = len(r["result"]["holds"])
        if p["coupling"] == "windowed" and ref is not None:
            row.update(compare(r["result"], ref))
        rows.append(row)
    return rows


def _f(v, fmt):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.coupling_study",
                                description="windowed coupling against the tight reference")
    p.add_argument("--walks", default="flat,turn,course", help="flat, turn, course (default all)")
    p.add_argument("--windows", default="2,5,10", help="windows in ms (default 2,5,10)")
    p.add_argument("--load", default="hold", help=f"load rules, of {', '.join(LOAD_RULES)} (default hold)")
    p.add_argument("--contact", default="predict",
                   help=f"foot-switch rules, of {', '.join(CONTACT_RULES)} (default predict)")
    p.add_argument("--seeds", default="1", help="run seeds, e.g. 1-3 or 1,4 (default 1)")
    p.add_argument("--jobs", type=non_negative_int, default=0, help="worker processes (0: one per CPU)")
    p.add_argument("--out", default=None, help="JSON-lines results file (resumable)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    try:
        walks = [w for w in args.walks.split(",") if w]
        for w in walks:
            if w not in WALKS:
                raise InputError(f"argument --walks: unknown walk {w!r} (one of {', '.join(WALKS)})")
        windows = parse_ints(args.windows, "--windows")
        if any(not 2 <= w <= 10 for w in windows):
            raise InputError("argument --windows: each must be 2..10 ms (1 ms is tight, bit for bit)")
        loads = [x for x in args.load.split(",") if x]
        for x in loads:
            if x not in LOAD_RULES:
                raise InputError(f"argument --load: unknown rule {x!r} (one of {', '.join(LOAD_RULES)})")
        seeds = parse_ints(args.seeds, "--seeds")
        contacts = [x for x in args.contact.split(",") if x]
        for x in contacts:
            if x not in CONTACT_RULES:
                raise InputError(f"argument --contact: unknown rule {x!r} (one of {', '.join(CONTACT_RULES)})")
    except InputError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    try:
        rep = sweep.run_sweep(study_point, points(walks, windows, loads, seeds, contacts),
                              Path(args.out) if args.out else None, jobs=args.jobs,
                              progress=not args.json and sys.stderr.isatty(), desc="study")
    except OutputError as e:             # a results line that cannot be written (a full disk)
        print(f"{p.prog}: {e}", file=sys.stderr)
        return 1
    except (OSError, InputError) as e:   # the results file: a directory, no permission, not one
        print(f"{p.prog}: error: --out: {e}", file=sys.stderr)
        return 2
    rows = table_rows(rep.records)
    if args.json:
        print(json.dumps({"rows": rows, "failed": [{**r["params"], "error": r["error"]}
                                                    for r in rep.failed]}, sort_keys=True))
    else:
        out = []
        for r in rows:
            w = "tight" if r["coupling"] == "tight" else (
                f"{r['window_ms']} ms {r['load']}" + (f", contact {r['contact']}" if "contact" in r else ""))
            out.append([r["walk"], r["seed"], w, _f(r["distance_m"], ".3f"),
                        _f(r.get("distance_diff_pct"), "+.2f"), _f(r["heading_deg"], "+.2f"),
                        _f(r.get("heading_diff_deg"), "+.2f"), _f(r.get("joint_rms_max_deg"), ".2f"),
                        _f(r.get("plan_joint_rms_max_deg"), ".2f"), r.get("plan_joint_rms_worst", ""),
                        r["holds"], _f(r.get("map_rmse_mm"), ".2f"),
                        r["falls"], _f(r["min_stability_margin_mm"], ".1f"),
                        f"{r['stability_ticks_below_zero']}/{r['stability_ticks']}",
                        _f(r["cpu_s"], ".0f")])
        print(format_table(["walk", "seed", "coupling", "walked m", "Δ %", "heading °", "Δ °",
                            "joint RMS °", "same plan °", "worst joint", "holds", "map RMSE mm", "falls",
                            "min margin mm", "ticks < 0", "CPU s"], out))
        for rec in rep.failed:
            print(f"FAILED {rec['params']}: {rec['error']}", file=sys.stderr)
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
