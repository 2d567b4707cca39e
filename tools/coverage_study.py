"""Does the stratified estimator's 95 % interval cover the exact P_ud 95 % of the time?

    python -m mrowa.tools.coverage_study [--crc A,B,..] [--ber P1,P2,..] [--seeds 1-200]
                                         [--strat-samples S] [--jobs N] [--out FILE] [--json]

Each point is one stratified estimate (`mrowa experiment crc`'s, the same code and the same
seeding, its Monte Carlo and codec parts off) at one (CRC, BER, seed). Over the seeds a
(CRC, BER) row counts the intervals that hold the exact value (MacWilliams), with the
coverage's own 95 % Wilson interval, and the estimates whose z against the exact value
(the `--check` statistic) reaches 3: a normal estimator does so 0.27 % of the time.

The defaults are `mrowa experiment crc`'s: its CRCs (those with exact weights) and BERs,
2·10^6 samples a point. Points go through the sweep runner (tools/experiments/sweep.py):
parallel workers, and with --out a JSON-lines file that a re-run resumes from.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mrowa.commands.common import format_table, non_negative_int, positive_int
from mrowa.commands.experiment import DEFAULT_CRCS, parse_floats, parse_ints
from mrowa.errors import InputError, OutputError
from mrowa.tools.experiments import sweep
from mrowa.tools.experiments.pud import wilson

DEFAULT_BERS = "1e-2,3e-3,1e-3"
DEFAULT_STRAT = 2_000_000
Z_LIMIT = 3.0                      # what `experiment crc --check` fails on


def coverage_point(params: dict) -> dict:
    """One stratified estimate, as `experiment crc` makes it at this seed."""
    from mrowa.tools.experiments.crc_experiment import crc_point
    r = crc_point({"crc": params["crc"], "ber": params["ber"], "data_bits": params.get("data_bits", 120),
                   "channel": "bsc", "frames": 0, "codec_frames": 0,
                   "strat_samples": params["strat_samples"], "seed": params["seed"]})
    s = r["stratified"]
    return {"exact": r["exact_pud"], "estimate": s["estimate"], "ci_low": s["ci_low"],
            "ci_high": s["ci_high"], "z": s["z"], "samples": s["samples"]}


def rows(records: list[dict]) -> list[dict]:
    groups: dict[tuple, list[dict]] = {}
    for rec in records:
        if rec.get("status") == "ok":
            groups.setdefault((rec["params"]["crc"], rec["params"]["ber"]), []).append(rec["result"])
    out = []
    for (crc, ber), rs in groups.items():
        covered = sum(r["ci_low"] <= r["exact"] <= r["ci_high"] for r in rs)
        below = sum(r["ci_high"] < r["exact"] for r in rs)     # the interval too low
        z_out = sum(r["z"] is not None and abs(r["z"]) >= Z_LIMIT for r in rs)
        lo, hi = wilson(covered, len(rs))
        out.append({"crc": crc, "ber": ber, "runs": len(rs), "covered": covered, "coverage": covered / len(rs),
                    "coverage_ci": [lo, hi], "missed_low": below, "missed_high": len(rs) - covered - below,
                    "z_at_least_3": z_out})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.coverage_study",
                                description="the stratified estimator's 95 % interval against the exact P_ud")
    p.add_argument("--crc", default=DEFAULT_CRCS, help="CRC names (default: experiment crc's)")
    p.add_argument("--ber", default=DEFAULT_BERS, help=f"bit-error rates (default {DEFAULT_BERS})")
    p.add_argument("--seeds", default="1-200", help="run seeds, e.g. 1-200 (default)")
    p.add_argument("--strat-samples", type=positive_int, default=DEFAULT_STRAT,
                   help=f"samples a point (default {DEFAULT_STRAT:.0e}, experiment crc's)")
    p.add_argument("--jobs", type=non_negative_int, default=0, help="worker processes (0: one per CPU)")
    p.add_argument("--out", default=None, help="JSON-lines results file (resumable)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    try:
        from mrowa.commands.experiment import parse_crcs
        crcs = parse_crcs(args.crc)
        bers = parse_floats(args.ber, "--ber", lambda v: 0.0 < v < 0.5, "in (0, 0.5)")
        seeds = parse_ints(args.seeds, "--seeds")
    except InputError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    points = sweep.grid(crc=crcs, ber=bers, seed=seeds)
    points = [{**pt, "strat_samples": args.strat_samples} for pt in points]
    try:
        rep = sweep.run_sweep(coverage_point, points, Path(args.out) if args.out else None,
                              jobs=args.jobs, progress=not args.json and sys.stderr.isatty(),
                              desc="coverage")
    except OutputError as e:
        print(f"{p.prog}: {e}", file=sys.stderr)
        return 1
    except (OSError, InputError) as e:
        print(f"{p.prog}: error: --out: {e}", file=sys.stderr)
        return 2
    table = rows(rep.records)
    runs = sum(r["runs"] for r in table)
    covered = sum(r["covered"] for r in table)
    total = {"runs": runs, "covered": covered, "coverage": covered / runs if runs else None,
             "coverage_ci": list(wilson(covered, runs)) if runs else None,
             "z_at_least_3": sum(r["z_at_least_3"] for r in table)}
    if args.json:
        print(json.dumps({"rows": table, "all": total, "strat_samples": args.strat_samples,
                          "failed": [{**r["params"], "error": r["error"]} for r in rep.failed]}, sort_keys=True))
    else:
        print(format_table(["crc", "ber", "runs", "covered", "coverage", "95% CI", "missed low", "missed high",
                            f"|z| >= {Z_LIMIT:g}"],
                           [[r["crc"], f"{r['ber']:.3g}", r["runs"], r["covered"], f"{r['coverage']:.3f}",
                             f"[{r['coverage_ci'][0]:.3f}, {r['coverage_ci'][1]:.3f}]", r["missed_low"],
                             r["missed_high"], r["z_at_least_3"]] for r in table]))
        if runs:
            print(f"all: {covered} of {runs} intervals hold the exact value ({total['coverage']:.3f}, "
                  f"95% CI [{total['coverage_ci'][0]:.3f}, {total['coverage_ci'][1]:.3f}]); "
                  f"{total['z_at_least_3']} with |z| >= {Z_LIMIT:g}")
        for rec in rep.failed:
            print(f"FAILED {rec['params']}: {rec['error']}", file=sys.stderr)
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
