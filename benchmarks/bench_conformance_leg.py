"""Conformance suite, one leg: wall time of the leg cases against the built-in node.

The whole leg suite (`mrowa conformance --no-master`) against the built-in leg node
started as a process, as `mrowa conformance` runs it, in each coupling; the bound is 20 s
for one leg (issue 16), a figure here rather than a timed test."""

from __future__ import annotations

import time

from mrowa.tools.conformance import runner

BOUND_S = 20.0


def run():
    rows = []
    for coupling in runner.COUPLINGS:
        t = time.monotonic()
        r = runner.run_all(seed=1, master=False, coupling=coupling)
        wall = time.monotonic() - t
        rows.append((f"leg suite, {coupling} ({len(r.cases)} cases, {r.processes} starts)", wall,
                     "s", f"bound {BOUND_S:.0f} s; {'all pass' if r.passed else 'FAILED'}"))
    return rows
