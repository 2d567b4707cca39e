"""How well the walk holds up: the default course from several start positions and seeds.

    python -m mrowa.tools.course_matrix [--start-mm=-20,-10,0,10,20] [--seeds 1,2]
                                        [--coupling windowed|tight] [--window-ms W]
                                        [--duration-s S] [--engine twin|cluster] [--jobs N]
                                        [--out FILE] [--json]

One run of the course is one trajectory of a chaotic system: a foot that lands a few
millimetres nearer the step's edge changes the rest of the walk. A change to the gait or
the firmware is therefore judged over a matrix of runs. Each start moves the robot along
the walk (+Y) before it sets off, which moves every foothold relative to the step and the
ramp; each seed changes the sensor noise and the switch bounce.

Every run is the in-process twin with the host link (or, with --engine cluster, the eight
processes of `mrowa run`), which gives the eight-process run's digest bit for bit
(tests/test_cluster.py), so a row is reproduced by `mrowa run` on a scenario holding the
same `[start] y_mm` and `--seed` (and the `[cluster]` coupling the matrix ran in: windowed
at the default window unless --coupling / --window-ms say otherwise). The runs go through the experiments' sweep runner
(tools/experiments/sweep.py): parallel worker processes, and with --out a JSON-lines file
that a re-run resumes from. A row has the host's terrain map RMSE (`map_rmse_mm`), and the
summary its mean over the runs: where one foot lands on the step's edge moves a run's map
by a millimetre, so the map, like the margin, is judged over the matrix.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from mrowa.commands.common import format_table, non_negative_int, positive_int, positive_number
from mrowa.commands.experiment import parse_floats, parse_ints
from mrowa.errors import InputError, OutputError
from mrowa.tools.experiments import sweep

# the default course's plateau is ~126 mm above the start; this much rise means the
# robot got up the ramp (the slow course test's criterion)
CLIMBED_MM = 100.0
MAX_START_MM = 200.0             # the course's flat start is 600 mm long
# what a row keeps of a run's summary (docs/cluster.md lists them all)
ROW_FIELDS = ("sim_s", "distance_m", "heading_deg", "body_rise_mm", "falls",
              "min_stability_margin_mm", "stability_ticks", "stability_ticks_below_zero",
              "stability_dips", "map_rmse_mm", "problems", "digest")


def course_point(params: dict) -> dict:
    """One run: the default scenario with the start moved by `start_mm` along +Y, in the
    coupling the point names (the default's without)."""
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    cluster = ""
    if "coupling" in params:
        cluster += f"coupling = \"{params['coupling']}\"\n"
    if "window_ms" in params:
        cluster += f"window_ms = {int(params['window_ms'])}\n"
    with tempfile.TemporaryDirectory(prefix="mrowa-course-") as d:
        path = Path(d) / f"start_{params['start_mm']:+g}mm.toml"
        path.write_text(f"[start]\ny_mm = {float(params['start_mm'])!r}\n"
                        + (f"[cluster]\n{cluster}" if cluster else ""))
        engine = params.get("engine", "twin")
        if engine == "twin":               # with the host, as `mrowa run` has it: the map
            hosted = twin.run(RunOptions(scenario_path=str(path), seed=params["seed"],
                                         duration_s=params.get("duration_s")))
            r = {**hosted.result, **hosted.summary}
        elif engine == "cluster":          # the eight processes of `mrowa run`
            from mrowa.tools.experiments.cluster_experiment import subprocess_runner
            argv = [sys.executable, "-m", "mrowa", "run", str(path), "--seed", str(params["seed"]),
                    "--json", "--no-progress"]
            if params.get("duration_s") is not None:
                argv += ["--duration", repr(float(params["duration_s"]))]
            r = subprocess_runner(argv)
        else:
            raise InputError(f"engine {engine!r}: one of twin, cluster")
    row = {**{k: r[k] for k in ROW_FIELDS}, "engine": engine}
    m = row["map_rmse_mm"]
    row["map_rmse_mm"] = m if m is not None and math.isfinite(m) else None   # no cell walked
    return row


def parse_starts(text: str, arg: str = "--start-mm") -> list[float]:
    return parse_floats(text, arg, lambda v: abs(v) <= MAX_START_MM, f"within ±{MAX_START_MM:g} mm")


def summarise(records: list[dict]) -> dict:
    rows = [r["result"] for r in records if r.get("status") == "ok"]
    margins = [r["min_stability_margin_mm"] for r in rows if r["min_stability_margin_mm"] is not None]
    maps = [r["map_rmse_mm"] for r in rows if r.get("map_rmse_mm") is not None]
    return {
        "runs": len(rows),
        "climbed": sum(r["body_rise_mm"] > CLIMBED_MM for r in rows),
        "fell": sum(r["falls"] > 0 for r in rows),
        "margin_below_zero": sum(r["stability_ticks_below_zero"] > 0 for r in rows),
        "ticks_below_zero": sum(r["stability_ticks_below_zero"] for r in rows),
        # a dip: a run of consecutive ticks below zero (a landing's rock is one, however
        # many ticks it lasts); None if a row kept from an older results file has no count
        "dips": None if any(r.get("stability_dips") is None for r in rows)
        else sum(r["stability_dips"] for r in rows),
        "worst_margin_mm": min(margins) if margins else None,
        "worst_abs_heading_deg": max((abs(r["heading_deg"]) for r in rows), default=None),
        # the course is chaotic: a foot on the step's edge or not moves a run's map by a
        # millimetre, so the map is judged as the matrix's mean
        "mean_map_rmse_mm": float(np.mean(maps)) if maps else None,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.course_matrix",
                                description="the default course from several starts and seeds")
    p.add_argument("--start-mm", default="-20,-10,0,10,20",
                   help="start offsets along the walk, mm (default -20,-10,0,10,20; a list "
                        "that begins with a minus needs the = form: --start-mm=-20,0)")
    p.add_argument("--seeds", default="1", help="run seeds, e.g. 1-3 or 1,4,9 (default 1)")
    p.add_argument("--coupling", choices=("windowed", "tight"), default=None,
                   help="the runs' coupling (default: the scenario's, windowed)")
    p.add_argument("--window-ms", type=positive_int, default=None,
                   help="windowed coupling's window, ms (default: the scenario's)")
    p.add_argument("--duration-s", type=positive_number("s"), default=None,
                   help="simulated seconds per run (default: the scenario's)")
    p.add_argument("--engine", choices=("twin", "cluster"), default="twin",
                   help="each run on the in-process twin (the default) or as the eight "
                        "processes of `mrowa run`: the same digest either way")
    p.add_argument("--jobs", type=non_negative_int, default=0, help="worker processes (0: one per CPU)")
    p.add_argument("--out", default=None, help="JSON-lines results file (resumable)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    try:
        points = sweep.grid(start_mm=parse_starts(args.start_mm), seed=parse_ints(args.seeds, "--seeds"))
    except InputError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    if args.coupling is not None:
        points = [{**pt, "coupling": args.coupling} for pt in points]
    if args.window_ms is not None:
        if args.coupling == "tight":
            print(f"{p.prog}: error: argument --window-ms: tight coupling has no window", file=sys.stderr)
            return 2
        points = [{**pt, "window_ms": args.window_ms} for pt in points]
    if args.duration_s is not None:
        points = [{**pt, "duration_s": args.duration_s} for pt in points]
    if args.engine != "twin":
        points = [{**pt, "engine": args.engine} for pt in points]
    try:
        rep = sweep.run_sweep(course_point, points, Path(args.out) if args.out else None,
                              jobs=args.jobs, progress=not args.json and sys.stderr.isatty(),
                              desc="course")
    except OutputError as e:             # a results line that cannot be written (a full disk)
        print(f"{p.prog}: {e}", file=sys.stderr)
        return 1
    except (OSError, InputError) as e:   # the results file: a directory, no permission, not one
        print(f"{p.prog}: error: --out: {e}", file=sys.stderr)
        return 2
    summary = summarise(rep.records)
    if args.json:
        print(json.dumps({"runs": [{**r["params"], **r["result"]} for r in rep.records
                                   if r.get("status") == "ok"],
                          "failed": [{**r["params"], "error": r["error"]} for r in rep.failed],
                          "summary": summary}, sort_keys=True))
    else:
        rows = []
        for rec in rep.records:
            if rec.get("status") != "ok":
                continue
            r = rec["result"]
            m = r["min_stability_margin_mm"]
            rows.append([f"{rec['params']['start_mm']:+g}", rec["params"]["seed"], f"{r['sim_s']:.1f}",
                         f"{r['distance_m']:.3f}", f"{r['body_rise_mm']:.1f}", f"{r['heading_deg']:+.1f}",
                         r["falls"], "—" if m is None else f"{m:.1f}",
                         f"{r['stability_ticks_below_zero']}/{r['stability_ticks']}", r.get("stability_dips", "—"),
                         "—" if r.get("map_rmse_mm") is None else f"{r['map_rmse_mm']:.2f}", r["digest"][:8]])
        print(format_table(["start mm", "seed", "sim s", "walked m", "rise mm", "heading °", "falls",
                            "min margin mm", "ticks < 0", "dips", "map mm", "digest"], rows))
        s = summary
        print(f"{s['runs']} runs: {s['climbed']} got up the ramp (rise > {CLIMBED_MM:.0f} mm), "
              f"{s['fell']} fell, {s['margin_below_zero']} had the margin below zero "
              f"({s['ticks_below_zero']} ticks in all"
              + (f", {s['dips']} dips)" if s["dips"] is not None else ")")
              + (f" (worst {s['worst_margin_mm']:.1f} mm)" if s["worst_margin_mm"] is not None else "")
              + (f"; largest heading drift {s['worst_abs_heading_deg']:.1f}°"
                 if s["worst_abs_heading_deg"] is not None else "")
              + (f"; map RMSE {s['mean_map_rmse_mm']:.2f} mm on average"
                 if s["mean_map_rmse_mm"] is not None else ""))
        for rec in rep.failed:
            print(f"FAILED {rec['params']}: {rec['error']}", file=sys.stderr)
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
