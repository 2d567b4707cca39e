"""`make figures`: the docs' tables of measured figures, re-made by the code that makes them.

A figure in a doc is a block between two comments, which a reader of the rendered page
does not see:

    <!-- figure exact-weights: python -m mrowa.tools.figures exact-weights -->
    | crc | HD | … |
    <!-- /figure -->

and every NAME such a block names is in FIGURES below: the measurements it is made from
and how their output becomes the block's text.

    python -m mrowa.tools.figures                  # re-make every figure, rewrite the blocks
    python -m mrowa.tools.figures NAME …           # only those
    python -m mrowa.tools.figures --check          # exit 1 naming the blocks that differ
    python -m mrowa.tools.figures --list           # the figures, their measurements, cost
    python -m mrowa.tools.figures --keep           # re-lay the tables from the kept outputs

A measurement is one of the repo's own commands, exactly as the doc shows it (the course
matrix, the coupling study, `mrowa experiment …`). Its output is kept in
results/figures/NAME.out with the hash of the code it ran: the package's source files its
processes imported (mrowa/importlog.py records them) and the package's data files. A
later call re-uses it while those are the same and re-measures it when one moved, so a
change to the walk spares the CRC tables. The long ones are
sweeps with a results file, so an interrupted `make figures` resumes where it stopped;
measurements run side by side (--jobs, default one per CPU), longest first. PNGs are
written by the commands themselves, into docs/figures/.

Deterministic figures come back the same byte for byte; a block that changes says the
code or the docs moved (`git diff docs/` shows how). Timing figures (docs' performance
tables) are `make bench`'s, measured on a machine whose load varies, and are not here.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from mrowa import importlog

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- figure (?P<name>[a-z0-9-]+): [^\n]*-->\n)(?P<body>.*?)(<!-- /figure -->)", re.S)
RESULTS = Path("results") / "figures"          # under the repo (gitignored)
# the code a measurement runs: every source file of the package but this one, which only
# turns outputs into text
SOURCE_DIRS = ("mrowa", "firmware", "bus", "plant", "host", "tools")
SOURCE_SUFFIXES = (".py", ".toml", ".json")


@dataclass(frozen=True)
class Measurement:
    """One command of the repo's, run as the doc shows it; its stdout is the output."""
    argv: tuple[str, ...]            # after `python -m`
    results: bool = False            # a sweep: `--out results/figures/NAME.jsonl` resumes it
    cpu_min: float = 1.0             # roughly, on one quiet core: the longest start first

    def shown(self) -> str:
        head = ["mrowa", *self.argv[1:]] if self.argv[0] == "mrowa" else ["python", "-m", *self.argv]
        return " ".join(head)


@dataclass(frozen=True)
class Figure:
    doc: str                                   # the doc holding its block, relative to the repo
    make: Callable[[dict[str, str]], str]      # outputs by measurement name -> the block's text
    about: str
    needs: tuple[str, ...] = field(default=())  # names in MEASUREMENTS


def source_hash(root: Path = ROOT, files: list[str] | None = None) -> str:
    """The hash of the code: every source file of the package but this one (which only
    turns outputs into text), or, given `files` (paths from the root), those of its
    Python files and every data file (read, not imported)."""
    h = hashlib.sha256()
    skip = root / "tools" / "figures.py"
    wanted = None if files is None else set(files)
    for d in SOURCE_DIRS:
        for p in sorted((root / d).rglob("*")):
            if (p.suffix in SOURCE_SUFFIXES and p.is_file() and p != skip
                    and "__pycache__" not in p.parts):
                rel = p.relative_to(root).as_posix()
                if wanted is not None and p.suffix == ".py" and rel not in wanted:
                    continue
                h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _package_files(imported: set[str], root: Path) -> list[str]:
    """The imported files that are the package's source under `root`, as paths from it."""
    out = set()
    for f in imported:
        try:
            rel = Path(f).resolve().relative_to(root.resolve())
        except ValueError:
            continue                     # another copy of the package, or not ours
        if rel.parts and rel.parts[0] in SOURCE_DIRS and rel.suffix == ".py":
            out.add(rel.as_posix())
    return sorted(out)


