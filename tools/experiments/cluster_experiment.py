"""`mrowa experiment cluster`: full cluster runs swept over CRC x channel x BER x seed.

Each point runs `mrowa run [SCENARIO] --seed N --crc NAME --ber P --duration S --json
--no-progress` in a subprocess and keeps what matters at walking level from its JSON
(issue 5's documented output). A Gilbert–Elliott point gets a temporary scenario file:
the base scenario's text with a `[[bus.faults]]` table appended (bus/faults.py schema).
The runner is a parameter, so tests (and the lead, after the merge) can swap it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import tomllib
from typing import Any, Callable

from mrowa.errors import InputError

Runner = Callable[[list[str]], dict]
LEDGER_CLASSES = ("clean_accepted", "clean_rejected", "corrupted_rejected", "corrupted_accepted")
METRICS = ("corrupted_accepted", "corrupted_commands_applied", "max_foot_error_mm", "falls",
           "min_stability_margin_mm", "distance_m", "halted")


def mrowa_run_argv(params: dict, scenario: str | None) -> list[str]:
    argv = [sys.executable, "-m", "mrowa", "run"]
    if scenario:
        argv.append(scenario)
    argv += ["--seed", str(params["seed"]), "--crc", params["crc"],
             "--duration", repr(float(params["duration"])), "--json", "--no-progress"]
    if params.get("channel", "bsc") == "bsc":
        argv += ["--ber", repr(float(params["ber"]))]
    return argv


def subprocess_runner(argv: list[str]) -> dict:
    proc = subprocess.run(argv, capture_output=True, text=True)
    # exit 1 with a summary is a result, not a failure: the run ended early because the
    # master stopped the walk (its error policy) or a leg died; the summary says so
    if proc.returncode not in (0, 1) or not proc.stdout.strip():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"`{' '.join(argv[2:])}` exited {proc.returncode}: {tail[0]}")
    try:
        return json.loads(proc.stdout)
    except json.JSONDecodeError as e:
        raise RuntimeError(f"`{' '.join(argv[2:])}` printed no JSON object ({e})") from None


def ge_scenario_text(base: str | None, ge: dict) -> str:
    """The base scenario plus one Gilbert–Elliott fault on both directions, all CSs."""
    from mrowa.config import parse_toml, read_text
    text = read_text(base) if base else ""
    doc = parse_toml(text, f"scenario {base}")
    if isinstance(doc.get("bus", {}).get("faults"), list) and \
            any(f.get("kind") in ("ber", "gilbert_elliott") for f in doc["bus"]["faults"]):
        raise InputError(f"scenario {base}: already has a ber or gilbert_elliott fault; "
                         "the sweep sets the channel itself")
    lines = ["", "[[bus.faults]]", 'kind = "gilbert_elliott"', 'name = "experiment.ge"']
    for k in ("p_good_to_bad", "p_bad_to_good", "ber_good", "ber_bad"):
        lines.append(f"{k} = {float(ge[k])!r}")
    out = text.rstrip("\n") + "\n" + "\n".join(lines) + "\n"
    tomllib.loads(out)                      # appended array-of-tables must still parse
    return out


def summarise(run: dict) -> dict[str, Any]:
    """The walking-level figures of one `mrowa run --json` object."""
    totals = {c: 0 for c in LEDGER_CLASSES}
    for leg in run.get("ledger", {}).get("legs", []):
        for d in ("mosi", "miso"):
            for c in LEDGER_CLASSES:
                totals[c] += int(leg.get(d, {}).get(c, 0))
    frames = sum(totals.values())
    return {**totals, "frames": frames,
            "corrupted_commands_applied": run.get("corrupted_commands_applied"),
            "max_foot_error_mm": run.get("max_foot_error_mm"),
            "falls": run.get("falls"),
            "min_stability_margin_mm": run.get("min_stability_margin_mm"),
            "distance_m": run.get("distance_m"), "heading_deg": run.get("heading_deg"),
            "sim_s": run.get("sim_s"), "rtf": run.get("rtf"), "digest": run.get("digest"),
            "halted": bool(run.get("halts")) or any("master stopped the walk" in p
                                                    for p in run.get("problems", []))}


ENGINES = ("twin", "cluster")


def twin_runner(argv: list[str]) -> dict:
    """The run `mrowa_run_argv` names, on the in-process twin (mrowa/cluster/inprocess.py):
    the eight processes' run bit for bit, the same digest, in this one process, which a
    sweep's worker already is. The summary as `mrowa run --json` gives it (a run that
    ends early, a fall or a halt, is a result, as the subprocess's exit 1 is)."""
    import time
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    a = argv[4:]                             # after `python -m mrowa run`
    scenario = a.pop(0) if a and not a[0].startswith("--") else None
    valued = ("--seed", "--crc", "--duration", "--ber")
    flags = {k: a[i + 1] for i, k in enumerate(a) if k in valued}
    t0 = time.monotonic()
    r = inprocess.run(RunOptions(scenario_path=scenario, seed=int(flags["--seed"]), crc=flags["--crc"],
                                 duration_s=float(flags["--duration"]),
                                 ber=float(flags["--ber"]) if "--ber" in flags else None))
    wall = time.monotonic() - t0
    r["wall_s"] = wall
    r["rtf"] = r["sim_s"] / wall if wall > 0 else 0.0
    return r


