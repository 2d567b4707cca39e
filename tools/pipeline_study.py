"""What a pipelined window would cost the walk: the windowed coupling with the legs' next
window run while the world steps this one, emulated on the hosted in-process twin.

    python -m mrowa.tools.pipeline_study [--walks flat,turn] [--start-mm=-20,-10,0,10,20]
                                         [--seeds 1,2] [--contact predict|world|own]
                                         [--lockstep-mm D] [--jobs N] [--json]

A prototype for a decision, not part of the emulator (docs/notes.md, "A pipelined
window, emulated"). In a pipelined cluster the legs would compute window k+1 while the
world steps window k, so each side knows less:

- a leg starts window k+1 from its own state at the window's start, corrected by how
  far the state it had assumed at the start of window k was from the world's there (the
  newest the world can give), against the load and the foot's clearance as of then,
  carried forward by their rates over the window between; the foot switch at the
  window's start is the world's of then carried forward as the leg's own rule would
  (`--contact predict`, the default: closed if the clearance now is under where the
  switch then would change), the world's of then as it was (`--contact world`), or the
  leg's own prediction (`--contact own`);
- the master's queues for window k+1 are sent before its gait tick beside the physics of
  k, so it runs two windows ahead of the world instead of one;
- with `--lockstep-mm D`, a window that starts with a foot near a change of its switch
  (near_contact) runs in lockstep instead, from the world's state of now; each row gives
  the share of windows pipelined.

What each side knows is all that changes a run, not the order of the work, so the twin
emulates the pipeline by handing the legs the older state. Every run is one walk of
tools/coupling_study.py (flat, turn) or one start and seed of tools/course_matrix.py,
and a row has the course matrix's fields; the summary is the course matrix's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

from mrowa.bus import nodelink
from mrowa.commands.common import format_table, non_negative_int
from mrowa.commands.experiment import parse_ints
from mrowa.errors import InputError, OutputError
from mrowa.plant.joints import OPEN_M
from mrowa.tools.coupling_study import WALKS
from mrowa.tools.course_matrix import ROW_FIELDS, parse_starts, summarise
from mrowa.tools.experiments import sweep

CONTACT = ("world", "own", "predict")


def _lagged_window(proc, a: nodelink.AdvanceLegWindow, t_state: int, assumed: dict,
                   contact: str) -> nodelink.DoneLegWindow:
    """Leg `proc`'s window `a`, whose state is the world's at t_state, a window before
    the leg's own present (the window's start)."""
    t0 = proc._t_ns
    if t_state == t0 or not proc._powered:           # the first window: the world's own
        assumed[t0] = (list(a.q_rad), list(a.qd_rad_s))
        return proc.window(a)
    j = proc.joints
    was_q, was_qd = assumed.pop(t_state)
    q = [j.q[k] + (a.q_rad[k] - was_q[k]) for k in range(3)]
    qd = [j.qd[k] + (a.qd_rad_s[k] - was_qd[k]) for k in range(3)]
    lag_s = (t0 - t_state) * 1e-9
    clearance = (a.clearance_m + a.clearance_rate_m_s * lag_s
                 + sum(a.clearance_per_rad[k] * (q[k] - a.q_rad[k]) for k in range(3)))
    load = [a.load_nm[k] + a.load_rate_nm_s[k] * lag_s for k in range(3)]
    if contact == "world":
        switch = a.foot_contact
    elif contact == "own":
        switch = j.contact()
    else:                   # "predict": the world's switch then, carried to now as a leg would
        at = max(a.clearance_m, 0.0) + OPEN_M if a.foot_contact else min(a.clearance_m, 0.0)
        switch = clearance <= at
    assumed[t0] = (q, qd)
    return proc.window(dataclasses.replace(a, q_rad=q, qd_rad_s=qd, foot_contact=switch,
                                           clearance_m=clearance, load_nm=load))


def near_contact(procs: list, t0: int, t_state: int, inputs: list[tuple],
                 lockstep_m: float) -> bool:
    """The lockstep rule: at the start of a window t0, some foot is near a change of its
    switch, as the world could tell before stepping the window before: with the world's
    state of t_state (a window earlier) and each leg's own joints now (which its DONE
    would carry), its clearance carried forward is within `lockstep_m` of the ground
    while its switch was open, or its leg's own prediction of the switch differs from
    the world's of then (a touchdown or a lift under way)."""
    lag_s = (t0 - t_state) * 1e-9
    for proc, (q, _qd, switch, _i, _l, _r, clearance, per_rad, rate) in zip(procs, inputs):
        j = proc.joints
        if not proc._powered:
            continue
        est = clearance + rate * lag_s + sum(per_rad[k] * (j.q[k] - q[k]) for k in range(3))
        if (not switch and est < lockstep_m) or bool(j.contact()) != bool(switch):
            return True
    return False