def _same_source(kept: dict, root: Path, whole: str) -> bool:
    """Whether the code a kept record ran is the code here now: by the files it imported
    when it has their list, else (an unfinished run, a run that imported nothing from
    this tree) by the whole source."""
    files = kept.get("files")
    return kept.get("source") == (source_hash(root, files) if files else whole)


def _files(name: str, root: Path) -> tuple[Path, Path, Path]:
    d = root / RESULTS
    return d / f"{name}.out", d / f"{name}.meta.json", d / f"{name}.jsonl"


def _meta(name: str, root: Path) -> dict | None:
    """What a measurement's last run left: {"argv", "source", "done"}, or None."""
    try:
        return json.loads(_files(name, root)[1].read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _kept(name: str, m: Measurement, root: Path, source: str | None) -> str | None:
    """The finished output of this command, measured on the code here now (`source`,
    the whole source's hash; None: on any code)."""
    kept = _meta(name, root) or {}
    if kept.get("argv") != list(m.argv) or not kept.get("done") or (
            source is not None and not _same_source(kept, root, source)):
        return None
    try:
        return _files(name, root)[0].read_text(encoding="utf-8")
    except OSError:
        return None


def measure(name: str, m: Measurement, source: str, root: Path = ROOT) -> str:
    """Run the measurement (resuming its sweep where the source is the same); its stdout."""
    out, meta, results = _files(name, root)
    out.parent.mkdir(parents=True, exist_ok=True)
    kept = _meta(name, root)
    if not kept or kept.get("argv") != list(m.argv) or not _same_source(kept, root, source):
        results.unlink(missing_ok=True)          # another command's or another source's points
    meta.write_text(json.dumps({"argv": list(m.argv), "source": source, "done": False}), encoding="utf-8")
    argv = [sys.executable, "-m", *m.argv] + (["--out", str(results)] if m.results else [])
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="mrowa-imports-") as log:
        proc = subprocess.run(argv, cwd=root, capture_output=True, text=True,
                              env={**os.environ, importlog.ENV: log})
        files = _package_files(importlog.read(log), root)
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
        raise RuntimeError(f"figure measurement {name} ({m.shown()}) exited {proc.returncode}:\n{tail}")
    tmp = out.with_suffix(".out.tmp")
    tmp.write_text(proc.stdout, encoding="utf-8")
    os.replace(tmp, out)
    record = {"argv": list(m.argv), "source": source, "done": True}
    if files:                                    # keyed by the code its processes ran
        record.update(source=source_hash(root, files), files=files)
    meta.write_text(json.dumps(record), encoding="utf-8")
    print(f"measured {name} in {time.monotonic() - t0:.0f} s: {m.shown()}", file=sys.stderr, flush=True)
    return proc.stdout


def outputs(names: list[str], jobs: int, root: Path = ROOT, keep: bool = False) -> dict[str, str]:
    """The outputs of the named measurements: kept ones as they are, the rest measured,
    `jobs` at a time, the longest first. With keep, a finished output made on another
    source is taken too, and named."""
    source = source_hash(root)
    got: dict[str, str] = {}
    todo = []
    for n in names:
        kept = _kept(n, MEASUREMENTS[n], root, source)
        if kept is None and keep and (kept := _kept(n, MEASUREMENTS[n], root, None)) is not None:
            print(f"kept {n}: measured on source {_meta(n, root).get('source') or '?'}, not this one "
                  f"({source})", file=sys.stderr, flush=True)
        if kept is None:
            todo.append(n)
        else:
            got[n] = kept
    todo.sort(key=lambda n: -MEASUREMENTS[n].cpu_min)
    if todo:
        print(f"measuring {len(todo)} of {len(names)} ({', '.join(todo)}), {jobs} at a time, "
              f"~{sum(MEASUREMENTS[n].cpu_min for n in todo):.0f} CPU min", file=sys.stderr, flush=True)
        with cf.ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            futs = {pool.submit(measure, n, MEASUREMENTS[n], source, root): n for n in todo}
            for fut in cf.as_completed(futs):
                got[futs[fut]] = fut.result()
    return got


def text_block(output: str) -> str:
    """A command's printed table as the doc shows it: indented as code, the `wrote` lines
    (which name files, not figures) left out."""
    lines = [ln for ln in output.splitlines() if not ln.startswith("wrote ")]
    while lines and not lines[-1].strip():
        lines.pop()
    return "\n".join(("    " + ln).rstrip() for ln in lines) + "\n"