def cluster_point(params: dict, runner: Runner | None = None) -> dict[str, Any]:
    """One cluster run. params: crc, channel ("bsc" with ber | "ge" with ge), seed,
    duration, scenario (path or None), engine ("twin", the default, or "cluster": the
    eight processes of `mrowa run`)."""
    engine = params.get("engine", "twin")
    if engine not in ENGINES:
        raise InputError(f"engine {engine!r}: one of {', '.join(ENGINES)}")
    runner = runner or (twin_runner if engine == "twin" else subprocess_runner)
    scenario = params.get("scenario")
    tmp = None
    try:
        if params.get("channel", "bsc") == "ge":
            fd, tmp = tempfile.mkstemp(prefix="mrowa-ge-", suffix=".toml")
            with os.fdopen(fd, "w") as f:
                f.write(ge_scenario_text(scenario, params["ge"]))
            scenario = tmp
        run = runner(mrowa_run_argv(params, scenario))
    finally:
        if tmp:
            os.unlink(tmp)
    return {"crc": params["crc"], "channel": params.get("channel", "bsc"),
            "ber": params.get("ber"), "seed": params["seed"], "engine": engine, **summarise(run)}


def make_points(crcs: list[str], bers: list[float], seeds: list[int], duration: float,
                scenario: str | None, ge: dict | None, engine: str = "twin") -> list[dict]:
    base = {"duration": duration, "scenario": scenario, "engine": engine}
    if ge is not None:
        return [{**base, "crc": c, "channel": "ge", "ge": ge, "seed": s}
                for c in crcs for s in seeds]
    return [{**base, "crc": c, "channel": "bsc", "ber": b, "seed": s}
            for c in crcs for b in bers for s in seeds]


def summary(rows: list[dict]) -> list[dict]:
    """Per (crc, channel, ber): mean over seeds of each metric, falls summed."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["crc"], r["channel"], r.get("ber")), []).append(r)
    out = []
    for (crc, ch, ber), rs in groups.items():
        agg: dict[str, Any] = {"crc": crc, "channel": ch, "ber": ber, "runs": len(rs)}
        for m in METRICS:
            vals = [r[m] for r in rs if isinstance(r.get(m), (int, float))]
            if m == "falls" or m in LEDGER_CLASSES or m == "corrupted_commands_applied":
                agg[m] = sum(vals) if vals else None
            elif m == "min_stability_margin_mm":
                agg[m] = min(vals) if vals else None
            elif m == "max_foot_error_mm":
                agg[m] = max(vals) if vals else None
            else:
                agg[m] = sum(vals) / len(vals) if vals else None
        out.append(agg)
    return out


# each metric of the table: (y label with its unit, how the seeds are pooled, a count?)
PLOTTED = {
    "corrupted_accepted": ("frames, summed over seeds", True),
    "corrupted_commands_applied": ("commands, summed over seeds", True),
    "max_foot_error_mm": ("mm, the largest over seeds", False),
    "falls": ("falls, summed over seeds", True),
    "min_stability_margin_mm": ("mm, the least over seeds", False),
    "distance_m": ("m, the mean over seeds", False),
    "halted": ("fraction of runs halted", False),
}


def plot(summ: list[dict], path: str, settings: str = "") -> None:
    """Every metric of the summary table against the BER, one panel each, one line per
    CRC. Counts on a symmetric-log axis, linear below 1, so a zero is drawn at zero
    (a log axis has no place for it)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert set(PLOTTED) == set(METRICS), "a metric of the table without its panel"
    fig, axes = plt.subplots(2, 4, figsize=(16, 7))
    for ax, m in zip(axes.flat, METRICS):
        label, count = PLOTTED[m]
        for i, crc in enumerate(dict.fromkeys(s["crc"] for s in summ)):
            pts = sorted((s["ber"], s[m]) for s in summ
                         if s["crc"] == crc and s["ber"] and s[m] is not None)
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, "o-", color=f"C{i}", label=crc)
        ax.set_xscale("log")
        if count:
            ax.set_yscale("symlog", linthresh=1.0)
            ax.set_ylim(bottom=0.0)
        ax.set_xlabel("bit error rate (both directions, every chip-select)")
        ax.set_ylabel(label)
        ax.set_title(m.replace("_", " "))
        ax.grid(True, which="both", alpha=0.3)
    axes.flat[-1].axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    axes.flat[-1].legend(handles, labels, title="CRC", loc="center", fontsize=9)
    fig.suptitle("mrowa experiment cluster" + (f": {settings}" if settings else ""))
    fig.tight_layout()
    from mrowa.tools.plots import save
    save(fig, path, dpi=110)


def mrowa_run_supports_sweep() -> tuple[bool, str]:
    """Whether this checkout's `mrowa run` has the flags the sweep needs."""
    proc = subprocess.run([sys.executable, "-m", "mrowa", "run", "--help"],
                          capture_output=True, text=True)
    missing = [f for f in ("--ber", "--crc", "--seed", "--duration", "--json", "--no-progress")
               if f not in proc.stdout]
    return (not missing, "mrowa run --help lacks " + ", ".join(missing) if missing else "")