def install(lp, contact: str = "predict", lag: bool = True, lockstep_mm: float = 0.0) -> dict:
    """Make the hosted twin's loop `lp` (host/twin.py) run as a pipelined cluster would:
    its legs' window inputs a window old, each leg's window started from them by
    _lagged_window. With lag False the inputs are the world's now and the run is the
    plain run bit for bit (tests/test_pipeline_study.py). With `lockstep_mm`, a window
    near_contact says is near a foot's touchdown or lift runs in lockstep instead (the
    world's state of now, as the plain run: the world would wait for its physics before
    sending it). Returns the counts of windows pipelined and in lockstep, filled as the
    run goes."""
    if lag:
        lp._master_horizon = lambda t1: min(t1 + 2 * lp.window - lp.quantum, lp.end_ns)
    now_inputs = lp._leg_window_inputs
    state: dict = {}
    counts = {"pipelined": 0, "lockstep": 0}
    procs = [leg.sock.window.__self__ for _, leg in sorted(lp.legs.items())]

    def older_inputs(t0: int) -> list[tuple]:
        now = (t0, now_inputs(t0))
        older = state.get("last", now) if lag else now
        if (lockstep_mm > 0 and older[0] != t0
                and near_contact(procs, t0, older[0], older[1], lockstep_mm * 1e-3)):
            older = now
        counts["lockstep" if older[0] == t0 else "pipelined"] += 1
        state["t"], inputs = older
        state["last"] = now
        return inputs

    lp._leg_window_inputs = older_inputs
    for i, leg in lp.legs.items():
        proc, assumed = leg.sock.window.__self__, {}
        leg.sock.window = (lambda a, proc=proc, assumed=assumed:
                           _lagged_window(proc, a, state["t"], assumed, contact))
    return counts


