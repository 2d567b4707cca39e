"""The compiled hot path (docs/native.md) against the Python source, side by side in one
call: a leg node alone (benchmarks/bench_leg.py: firmware and electronics, no exchange),
the in-process twin and the eight processes (`mrowa run`), the last two on the default
scenario at the default window; each with MROWA_NATIVE=0 and compiled, interleaved; RTF,
CPU, the digests (equal: the same run), and the ratios per repeat."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys

from mrowa import native

DURATION_S = 10.0
REPEATS = 3

_TWIN = """
import json, time
from mrowa import native
from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
c0 = time.process_time()
r = inprocess.run(RunOptions(duration_s={d}))
print(json.dumps({{"loop_rtf": r["sim_s"] / r["world_wall_s"], "digest": r["digest"],
                  "cpu_ms_per_s": (time.process_time() - c0) / r["sim_s"] * 1000,
                  "loaded": native.state.loaded}}))
"""


def _json(cmd: list[str], compiled: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k != native.ENV}    # compiled: if built
    if not compiled:
        env[native.ENV] = "0"
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if not out.stdout.strip():
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout)


_LEG = """
import json
from benchmarks import bench_leg
from mrowa import native
rows = {label: value for label, value, *_ in bench_leg.run()}
print(json.dumps({"cpu_ms_per_s": rows["leg node: firmware + electronics"],
                  "loaded": native.state.loaded}))
"""


def _leg(compiled: bool) -> dict:
    return _json([sys.executable, "-c", _LEG], compiled)


def _twin(compiled: bool) -> dict:
    return _json([sys.executable, "-c", _TWIN.format(d=DURATION_S)], compiled)


def _cluster(compiled: bool) -> dict:
    r = _json([sys.executable, "-m", "mrowa", "run", "--json", "--no-progress",
               "--duration", str(DURATION_S)], compiled)
    legs = [n["cpu_s"] for n in r["nodes"] if n["name"].startswith("leg")]
    r["leg_cpu_ms_per_s"] = statistics.median(legs) / r["sim_s"] * 1000
    return r


def run() -> list[tuple]:
    if not native.state.loaded:
        return [("compiled hot path", "not built", "", native.state.why)]
    got: dict[tuple[str, bool], list[dict]] = {}
    for _ in range(REPEATS):                  # interleaved, so each pair sees the same load
        for what, fn in (("leg", _leg), ("twin", _twin), ("cluster", _cluster)):
            for compiled in (False, True):
                got.setdefault((what, compiled), []).append(fn(compiled))
    med = statistics.median
    rows = []
    py, c = got[("leg", False)], got[("leg", True)]
    for name, rs in (("Python source", py), ("compiled", c)):
        rows.append((f"a leg node alone, {name}: CPU", med(r["cpu_ms_per_s"] for r in rs),
                     "ms per sim s", f"bench_leg's stepping run, median of {REPEATS}"))
    rows.append(("a leg node alone: CPU, Python ÷ compiled",
                 med(a["cpu_ms_per_s"] / b["cpu_ms_per_s"] for a, b in zip(py, c)), "×",
                 "per repeat, median"))
    for what, label in (("twin", "in-process twin"), ("cluster", "eight processes")):
        py, c = got[(what, False)], got[(what, True)]
        for name, rs in (("Python source", py), ("compiled", c)):
            rows.append((f"{label}, {name}: loop RTF", med(r["loop_rtf"] for r in rs), "×",
                         f"median of {REPEATS}, {DURATION_S:g} s simulated"))
        if what == "twin":
            rows.append((f"{label}: CPU, Python ÷ compiled",
                         med(a["cpu_ms_per_s"] / b["cpu_ms_per_s"] for a, b in zip(py, c)), "×",
                         "per repeat, median"))
        else:
            rows.append((f"{label}: a leg node's CPU, Python ÷ compiled",
                         med(a["leg_cpu_ms_per_s"] / b["leg_cpu_ms_per_s"] for a, b in zip(py, c)),
                         "×", "per repeat, median of the six legs' median"))
        rows.append((f"{label}: loop RTF, compiled ÷ Python",
                     med(b["loop_rtf"] / a["loop_rtf"] for a, b in zip(py, c)), "×", "per repeat, median"))
        rows.append((f"{label}: one digest over all runs", str(len({r["digest"] for r in py + c}) == 1),
                     "", "compiled or not, the same run"))
    rows.append(("compiled runs loaded the build",
                 str(all(r["loaded"] for r in got[("twin", True)] + got[("leg", True)])
                     and all(r["code"].startswith("compiled") for r in got[("cluster", True)])), "", ""))
    return rows
