"""A run judged against its scenario's `[expect]` (mrowa/scenario.py `Expect`;
docs/cluster.md "Run outcomes"): a fall, a halt or a broken bound becomes one sentence in
the summary's `problems`, with the figure and the bound, and `mrowa run` exits 1.

Falls and halts are judged on every run (none allowed without a table). Distance and
heading are where the walk ended, so they are judged only on a run that reached its end
(the scenario's duration, or its commands done and settled): a run cut short by
`--duration` is not held to the whole walk's bounds, and its summary says so."""

from __future__ import annotations

from dataclasses import dataclass

from mrowa.firmware.master.error_policy import HALT_OVERCURRENT


@dataclass(frozen=True)
class Events:
    """What the world saw happen, beside the summary's figures."""

    fall_ns: int | None = None           # the first fall, and how it fell
    fall_why: str = ""
    halt_ns: int | None = None           # the master stopped the walk, naming a leg
    failed_leg: int = 0
    reached_end: bool = True             # the scenario's duration, or its commands done
    cut_short: str = ""                  # why not, when not
    halt_cause: int = 0                  # error_policy.HALT_*: why the master halted


def judge(expect, r: dict, ev: Events) -> tuple[list[str], dict]:
    """(problems, the summary's `expect` object: each bound with its figure and whether
    it held, None where not judged) for the summary `r`."""
    problems: list[str] = []
    checks: list[dict] = []

    def check(key: str, bound, value, met) -> None:
        checks.append({"key": key, "bound": bound, "value": value, "met": met})

    falls = int(r["falls"])
    check("falls", expect.falls, falls, falls <= expect.falls)
    if falls > expect.falls:
        when = f"at t = {ev.fall_ns / 1e9:.3f} s" if ev.fall_ns is not None else ""
        what = (f"the robot fell {when}" if falls == 1 else
                f"the robot fell {falls} times, first {when}")
        problems.append(f"{what} ({ev.fall_why}): {falls} fall{'s' * (falls > 1)}, "
                        f"{expect.falls} allowed ([expect] falls)")
    halts = int(ev.halt_ns is not None)
    check("halts", expect.halts, halts, halts <= expect.halts)
    if halts > expect.halts:
        why = (f"a joint of leg {ev.failed_leg} kept tripping its overcurrent protection"
               if ev.halt_cause == HALT_OVERCURRENT else f"leg {ev.failed_leg} failed its link")
        problems.append(f"the master stopped the walk at t = {ev.halt_ns / 1e9:.3f} s: {why}; "
                        f"1 halt, {expect.halts} allowed ([expect] halts)")

    margin = r.get("min_stability_margin_mm")
    if expect.min_margin_mm is not None:
        met = None if margin is None else margin >= expect.min_margin_mm
        check("min_margin_mm", expect.min_margin_mm, margin, met)
        if met is False:
            problems.append(f"the least static stability margin was {margin:.1f} mm (below zero "
                            f"at {r['stability_ticks_below_zero']} of {r['stability_ticks']} gait "
                            f"ticks): below [expect] min_margin_mm = {expect.min_margin_mm:g}")

    d_mm = r["distance_m"] * 1000.0
    c_mm = r["commanded_distance_m"] * 1000.0
    heading = r["heading_deg"]
    end_bounds = (("min_distance_mm", expect.min_distance_mm, d_mm, "below"),
                  ("max_distance_mm", expect.max_distance_mm, d_mm, "above"),
                  ("min_heading_deg", expect.min_heading_deg, heading, "below"),
                  ("max_heading_deg", expect.max_heading_deg, heading, "above"))
    for key, bound, value, side in end_bounds:
        if bound is None:
            continue
        if not ev.reached_end:
            check(key, bound, value, None)
            continue
        met = value >= bound if side == "below" else value <= bound
        check(key, bound, value, met)
        if met:
            continue
        if key.endswith("distance_mm"):
            problems.append(f"the body walked {d_mm:.1f} mm (commanded {c_mm:.1f} mm): "
                            f"{side} [expect] {key} = {bound:g}")
        else:
            problems.append(f"the heading changed by {heading:+.1f}°: {side} [expect] "
                            f"{key} = {bound:g}")
    out = {"stated": bool(expect.stated), "checks": checks,
           "not_judged": None if ev.reached_end or not any(
               c["met"] is None for c in checks) else ev.cut_short}
    return problems, out