def pipelined_point(params: dict) -> dict:
    """One run: a walk, or the default course from a start, pipelined as emulated."""
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    with tempfile.TemporaryDirectory(prefix="mrowa-pipeline-") as d:
        path = Path(d) / "walk.toml"
        if "walk" in params:
            path.write_text(WALKS[params["walk"]])
        else:
            path.write_text(f"[start]\ny_mm = {float(params['start_mm'])!r}\n")
        lp, finish = twin.loop(RunOptions(scenario_path=str(path), seed=params["seed"],
                                          duration_s=params.get("duration_s")))
        if lp.load is None:
            raise InputError("the pipelined window emulates windowed coupling; the walk is tight")
        counts = install(lp, params.get("contact", "predict"), bool(params.get("lag", 1)),
                         float(params.get("lockstep_mm", 0.0)))
        hosted = finish(lp.run())
        r = {**hosted.result, **hosted.summary}
    windows = counts["pipelined"] + counts["lockstep"]
    return {**{k: r.get(k) for k in ROW_FIELDS},
            "pipelined_share": counts["pipelined"] / windows if windows else 0.0}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.pipeline_study",
                                description="a pipelined window, emulated on the hosted twin")
    p.add_argument("--walks", default="", help="coupling study walks: flat, turn (default none)")
    p.add_argument("--start-mm", default="-20,-10,0,10,20",
                   help="the course's starts, mm, as tools/course_matrix.py (default -20,-10,0,10,20; "
                        "'' for none)")
    p.add_argument("--seeds", default="1,2", help="run seeds (default 1,2)")
    p.add_argument("--contact", choices=CONTACT, default="predict",
                   help="the foot switch at a window's start: the world's of a window before "
                        "carried forward by the clearance (predict, the default), as it was "
                        "(world), or the leg's own prediction (own)")
    p.add_argument("--lockstep-mm", type=float, default=0.0,
                   help="run a window in lockstep when a foot is within this of the ground "
                        "with its switch open, or its switch is changing (default 0: never)")
    p.add_argument("--jobs", type=non_negative_int, default=0, help="worker processes (0: one per CPU)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    try:
        walks = [w for w in args.walks.split(",") if w]
        for w in walks:
            if w not in WALKS or w == "course":
                raise InputError(f"argument --walks: unknown walk {w!r} (flat or turn; the "
                                 f"course is --start-mm)")
        seeds = parse_ints(args.seeds, "--seeds")
        if not 0.0 <= args.lockstep_mm <= 1000.0:     # (NaN too)
            raise InputError(f"argument --lockstep-mm: {args.lockstep_mm:g} is not in 0..1000 mm")
        starts = parse_starts(args.start_mm) if args.start_mm else []
    except InputError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    rule = {"contact": args.contact, "lockstep_mm": args.lockstep_mm}
    points = ([{"walk": w, "seed": 1, **rule} for w in walks]
              + ([{**pt, **rule} for pt in sweep.grid(start_mm=starts, seed=seeds)]
                 if starts else []))
    if not points:
        print(f"{p.prog}: error: argument --walks, --start-mm: nothing to run", file=sys.stderr)
        return 2
    try:
        rep = sweep.run_sweep(pipelined_point, points, None, jobs=args.jobs,
                              progress=not args.json and sys.stderr.isatty(), desc="pipelined")
    except OutputError as e:
        print(f"{p.prog}: {e}", file=sys.stderr)
        return 1
    course = [r for r in rep.records if "start_mm" in r["params"]]
    summary = summarise(course) if course else None
    if args.json:
        print(json.dumps({"runs": [{**r["params"], **r["result"]} for r in rep.records
                                   if r.get("status") == "ok"],
                          "failed": [{**r["params"], "error": r["error"]} for r in rep.failed],
                          "course_summary": summary}, sort_keys=True))
    else:
        rows = []
        for rec in rep.records:
            if rec.get("status") != "ok":
                continue
            r, pt = rec["result"], rec["params"]
            m = r["min_stability_margin_mm"]
            rows.append([pt.get("walk") or f"course {pt['start_mm']:+g} mm", pt["seed"],
                         f"{r['distance_m']:.3f}", f"{r['heading_deg']:+.2f}", r["falls"],
                         "—" if m is None else f"{m:.1f}", r["stability_dips"],
                         "—" if r.get("map_rmse_mm") is None else f"{r['map_rmse_mm']:.2f}",
                         f"{100 * r['pipelined_share']:.0f} %"])
        print(format_table(["walk", "seed", "walked m", "heading °", "falls", "least margin mm",
                            "dips", "map mm", "pipelined"], rows))
        if summary:
            print(f"course: {summary['climbed']} of {summary['runs']} up, {summary['fell']} fell, "
                  f"{summary['dips']} dips in {summary['margin_below_zero']} runs "
                  f"({summary['ticks_below_zero']} ticks), the least {summary['worst_margin_mm']:.1f} mm; "
                  f"map {summary['mean_map_rmse_mm']:.2f} mm on average")
        for rec in rep.failed:
            print(f"FAILED {rec['params']}: {rec['error']}", file=sys.stderr)
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
