"""The conformance suite on the built-in leg node: its wall time in each coupling.

The whole suite (leg and master cases) in each coupling, interleaved, and its slowest case.

Target: the whole suite in under 20 s in either coupling (a figure once asserted in
tests/test_conformance.py, which holds no wall-clock bound now)."""

from __future__ import annotations

import statistics

from mrowa.tools.conformance import runner

REPEATS = 3


def run() -> list[tuple]:
    walls: dict[str, list[float]] = {c: [] for c in runner.COUPLINGS}
    slowest: dict[str, tuple[float, str]] = {c: (0.0, "") for c in runner.COUPLINGS}
    started: dict[str, int] = {}
    cases = 0
    for _ in range(REPEATS):              # interleaved, so both see the same load
        for c in runner.COUPLINGS:
            r = runner.run_all(seed=1, coupling=c)
            if not r.passed:
                raise RuntimeError(f"the built-in node failed the suite ({c}): "
                                   f"{[x.name for x in r.cases if not x.passed]}")
            walls[c].append(r.wall_s)
            slowest[c] = max(slowest[c], max((x.wall_s, x.name) for x in r.cases))
            started[c], cases = r.processes, len(r.cases)
    rows = []
    for c in runner.COUPLINGS:
        rows.append((f"{c}: the whole suite ({cases} cases)", statistics.median(walls[c]), "s",
                     f"median of {REPEATS}; target < 20; {started[c]} node start-ups"))
        rows.append((f"{c}: slowest case ({slowest[c][1]})", slowest[c][0], "s",
                     f"worst of {REPEATS}"))
    return rows