def minus(text: str) -> str:
    """The docs' minus sign."""
    return text.replace("-", "\u2212")


# -- exact weights and P_ud at the protocol length (docs/experiments.md §1) --------------

EXACT_CRCS = ("none", "CRC-8/SMBUS", "CRC-8/AUTOSAR", "CRC-8/SAE-J1850", "CRC-16/XMODEM",
              "CRC-16/ARC", "CRC-16/OPENSAFETY-B", "CRC-16/EN-13757", "CRC-32/ISO-HDLC")
SLOW_EXACT = {"CRC-32/ISO-HDLC"}   # its dual streamed (--slow-exact; cached on disk)


def exact_rows(crcs=EXACT_CRCS, ber: float = 1e-3) -> list[dict]:
    from mrowa.tools.experiments import crc_experiment as ce
    from mrowa.tools.experiments.montecarlo import PROTOCOL_DATA_BITS
    rows = []
    for name in crcs:
        pts = ce.make_points([name], [ber], PROTOCOL_DATA_BITS,
                             ge=None, frames=0, codec_frames=0, strat_samples=0, seed=1,
                             exact_only=True, slow_exact=name in SLOW_EXACT)
        rows.append(ce.crc_point(pts[0]))
    return rows


def exact_table(rows: list[dict]) -> str:
    from mrowa.firmware.protocol.crc import DEFAULT_NAME, lookup
    out = ["| crc | HD | first A_w | P_ud(1e-3) |", "|---|---|---|---|"]
    for r in rows:
        spec = lookup(r["crc"])
        label = spec.name
        if spec.width:
            label += f" (0x{spec.poly:0{spec.width // 4}X}{', default' if spec.name == DEFAULT_NAME else ''})"
        if spec.name in SLOW_EXACT:
            label = f"{spec.name} (`--slow-exact`)"
        hd = str(r["hd"])
        if r["hd"] == 2 or spec.name == DEFAULT_NAME:   # the weak ones, and the protocol's
            hd = f"**{hd}**"
        first = ", ".join(f"A{w}={a}" for w, a in r["first_weights"])
        out.append(f"| {label} | {hd} | {first} | {r['exact_pud']:.4g} |")
    return "\n".join(out) + "\n"


# -- Monte Carlo, stratified and Gilbert–Elliott tables (docs/experiments.md §2, §3, §5) ---

MC_8BIT = ("mrowa", "experiment", "crc", "--crc", "CRC-8/SMBUS,CRC-8/AUTOSAR,CRC-8/SAE-J1850",
           "--ber", "1e-2,3e-3,1e-3", "--frames", "50000000", "--codec-frames", "20000",
           "--strat-samples", "2000000", "--check", "--plot", "docs/figures/pud_8bit.png", "--jobs", "1", "--no-progress")
MC_16BIT = ("mrowa", "experiment", "crc", "--crc", "CRC-16/XMODEM,CRC-16/ARC,CRC-16/OPENSAFETY-B,CRC-16/EN-13757",
            "--ber", "5e-2,2e-2,1e-2", "--frames", "30000000", "--codec-frames", "20000",
            "--strat-samples", "2000000", "--check")


# -- the default course and the coupling study (docs/cluster.md, docs/imu.md) -------------

COUPLING_WINDOWS_MS = (2, 5, 10)
WALK_LABELS = {"flat": "flat, 600 mm", "turn": "turn, 90°", "course": "default course"}


def _json(output: str) -> dict:
    return json.loads(output.strip().splitlines()[-1])


def _ber(p: float) -> str:
    """A BER as the docs write it: 1e-4, not 1e-04."""
    return f"{p:.0e}".replace("e-0", "e-")


def _default_window_ms() -> int:
    from mrowa.scenario import DEFAULT_WINDOW_NS
    return DEFAULT_WINDOW_NS // 1_000_000


def _num(v, fmt: str, unit: str = "") -> str:
    if v is None:
        return "—"
    return minus(format(v, fmt)) + unit


