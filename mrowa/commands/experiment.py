"""`mrowa experiment crc|bursts|cluster`: bit-error injection measured against exact
theory (issue 7; docs/experiments.md)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mrowa.commands.common import (add_json, format_table, output_file, print_json, seed_value,
                                   say_wrote, sim_seconds)
from mrowa.errors import CheckFailed, InputError
from mrowa.firmware.protocol.crc import DEFAULT_NAME, lookup

# bounds on what is asked for, checked before any list is expanded or any point runs
MAX_SEEDS = 10_000                 # cluster runs are seconds each: more is a typo
MAX_DATA_BITS = 8192               # a 1 KiB frame; the protocol's is 120 bits
PLOT_SUFFIXES = (".png", ".svg", ".pdf")
DEFAULT_CRCS = "CRC-8/SMBUS,CRC-8/SAE-J1850,CRC-16/XMODEM,CRC-16/ARC,CRC-16/OPENSAFETY-B," \
               "CRC-16/EN-13757"


# ---- argument parsing (errors name the argument) ----------------------------------------

def parse_crcs(text: str, arg: str = "--crc") -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise InputError(f"{arg}: expected a comma-separated list of CRC names")
    out = []
    for n in names:
        try:
            out.append(lookup(n).name)
        except InputError as e:
            raise InputError(f"{arg}: {e}") from None
    if len(set(out)) != len(out):
        raise InputError(f"{arg}: a CRC is listed twice")
    return out


def parse_floats(text: str, arg: str, ok, what: str) -> list[float]:
    """A comma-separated list of distinct finite numbers, each passing `ok`; `what` says
    which values are allowed, for the error."""
    out = []
    for t in (t.strip() for t in text.split(",")):
        try:
            v = float(t)
        except ValueError:
            raise InputError(f"{arg}: expected numbers, got {t!r}") from None
        if not (math.isfinite(v) and ok(v)):
            raise InputError(f"{arg}: each value must be {what}, got {t}")
        out.append(v)
    if len(set(out)) != len(out):
        raise InputError(f"{arg}: a value is listed twice")
    return out


def parse_probs(text: str, arg: str) -> list[float]:
    return parse_floats(text, arg, lambda v: 0.0 < v < 1.0, "in (0, 1)")


def parse_prob(v: float, arg: str, open_low: bool = False) -> float:
    if not (math.isfinite(v) and (0.0 < v if open_low else 0.0 <= v) and v <= 1.0):
        raise InputError(f"{arg}: must be in {'(0' if open_low else '[0'}, 1], got {v}")
    return v


def parse_ints(text: str, arg: str, *, lo: int = 0, hi: int = 2**63 - 1,
               max_count: int = MAX_SEEDS) -> list[int]:
    """`1,2,5` or `1-4`: every value within [lo, hi], at most `max_count` of them, both
    checked before a range is expanded."""
    parts: list[tuple[int, int]] = []
    for part in (t.strip() for t in text.split(",")):
        a, dash, b = part.partition("-")
        try:
            first = int(a)
            last = int(b) if dash else first
        except ValueError:
            raise InputError(f"{arg}: expected integers or ranges like 1-4, got {part!r}") from None
        if first < 0 or last < first:
            raise InputError(f"{arg}: bad range {part!r}")
        if first < lo or last > hi:
            raise InputError(f"{arg}: values must be within {lo}..{hi}, got {part!r}")
        parts.append((first, last))
    count = sum(last - first + 1 for first, last in parts)
    if count > max_count:
        raise InputError(f"{arg}: {count} values, more than {max_count}")
    out: list[int] = []
    for first, last in parts:
        out.extend(range(first, last + 1))
    if len(set(out)) != len(out):
        raise InputError(f"{arg}: a value is listed twice")
    return out


MAX_SAMPLES = 10**12               # frames or samples per point: days of work, not a typo's 10^16
MAX_JOBS = 1024


def _count(v: int, arg: str, lo: int = 0, hi: int = MAX_SAMPLES) -> int:
    if not lo <= v <= hi:
        raise InputError(f"{arg}: must be {lo}..{hi}, got {v}")
    return v


def _ge_from(args) -> dict | None:
    if args.channel != "ge":
        for k in ("p_gb", "p_bg"):
            if getattr(args, k) is not None:
                raise InputError(f"--{k.replace('_', '-')}: only with --channel ge")
        return None
    if args.p_gb is None or args.p_bg is None:
        raise InputError("--channel ge needs --p-gb and --p-bg")
    return {"p_good_to_bad": parse_prob(args.p_gb, "--p-gb", True),
            "p_bad_to_good": parse_prob(args.p_bg, "--p-bg", True),
            "ber_good": parse_prob(args.ber_good, "--ber-good"),
            "ber_bad": parse_prob(args.ber_bad, "--ber-bad")}


def _add_channel(p) -> None:
    p.add_argument("--channel", choices=("bsc", "ge"), default="bsc",
                   help="bsc: independent bit errors at each --ber; ge: Gilbert–Elliott bursts")
    p.add_argument("--p-gb", type=float, help="GE: per-bit probability good -> bad")
    p.add_argument("--p-bg", type=float, help="GE: per-bit probability bad -> good")
    p.add_argument("--ber-good", type=float, default=0.0, help="GE: BER in the good state")
    p.add_argument("--ber-bad", type=float, default=0.5, help="GE: BER in the bad state")


def _add_parallel(p) -> None:
    p.add_argument("--jobs", type=int, default=0,
                   help="local worker processes (0: one per CPU, 1: no pool)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run the points on this Dask distributed scheduler instead")
    p.add_argument("--out", metavar="JSONL",
                   help="results file, appended as points finish; a re-run skips finished points")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--seed", type=seed_value, default=0, help="run seed (default 0)")


def register(sub) -> None:
    p = sub.add_parser("experiment", help="bit-error injection experiments (issue 7)",
                       description="Undetected-error experiments: exact theory vs measurement.")
    esub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    esub.required = True

    c = esub.add_parser("crc", help="P_ud per CRC x BER: exact, Monte Carlo, stratified",
                        description="Exact P_ud from the weight distribution (MacWilliams), "
                                    "Monte Carlo through the codec and the vectorised engine, "
                                    "and the stratified estimator.")
    c.add_argument("--crc", default=DEFAULT_CRCS, help=f"CRC names (default {DEFAULT_CRCS})")
    c.add_argument("--data-bits", type=int,
                   help=f"data bits per frame (default: the protocol's 120 on the wire; at "
                        f"most {MAX_DATA_BITS})")
    c.add_argument("--ber", default="1e-2,3e-3,1e-3", help="bit-error rates (default 1e-2,3e-3,1e-3)")
    _add_channel(c)
    c.add_argument("--frames", type=int, default=10_000_000,
                   help="vectorised Monte Carlo frames per point (default 1e7)")
    c.add_argument("--codec-frames", type=int, default=20_000,
                   help="frames per point through the real codec/crcmod, checked bit for bit "
                        "against the engine (default 20000)")
    c.add_argument("--strat-samples", type=int, default=2_000_000,
                   help="stratified estimator budget per point (0: off; default 2e6)")
    c.add_argument("--exact-only", action="store_true", help="theory only, no sampling")
    c.add_argument("--slow-exact", action="store_true",
                   help="exact weights for CRC-32 too: stream its 2^32 dual words (~1.5 min "
                        "per CRC and length, cached in $MROWA_CACHE or ~/.cache/mrowa)")
    c.add_argument("--check", action="store_true",
                   help="exit 1 unless the engine matches crcmod bit for bit and every z "
                        "(Monte Carlo where >= 30 escapes are expected, and the stratified), "
                        "taken as a count's, stays below the bound all of them keep with "
                        "99%% probability when the engine is right")
    c.add_argument("--plot", metavar="PNG", help="write P_ud against BER (log-log)")
    _add_parallel(c)
    add_json(c)
    c.set_defaults(func=run_crc)

    b = esub.add_parser("bursts", help="burst detection: every burst <= r caught, escape "
                                       "fractions of longer ones",
                        description="Bursts (first and last bit flipped, interior uniform) on "
                                    "the protocol frame, exhaustive where feasible.")
    b.add_argument("--crc", default="CRC-8/SMBUS,CRC-16/XMODEM,CRC-16/ARC,CRC-16/EN-13757")
    b.add_argument("--lengths", help="burst lengths, e.g. 1-24 (default 1..r+4 per CRC)")
    b.add_argument("--order", choices=("crc", "wire", "both"), default="both",
                   help="bit order bursts are counted in (default both)")
    b.add_argument("--samples", type=int, default=2_000_000,
                   help="samples per length when exhaustive is too many (default 2e6)")
    b.add_argument("--seed", type=seed_value, default=0)
    add_json(b)
    b.set_defaults(func=run_bursts)

    k = esub.add_parser("cluster", help="sweep full cluster runs over CRC x channel x BER x seed",
                        description="Each point is `mrowa run --json`; results are written as "
                                    "they finish and a re-run skips finished points.")
    k.add_argument("scenario", nargs="?", help="scenario TOML for every run")
    k.add_argument("--crc", default=f"{DEFAULT_NAME},none")
    k.add_argument("--ber", default="1e-4,1e-3,1e-2")
    _add_channel(k)
    k.add_argument("--seeds", default="1-3",
                   help=f"run seeds, e.g. 1-5 or 1,4,9 (default 1-3; at most {MAX_SEEDS})")
    k.add_argument("--duration", type=sim_seconds, default=20.0,
                   help="simulated seconds per run (at most 86400, a day)")
    k.add_argument("--plot", metavar="PNG", help="write the summary plots")
    k.add_argument("--engine", choices=("twin", "cluster"), default="twin",
                   help="each point on the in-process twin (the default: the eight processes' "
                        "run bit for bit, in the sweep's worker) or as the eight processes of "
                        "`mrowa run`")
    _add_parallel(k)
    add_json(k)
    k.set_defaults(func=run_cluster)


# ---- experiment crc ----------------------------------------------------------------------

def run_crc(args) -> int:
    from mrowa.tools.experiments import crc_experiment as ce
    from mrowa.tools.experiments import montecarlo, sweep

    crcs = parse_crcs(args.crc)
    ge = _ge_from(args)
    bers = parse_probs(args.ber, "--ber") if ge is None else []
    _outputs(args)
    k = montecarlo.PROTOCOL_DATA_BITS if args.data_bits is None else args.data_bits
    if not 1 <= k <= MAX_DATA_BITS:
        raise InputError(f"--data-bits: must be 1..{MAX_DATA_BITS}, got {k}")
    if not args.exact_only and k % 8:
        raise InputError(f"--data-bits: the sampled paths need whole bytes, got {k} "
                         "(use --exact-only)")
    if ge is not None and k % 8:
        raise InputError(f"--data-bits: a GE channel needs whole bytes, got {k}")
    frames = _count(args.frames, "--frames", 1)
    points = ce.make_points(crcs, bers, k, ge=ge, frames=frames,
                            codec_frames=_count(args.codec_frames, "--codec-frames"),
                            strat_samples=_count(args.strat_samples, "--strat-samples"),
                            seed=args.seed, exact_only=args.exact_only,
                            slow_exact=args.slow_exact)
    _count(args.jobs, "--jobs", hi=MAX_JOBS)
    rep = sweep.run_sweep(ce.crc_point, points, Path(args.out) if args.out else None,
                          jobs=1 if args.exact_only else args.jobs, scheduler=args.scheduler,
                          progress=not (args.no_progress or args.json), desc="experiment crc")
    _raise_failed(rep)
    rows = [r["result"] for r in rep.records]
    if args.json:
        print_json(rows)
    elif args.exact_only:
        head = ["crc", "data bits", "ber", "hd", "first A_w", "exact P_ud", "method"]
        print(format_table(head, [[r["crc"], r["data_bits"], f"{r['ber']:.3g}",
                                   r["hd"] if r["hd"] is not None else "-",
                                   ", ".join(f"A{w}={a}" for w, a in r["first_weights"] or []) or "-",
                                   "-" if r["exact_pud"] is None else f"{r['exact_pud']:.4g}",
                                   r["exact_method"]] for r in rows]))
    else:
        head, body = ce.table_rows(rows)
        print(format_table(head, body))
    if args.plot:
        if not any(r["channel"] == "bsc" for r in rows):
            raise InputError("--plot: P_ud against BER needs --channel bsc")
        ce.plot(rows, args.plot)
        say_wrote(args.plot, args.json)
    if args.out:
        say_wrote(args.out, args.json)
    if args.check and not args.exact_only:
        bad = ce.check_rows(rows)
        if bad:
            raise CheckFailed("; ".join(bad))
    return 0


def _outputs(args) -> None:
    """--out, --plot and --scheduler checked before any point runs (nothing is created)."""
    output_file("--out", args.out)
    output_file("--plot", args.plot, PLOT_SUFFIXES)
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        raise InputError(f"--scheduler must be an address like tcp://HOST:PORT, got {args.scheduler!r}")


def _raise_failed(rep) -> None:
    if rep.failed:
        first = rep.failed[0]
        raise CheckFailed(f"{len(rep.failed)} point(s) failed, first {first['params']}: "
                          f"{first['error']}")


# ---- experiment bursts ---------------------------------------------------------------------

def run_bursts(args) -> int:
    from mrowa.bus.faults import seed_for
    from mrowa.firmware.protocol.codec import DATA_BYTES
    from mrowa.tools.experiments import bursts

    crcs = [c for c in parse_crcs(args.crc) if lookup(c).width]
    if not crcs:
        raise InputError("--crc: bursts need a CRC (\"none\" detects nothing)")
    # a burst is at most the frame: its data bits and the widest CRC's
    frame_bits = DATA_BYTES * 8 + max(lookup(c).width for c in crcs)
    lengths = (parse_ints(args.lengths, "--lengths", lo=1, hi=frame_bits, max_count=frame_bits)
               if args.lengths else None)
    samples = _count(args.samples, "--samples", 1)
    orders = ("crc", "wire") if args.order == "both" else (args.order,)
    rows = []
    for c in crcs:
        r = lookup(c).width
        ls = lengths or list(range(1, r + 5))
        for order in orders:
            rng = np.random.default_rng(seed_for(args.seed, f"experiment.bursts/{c}/{order}"))
            rows.extend(bursts.burst_row(c, DATA_BYTES, n, order, samples, rng) for n in ls)
    if args.json:
        print_json([r.as_json() for r in rows])
        return 0
    body = []
    for r in rows:
        lo, hi = r.ci
        body.append([r.crc, r.order, r.length, r.patterns, "yes" if r.exhaustive else "sampled",
                     r.escapes, f"{r.fraction:.3g}", f"[{lo:.3g}, {hi:.3g}]",
                     f"{r.expected:.3g}"])
    print(format_table(["crc", "order", "length", "patterns", "exhaustive", "escapes",
                        "fraction", "95% CI", "theory"], body))
    return 0


# ---- experiment cluster --------------------------------------------------------------------

def run_cluster(args) -> int:
    from mrowa.tools.experiments import cluster_experiment as ke
    from mrowa.tools.experiments import sweep

    crcs = parse_crcs(args.crc)
    ge = _ge_from(args)
    bers = parse_probs(args.ber, "--ber") if ge is None else []
    seeds = parse_ints(args.seeds, "--seeds")
    _outputs(args)
    if args.scenario and not Path(args.scenario).is_file():
        raise InputError(f"scenario {args.scenario}: no such file")
    # every run reads the same scenario: it is validated here, whole, so a bad file is
    # bad input (exit 2) said once, not a failure of every point
    from mrowa.cluster.options import RunOptions
    RunOptions(scenario_path=str(Path(args.scenario).resolve()) if args.scenario else None,
               duration_s=args.duration).validate()
    if ge is not None:
        ke.ge_scenario_text(args.scenario, ge)          # fail early on a bad base file
    _count(args.jobs, "--jobs", hi=MAX_JOBS)
    ok, why = ke.mrowa_run_supports_sweep()
    if not ok:
        raise InputError(f"experiment cluster needs the cluster's `mrowa run` (issue 5): {why}")
    points = ke.make_points(crcs, bers, seeds, args.duration,
                            str(Path(args.scenario).resolve()) if args.scenario else None, ge,
                            engine=args.engine)
    rep = sweep.run_sweep(ke.cluster_point, points, Path(args.out) if args.out else None,
                          jobs=args.jobs, scheduler=args.scheduler,
                          progress=not (args.no_progress or args.json), desc="experiment cluster")
    _raise_failed(rep)
    summ = ke.summary([r["result"] for r in rep.records])
    if args.json:
        print_json({"runs": [r["result"] for r in rep.records], "summary": summ})
    else:
        head = ["crc", "channel", "ber", "runs", *ke.METRICS]
        print(format_table(head, [[s["crc"], s["channel"], "-" if s["ber"] is None else
                                   f"{s['ber']:.3g}", s["runs"],
                                   *["-" if s[m] is None else (f"{s[m]:.4g}" if isinstance(
                                       s[m], float) else s[m]) for m in ke.METRICS]]
                                  for s in summ]))
    if args.plot:
        ke.plot(summ, args.plot, f"{args.duration:g} s a run, seeds {args.seeds}, "
                f"{'the default scenario' if not args.scenario else Path(args.scenario).name}")
        say_wrote(args.plot, args.json)
    if args.out:
        say_wrote(args.out, args.json)
    return 0
