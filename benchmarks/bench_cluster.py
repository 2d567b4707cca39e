"""The emulator cluster on the default scenario, interleaved in one call: tight coupling
(the 1 ms torque exchange), windowed coupling at the default window, and the in-process
twin (tight: all the code in one process, no exchange); RTF (the loop alone and end to
end), sync efficiency, CPU per simulated second per process, start-up to the first SPI
frame, and the ratios between them, each measured side by side in one repeat."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
from mrowa.cluster.worldloop import PHASES
from mrowa.scenario import default as default_scenario

DURATION_S = "10"
REPEATS = 3


def _twin() -> dict:
    """All eight nodes' code and the world in one process (tight coupling): simulated s
    per wall s of the loop, and the process's CPU per simulated s."""
    c0, w0 = time.process_time(), time.perf_counter()
    r = inprocess.run(RunOptions(duration_s=float(DURATION_S), coupling="tight"))
    return {"loop_rtf": r["sim_s"] / r["world_wall_s"],
            "rtf": r["sim_s"] / (time.perf_counter() - w0),
            "cpu_ms_per_s": (time.process_time() - c0) / r["sim_s"] * 1000,
            # the loop's: every node's code runs in the world's thread, in its phases
            "loop_cpu_ms_per_s": r["world_loop_cpu_s"] / r["sim_s"] * 1000}


def _run(coupling: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "mrowa", "run", "--json", "--no-progress",
                          "--duration", DURATION_S, "--coupling", coupling],
                         capture_output=True, text=True)
    if not out.stdout.strip():
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout)


def run() -> list[tuple]:
    cores = os.cpu_count() or 1
    window_ms = default_scenario().cluster.window_ns / 1e6
    names = {"tight": "tight, 1 ms", "windowed": f"windowed, {window_ms:g} ms"}
    runs: dict[str, list[dict]] = {k: [] for k in names}
    twins: list[dict] = []
    for _ in range(REPEATS):              # interleaved, so all see the same load
        for k in names:
            runs[k].append(_run(k))
        twins.append(_twin())
    rows = []
    med = statistics.median
    for k, rs in runs.items():
        n = names[k]
        rows.append((f"{n}: loop RTF (start-up excluded)", med(r["loop_rtf"] for r in rs), "×",
                     f"median of {REPEATS}, {DURATION_S} s simulated"))
        rows.append((f"{n}: end-to-end RTF", med(r["rtf"] for r in rs), "×", "incl. start-up"))
        rows.append((f"{n}: sync efficiency", med(r["sync_efficiency"] for r in rs), "",
                     f"RTF ÷ ({cores} cores × sim s ÷ Σ CPU s)"))
        rows.append((f"{n}: start-up to the first SPI frame", med(r["startup_s"] for r in rs), "s", "wall"))
        per: dict[str, list[float]] = {}
        for r in rs:
            for node in r["nodes"]:
                per.setdefault(node["name"], []).append(node["cpu_s"] / r["sim_s"] * 1000)
        for node, v in per.items():
            rows.append((f"{n}: CPU of {node}", med(v), "ms per sim s", "incl. its start-up"))
        rows.append((f"{n}: CPU of all processes in the loop", med(_loop_cpu_ms_per_s(r) for r in rs),
                     "ms per sim s", "start-ups excluded (nodes' loop_cpu_s)"))
        rows.append((f"{n}: loop sync efficiency", med(r["loop_sync_efficiency"] for r in rs), "",
                     f"Σ loop CPU s ÷ ({cores} cores × loop wall s)"))
        for phase in PHASES:
            rows.append((f"{n}: world's wall time: {phase}",
                         med(r["world_phase_us"][phase] for r in rs), "µs per ms", "mean"))
        rows.append((f"{n}: world's own CPU, all phases", med(sum(r["world_cpu_us"].values()) for r in rs),
                     "µs per ms", "its thread's CPU time: the loop's floor"))
        rows.append((f"{n}: digest equal across repeats", str(len({r['digest'] for r in rs}) == 1), "", ""))
    rows.append(("in-process twin (tight): loop RTF", med(t["loop_rtf"] for t in twins), "×",
                 "one core, no exchange"))
    rows.append(("in-process twin (tight): end-to-end RTF", med(t["rtf"] for t in twins), "×",
                 "incl. start-up"))
    rows.append(("in-process twin (tight): CPU", med(t["cpu_ms_per_s"] for t in twins),
                 "ms per sim s", "the one process"))
    rows.append(("in-process twin (tight): CPU in the loop", med(t["loop_cpu_ms_per_s"] for t in twins),
                 "ms per sim s", "start-up excluded"))
    # ratios within each repeat (the same load), then their median
    wt = [w["loop_rtf"] / t["loop_rtf"] for w, t in zip(runs["windowed"], runs["tight"])]
    wi = [w["loop_rtf"] / i["loop_rtf"] for w, i in zip(runs["windowed"], twins)]
    rows.append(("ratio: windowed ÷ tight, loop RTF", med(wt), "×",
                 "per repeat, median; required ≥ 2.5"))
    rows.append(("ratio: windowed ÷ in-process twin, loop RTF", med(wi), "×",
                 "per repeat, median; required ≥ 1.4, goal 2.8"))
    # what the eight processes' loop spends on a simulated second against the twin's: on
    # `cores` cores it can beat the twin by at most cores ÷ this, however well its
    # processes' work overlaps (loop sync efficiency 1)
    spent = [_loop_cpu_ms_per_s(w) / t["loop_cpu_ms_per_s"] for w, t in zip(runs["windowed"], twins)]
    rows.append(("ratio: windowed's loop CPU ÷ the twin's, per sim s", med(spent), "×",
                 "per repeat, median; all processes against the one"))
    rows.append(("ceiling: windowed ÷ twin, loop RTF, no core ever idle", cores / med(spent), "×",
                 f"{cores} cores ÷ the CPU ratio above"))
    return rows


def _loop_cpu_ms_per_s(r: dict) -> float:
    """All the run's processes' CPU in the world's loop per simulated second."""
    return sum(node["loop_cpu_s"] for node in r["nodes"]) / r["sim_s"] * 1000