def coupling_table(out: dict[str, str]) -> str:
    rows = _json(out["coupling-study"])["rows"]
    default_w = _default_window_ms()
    lines = ["| walk | W | walked | Δ distance | heading | Δ heading | joint RMS, worst | map RMSE (Δ) | least margin, ticks < 0 |",
             "|---|---|---|---|---|---|---|---|---|"]
    for walk in WALK_LABELS:
        mine = [r for r in rows if r["walk"] == walk and r["seed"] == 1]
        mine.sort(key=lambda r: 0 if r["coupling"] == "tight" else r["window_ms"])
        for i, r in enumerate(mine):
            label = WALK_LABELS[walk] if i == 0 else ""
            walked = (f"({r['distance_m'] * 1000:.0f} mm)" if walk == "turn" else f"{r['distance_m']:.3f} m")
            mapped = _num(r.get("map_rmse_mm"), ".2f", " mm")
            margin = _num(r["min_stability_margin_mm"], ".1f", " mm")
            if r["coupling"] == "tight":
                lines.append(f"| {label} | tight | {walked} | | {_num(r['heading_deg'], '+.2f', '°')} | | | "
                             f"{mapped} | {margin}, {r['stability_ticks_below_zero']} of {r['stability_ticks']} |")
                continue
            w = f"{r['window_ms']} ms"
            if r["window_ms"] == default_w:
                w = f"**{w}**"
            dist = "" if walk == "turn" else _num(r.get("distance_diff_pct"), "+.2f", " %")
            joints = (f"{_num(r.get('plan_joint_rms_max_deg'), '.2f', '°')} "
                      f"({_num(r.get('joint_rms_max_deg'), '.2f', '°')})")
            dmap = _num(r.get("map_rmse_diff_mm"), "+.2f")
            lines.append(f"| | {w} | {walked} | {dist} | {_num(r['heading_deg'], '+.2f', '°')} | "
                         f"{_num(r.get('heading_diff_deg'), '+.2f', '°')} | {joints} | {mapped} ({dmap}) | "
                         f"{margin}, {r['stability_ticks_below_zero']} |")
    return "\n".join(lines) + "\n"


def _course_runs(out: dict[str, str]) -> tuple[dict, dict]:
    rows = _json(out["coupling-study"])["rows"]
    course = [r for r in rows if r["walk"] == "course" and r["seed"] == 1]
    windowed = next(r for r in course if r["coupling"] == "windowed" and r["window_ms"] == _default_window_ms())
    tight = next(r for r in course if r["coupling"] == "tight")
    return windowed, tight


def default_course_table(out: dict[str, str]) -> str:
    """The default course as the course test runs it, in both couplings."""
    w, t = _course_runs(out)
    lines = [f"| the default course, seed 1 | windowed, {_default_window_ms()} ms (the default) | tight |",
             "|---|---|---|"]

    def row(label, f):
        lines.append(f"| {label} | {f(w)} | {f(t)} |")
    row("walked (of 2.4 m), falls", lambda r: f"{r['distance_m']:.3f} m, {r['falls']}")
    row("up on the plateau: the body's rise", lambda r: _num(r["body_rise_mm"], "+.1f", " mm"))
    row("heading at the end", lambda r: _num(r["heading_deg"], "+.2f", "°"))
    row("the body's tilt over the ramp / the run's largest",
        lambda r: f"{_num(r['body_tilt_ramp_max_deg'], '.2f', '°')} / {_num(r['body_tilt_max_deg'], '.2f', '°')}")
    row("`attitude_rms_deg` (largest error), `heading_rms_deg`",
        lambda r: f"{_num(r['attitude_rms_deg'], '.2f', '°')} ({_num(r['attitude_max_error_deg'], '.2f', '°')}), "
                  f"{_num(r['heading_rms_deg'], '.2f', '°')}")
    row("`map_rmse_mm` over all walked cells", lambda r: f"{_num(r['map_rmse_mm'], '.2f', ' mm')}, {r['map_cells']} cells")
    row("least stability margin; ticks below zero",
        lambda r: f"{_num(r['min_stability_margin_mm'], '.1f', ' mm')}; {r['stability_ticks_below_zero']} of {r['stability_ticks']}")
    row("the IMU part: transactions, SPI failures, stall violations",
        lambda r: (f"{r['imu']['transactions']}, {r['imu']['spi_failures']}, {r['imu']['stall_violations']}"
                   if r.get("imu") else "—"))
    row("digest", lambda r: f"`{r['digest'][:12]}`")
    return "\n".join(lines) + "\n"


