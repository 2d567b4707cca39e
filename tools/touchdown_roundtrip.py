"""Where a landed foot is sent, against where it stands: the levelling's round trip.

    python -m mrowa.tools.touchdown_roundtrip [SCENARIO] [--start-mm Y] [--seed N]
                                              [--ber P] [--duration S] [--over MM] [--json]

At a touchdown the master measures the foot (the joints its leg reports), turns it level
by the attitude estimate (the foothold, firmware/master/footholds.py) and sends its
targets back through the levelling's correction (firmware/master/levelling.py). Where the
estimate and the correction differ, the foot is sent off where it stands: above it (the
foot rises off the ground) or below it (it presses the body off the other feet). One row
per touchdown: its time, the leg, the estimate's and the correction's roll and pitch, and
`sent − stood`, the z (O_i, mm) of the measured foot after that round trip less its own.

The run is the in-process twin (the eight processes' run bit for bit), of the scenario
(default: the default course), its start moved by --start-mm along the walk as
tools/course_matrix moves it. Rows at least --over mm off are listed (default 2; 0 lists
every touchdown); the last line summarises all of them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from mrowa.commands.common import finite_float, positive_number, seed_value
from mrowa.commands.run import probability
from mrowa.errors import InputError


def trace(opts, unit=None) -> tuple[list[dict], dict]:
    """(one row per touchdown, the run's summary)."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.master_node import build
    unit = unit if unit is not None else build(opts)
    rows: list[dict] = []

    def seen(leg: int, p_body, z_level: float) -> None:
        geom = unit.planner.legs[leg - 1]
        sent = unit.levelling.to_body(geom, np.array([p_body[0], p_body[1], z_level]))
        est = unit.attitude_rpy()
        rows.append({"t_s": unit.next_tick_ns / 1e9, "leg": leg,
                     "estimate_deg": None if est is None else [math.degrees(est[0]), math.degrees(est[1])],
                     "correction_deg": [math.degrees(unit.levelling.roll_rad),
                                        math.degrees(unit.levelling.pitch_rad)],
                     "sent_minus_stood_mm": float(sent[2] - p_body[2])})
    unit.footholds.on_touchdown = seen
    summary = inprocess.loop(opts, unit=unit).run()
    return rows, summary


def summarise(rows: list[dict]) -> dict:
    off = np.abs([r["sent_minus_stood_mm"] for r in rows])
    if not len(off):
        return {"touchdowns": 0}
    return {"touchdowns": len(off), "median_abs_mm": float(np.median(off)),
            "p90_abs_mm": float(np.percentile(off, 90)), "max_abs_mm": float(off.max()),
            "share_over_2_mm": float((off > 2.0).mean())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.touchdown_roundtrip",
                                description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", help="scenario file (default: the default course)")
    p.add_argument("--start-mm", type=finite_float, default=None, help="move the start along the walk, mm")
    p.add_argument("--seed", type=seed_value, default=1, help="run seed (default 1)")
    p.add_argument("--ber", type=probability, default=None, help="bit error rate on the bus (default none)")
    p.add_argument("--duration", type=positive_number("s"), default=None,
                   help="simulated seconds (default: the scenario's)")
    p.add_argument("--over", type=finite_float, default=2.0, help="list touchdowns at least this far off, mm")
    p.add_argument("--json", action="store_true", help="every row and the summary as JSON")
    a = p.parse_args(argv)
    from mrowa.cluster.options import RunOptions
    try:
        with tempfile.TemporaryDirectory(prefix="mrowa-roundtrip-") as d:
            scenario = a.scenario
            if a.start_mm is not None:
                if scenario is not None:
                    raise InputError("--start-mm: moves the default course's start; not with a scenario file")
                scenario = str(Path(d) / "start.toml")
                Path(scenario).write_text(f"[start]\ny_mm = {float(a.start_mm)!r}\n")
            rows, run = trace(RunOptions(scenario_path=scenario, seed=a.seed, ber=a.ber,
                                         duration_s=a.duration))
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    total = summarise(rows)
    if a.json:
        print(json.dumps({"rows": rows, "summary": total, "digest": run["digest"]}))
        return 0
    print("t s      leg  estimate roll/pitch °  correction roll/pitch °  sent − stood mm")
    for r in rows:
        if abs(r["sent_minus_stood_mm"]) >= a.over:
            est = "—" if r["estimate_deg"] is None else "%+.2f %+.2f" % tuple(r["estimate_deg"])
            print(f"{r['t_s']:8.2f} {r['leg']:3d}  {est:>21}  {'%+.2f %+.2f' % tuple(r['correction_deg']):>23}"
                  f"  {r['sent_minus_stood_mm']:+14.2f}")
    if total["touchdowns"]:
        print(f"{total['touchdowns']} touchdowns: |sent − stood| median {total['median_abs_mm']:.2f} mm, "
              f"90 % {total['p90_abs_mm']:.2f} mm, largest {total['max_abs_mm']:.2f} mm; "
              f"{100 * total['share_over_2_mm']:.1f} % over 2 mm (digest {run['digest'][:12]})")
    else:
        print(f"no touchdowns (digest {run['digest'][:12]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