def course_matrix_table(out: dict[str, str]) -> str:
    from mrowa.tools.course_matrix import CLIMBED_MM
    tight, windowed = _json(out["course-tight"]), _json(out["course-windowed"])
    by = {name: {(r["start_mm"], r["seed"]): r for r in m["runs"]}
          for name, m in (("tight", tight), ("windowed", windowed))}

    def cell(r: dict) -> str:
        if r["falls"]:
            how = f"**fell** ({r['distance_m']:.2f} m)"
        elif r["body_rise_mm"] > CLIMBED_MM:
            how = "up"
        else:
            how = f"**stalled** at {r['distance_m']:.2f} m"
        return (f"{how}; {r['stability_dips']} ({r['stability_ticks_below_zero']}), "
                f"{_num(r['min_stability_margin_mm'], '+.1f', ' mm')}, "
                f"{_num(r['heading_deg'], '+.1f', '°')}, {_num(r.get('map_rmse_mm'), '.2f', ' mm')}")

    def summary(m: dict) -> str:
        s = m["summary"]
        fell = "none falls" if not s["fell"] else f"{s['fell']} fell"
        return (f"**{s['climbed']} of {s['runs']} up**, {fell}; {s['margin_below_zero']} runs with ticks < 0, "
                f"{s['dips']} dips of {s['ticks_below_zero']} ticks in all, the least {_num(s['worst_margin_mm'], '.1f', ' mm')}; "
                f"heading to {s['worst_abs_heading_deg']:.1f}°; map {_num(s.get('mean_map_rmse_mm'), '.2f', ' mm')} on average")
    lines = [f"| start, seed | tight: up? dips (ticks < 0), least margin, heading, map | windowed, {_default_window_ms()} ms |",
             "|---|---|---|"]
    for key in sorted(by["tight"], key=lambda k: (k[0], k[1])):
        start, seed = key
        label = ("0" if start == 0 else f"{minus(format(start, '+g'))} mm") + f", {seed}"
        if start == 0 and seed == 1:
            label += " (the default)"
        lines.append(f"| {label} | {cell(by['tight'][key])} | {cell(by['windowed'][key]) if key in by['windowed'] else '—'} |")
    lines.append(f"| **all** | {summary(tight)} | {summary(windowed)} |")
    return "\n".join(lines) + "\n"


# -- the walking-level sweep (docs/experiments.md §6) -------------------------------------

def cluster_sweep_table(out: dict[str, str]) -> str:
    summ = _json(out["cluster-sweep"])["summary"]
    lines = ["| CRC | BER | corrupted accepted | corrupted commands applied | max foot error mm | min margin mm | distance m | falls | runs halted |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s in summ:
        halted = round((s["halted"] or 0) * s["runs"])
        lines.append(f"| {s['crc']} | {_ber(s['ber'])} | {s['corrupted_accepted']} | "
                     f"{s['corrupted_commands_applied']} | {_num(s['max_foot_error_mm'], '.1f')} | "
                     f"{_num(s['min_stability_margin_mm'], '.1f')} | {s['distance_m']:.3f} | {s['falls']} | "
                     f"{halted} of {s['runs']} |")
    return "\n".join(lines) + "\n"


# -- the stratified interval's coverage (docs/experiments.md §3) --------------------------

COVERAGE_HALVES = ("coverage-1", "coverage-2")      # seeds 1-50 and 51-100, one core each


def coverage_table(out: dict[str, str]) -> str:
    from mrowa.tools.experiments.pud import wilson
    merged: dict[tuple, dict] = {}
    for half in COVERAGE_HALVES:
        for r in _json(out[half])["rows"]:
            m = merged.setdefault((r["crc"], r["ber"]), {"crc": r["crc"], "ber": r["ber"], "runs": 0, "covered": 0,
                                                         "missed_low": 0, "missed_high": 0, "z_at_least_3": 0})
            for k in ("runs", "covered", "missed_low", "missed_high", "z_at_least_3"):
                m[k] += r[k]
    lines = ["| crc | BER | intervals holding the exact P_ud | coverage [95 % CI] | missed low / high | abs(z) ≥ 3 |",
             "|---|---|---|---|---|---|"]
    for r in merged.values():
        lo, hi = wilson(r["covered"], r["runs"])
        lines.append(f"| {r['crc']} | {_ber(r['ber'])} | {r['covered']} of {r['runs']} | "
                     f"{100 * r['covered'] / r['runs']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
                     f"{r['missed_low']} / {r['missed_high']} | {r['z_at_least_3']} |")
    runs = sum(r["runs"] for r in merged.values())
    covered = sum(r["covered"] for r in merged.values())
    lo, hi = wilson(covered, runs)
    lines.append(f"| **all** | | {covered} of {runs} | **{100 * covered / runs:.1f} %** [{100 * lo:.1f}, {100 * hi:.1f}] | "
                 f"{sum(r['missed_low'] for r in merged.values())} / {sum(r['missed_high'] for r in merged.values())} | "
                 f"{sum(r['z_at_least_3'] for r in merged.values())} |")
    return "\n".join(lines) + "\n"


# -- the motor through the L293D (docs/leg-node.md) ----------------------------------------

L293D_SUPPLIES_V = (4.8, 6.0, 7.2, 9.0, 12.0)
L293D_LISTINGS = {4.8: "0.20 s/60°, 8.5 kg·cm, 1.2 A", 6.0: "0.16 s/60°, 10 kg·cm, 1.2–1.8 A"}


def l293d_table(out: dict[str, str]) -> str:
    """`mrowa leg bench --no-load` and `--stall` at each supply (plant/dyno.py, the same
    calls; a second each)."""
    from mrowa.plant import dyno
    from mrowa.plant.board import BoardConfig
    from mrowa.plant.hbridge import HBridgeParams
    default_v = BoardConfig().bridge.supply_v
    lines = ["| supply | speed s/60° (rad/s) | stall torque kg·cm | stall current A | listing (servo's own driver) |",
             "|---|---|---|---|---|"]
    for v in L293D_SUPPLIES_V:
        cfg = BoardConfig(bridge=HBridgeParams(supply_v=v))
        free, stall = dyno.no_load_test(cfg), dyno.stall_test(cfg)
        ceiling = " (ceiling)" if stall["stall_current_a"] >= cfg.bridge.peak_current_a - 1e-9 else ""
        cells = [f"{v:g} V", f"{free['speed_s_per_60deg']:.3f} ({free['speed_rad_s']:.3g})",
                 f"{stall['stall_torque_kgcm']:.2f}", f"{stall['stall_current_a']:.3f}{ceiling}"]
        if v == default_v:
            cells = [f"**{cells[0]} (default)**"] + [f"**{c}**" for c in cells[1:]]
        lines.append("| " + " | ".join(cells) + f" | {L293D_LISTINGS.get(v, '—')} |")
    return "\n".join(lines) + "\n"


# the MG995's listings (docs/leg-node.md, "Motor fit"), beside the fitted motor driven with
# no bridge drop; "(fitted)": a figure the fit was made to
MOTOR_FIT_ROWS = (
    (4.8, "stall torque", "8.5 kg·cm", "stall_torque_kgcm", "{:.2f} kg·cm", False),
    (4.8, "stall current", "≈ 1.2 A", "stall_current_a", "{:.2f} A", False),
    (4.8, "speed", "0.20 s/60°", "speed_s_per_60deg", "{:.3f} s/60°", False),
    (6.0, "stall torque", "10 (other listings 11) kg·cm", "stall_torque_kgcm", "{:.1f} kg·cm", False),
    (6.0, "stall current", "1.2–1.8 A", "stall_current_a", "{:.2f} A", True),
    (6.0, "speed", "0.16 s/60°", "speed_s_per_60deg", "{:.3f} s/60°", True),
    (None, "no-load current", "≈ 0.17 A", "no_load_current_a", "{:.3f} A", True),
)


def motor_fit_table(out: dict[str, str]) -> str:
    """The motor alone (an ideal bridge: no drop, no current ceiling) on the test rig."""
    from mrowa.plant import dyno
    from mrowa.plant.board import BoardConfig
    from mrowa.plant.hbridge import HBridgeParams
    got = {}
    for v in (4.8, 6.0):
        cfg = BoardConfig(bridge=HBridgeParams(supply_v=v, drop_v=0.0, drop_ohm=0.0, peak_current_a=10.0))
        got[v] = {**dyno.no_load_test(cfg), **dyno.stall_test(cfg)}
    lines = ["| supply | quantity | listings (REFERENCES §C) | fitted model |", "|---|---|---|---|"]
    for v, what, listing, key, fmt, fitted in MOTOR_FIT_ROWS:
        value = fmt.format(got[v or 6.0][key]) + (" (fitted)" if fitted else "")
        lines.append(f"| {'any' if v is None else f'{v:g} V'} | {what} | {listing} | {value} |")
    return "\n".join(lines) + "\n"


MEASUREMENTS: dict[str, Measurement] = {
    "mc-8bit": Measurement(MC_8BIT, cpu_min=2),
    "mc-16bit": Measurement(MC_16BIT + ("--plot", "docs/figures/pud_16bit.png", "--jobs", "1", "--no-progress"),
                            cpu_min=3),
    "mc-16bit-seed1": Measurement(MC_16BIT + ("--seed", "1", "--jobs", "1", "--no-progress"), cpu_min=3),
    "stratified": Measurement(("mrowa", "experiment", "crc", "--crc", "CRC-8/SAE-J1850,CRC-16/XMODEM,CRC-16/EN-13757",
                               "--ber", "1e-3,2e-4,1e-5", "--frames", "1000000", "--codec-frames", "2000",
                               "--strat-samples", "5000000", "--check", "--plot", "docs/figures/pud_stratified.png",
                               "--jobs", "1", "--no-progress"), cpu_min=2),
    "ge": Measurement(("mrowa", "experiment", "crc", "--crc",
                       "CRC-8/SMBUS,CRC-16/XMODEM,CRC-16/KERMIT,CRC-16/ARC,CRC-16/DNP,CRC-16/EN-13757",
                       "--channel", "ge", "--p-gb", "1e-3", "--p-bg", "0.1", "--ber-bad", "0.3",
                       "--frames", "20000000", "--codec-frames", "5000", "--check", "--jobs", "1", "--no-progress"), cpu_min=5),
    "cluster-sweep": Measurement(("mrowa", "experiment", "cluster", "--crc", "CRC-16/EN-13757,none",
                                  "--ber", "1e-4,1e-3,1e-2", "--seeds", "1-3", "--duration", "10", "--jobs", "1",
                                  "--plot", "docs/figures/cluster.png", "--json", "--no-progress"),
                                 results=True, cpu_min=6),
    "coupling-study": Measurement(("mrowa.tools.coupling_study", "--walks", "flat,turn,course",
                                   "--windows", ",".join(map(str, COUPLING_WINDOWS_MS)), "--jobs", "1", "--json"),
                                  results=True, cpu_min=16),
    "coverage-1": Measurement(("mrowa.tools.coverage_study", "--seeds", "1-50", "--jobs", "1", "--json"),
                              results=True, cpu_min=25),
    "coverage-2": Measurement(("mrowa.tools.coverage_study", "--seeds", "51-100", "--jobs", "1", "--json"),
                              results=True, cpu_min=25),
    "course-tight": Measurement(("mrowa.tools.course_matrix", "--start-mm=-20,-10,0,10,20", "--seeds", "1,2",
                                 "--coupling", "tight", "--jobs", "1", "--json"), results=True, cpu_min=32),
    "course-windowed": Measurement(("mrowa.tools.course_matrix", "--start-mm=-20,-10,0,10,20", "--seeds", "1,2",
                                    "--coupling", "windowed", "--window-ms", str(_default_window_ms()),
                                    "--jobs", "1", "--json"),
                                   results=True, cpu_min=25),
}

FIGURES: dict[str, Figure] = {
    "exact-weights": Figure("docs/experiments.md", lambda out: exact_table(exact_rows()),
                            "exact weights and P_ud of the catalogue at 120 data bits"),
    "mc-8bit": Figure("docs/experiments.md", lambda out: text_block(out["mc-8bit"]),
                      "Monte Carlo against exact, the 8-bit CRCs (and pud_8bit.png)", ("mc-8bit",)),
    "mc-16bit": Figure("docs/experiments.md", lambda out: text_block(out["mc-16bit"]),
                       "Monte Carlo against exact, the 16-bit CRCs, seed 0 (and pud_16bit.png)", ("mc-16bit",)),
    "mc-16bit-seed1": Figure("docs/experiments.md", lambda out: text_block(out["mc-16bit-seed1"]),
                             "the same at seed 1", ("mc-16bit-seed1",)),
    "stratified": Figure("docs/experiments.md", lambda out: text_block(out["stratified"]),
                         "the stratified estimator far below Monte Carlo (and pud_stratified.png)", ("stratified",)),
    "ge": Figure("docs/experiments.md", lambda out: text_block(out["ge"]),
                 "Gilbert–Elliott bursts against the exact Markov DP", ("ge",)),
    "cluster-sweep": Figure("docs/experiments.md", cluster_sweep_table,
                            "the walking-level sweep, the default CRC against none (and cluster.png)",
                            ("cluster-sweep",)),
    "coverage": Figure("docs/experiments.md", coverage_table,
                       "how often the stratified estimator's 95 % interval holds the exact value", COVERAGE_HALVES),
    "motor-fit": Figure("docs/leg-node.md", motor_fit_table,
                        "the fitted motor alone against the MG995's listings"),
    "l293d": Figure("docs/leg-node.md", l293d_table,
                    "the motor through the L293D at five supplies: free speed, stall torque and current"),
    "coupling-study": Figure("docs/cluster.md", coupling_table,
                             "windowed coupling against the tight reference", ("coupling-study",)),
    "default-course": Figure("docs/cluster.md", default_course_table,
                             "the default course in both couplings", ("coupling-study",)),
    "course-attitude": Figure("docs/imu.md", default_course_table,
                              "the default course's attitude, levelling and map", ("coupling-study",)),
    "course-matrix": Figure("docs/cluster.md", course_matrix_table,
                            "the course from five starts and two seeds, both couplings",
                            ("course-tight", "course-windowed")),
}


def blocks(text: str) -> list[re.Match]:
    return list(BLOCK.finditer(text))


def remake(names: list[str], check: bool = False, root: Path = ROOT, jobs: int = 0,
           keep: bool = False) -> list[str]:
    """Re-make the named figures; rewrite their blocks (or, with check, only compare).
    Returns the names whose block changed."""
    needed = list(dict.fromkeys(m for n in names for m in FIGURES[n].needs))
    out = outputs(needed, jobs or os.cpu_count() or 1, root, keep) if needed else {}
    changed = []
    for name in names:
        fig = FIGURES[name]
        path = root / fig.doc
        text = path.read_text(encoding="utf-8")
        found = [m for m in blocks(text) if m.group("name") == name]
        if len(found) != 1:
            raise SystemExit(f"{path}: figure {name}: {len(found)} blocks, not one")
        m = found[0]
        body = fig.make(out)
        if body != m.group("body"):
            changed.append(name)
            if not check:
                path.write_text(text[:m.start("body")] + body + text[m.end("body"):], encoding="utf-8")
    return changed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.figures", description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", metavar="NAME", help=f"figures to re-make (default all: {', '.join(FIGURES)})")
    p.add_argument("--check", action="store_true", help="compare only; exit 1 if a block differs")
    p.add_argument("--jobs", type=int, default=0, help="measurements side by side (0: one per CPU)")
    p.add_argument("--list", action="store_true", help="list the figures and their measurements")
    p.add_argument("--keep", action="store_true",
                   help="take finished outputs measured on another source as they are (a change "
                        "to how the tables are laid out, not to what they measure); each is named")
    args = p.parse_args(argv)
    unknown = [n for n in args.names if n not in FIGURES]
    if unknown:
        print(f"{p.prog}: error: argument NAME: unknown figure {unknown[0]!r} (known: {', '.join(FIGURES)})",
              file=sys.stderr)
        return 2
    if args.jobs < 0:
        print(f"{p.prog}: error: argument --jobs: must be ≥ 0, got {args.jobs}", file=sys.stderr)
        return 2
    if args.list:
        for n, f in FIGURES.items():
            print(f"{n}  ({f.doc}): {f.about}")
            for m in f.needs:
                print(f"    {MEASUREMENTS[m].shown()}   [~{MEASUREMENTS[m].cpu_min:g} CPU min]")
        return 0
    try:
        changed = remake(args.names or list(FIGURES), check=args.check, jobs=args.jobs, keep=args.keep)
    except RuntimeError as e:              # a measurement that failed: its command and stderr
        print(f"{p.prog}: {e}", file=sys.stderr)
        return 1
    for name in changed:
        print(f"{'differs' if args.check else 'rewrote'}: {name} ({FIGURES[name].doc})")
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
