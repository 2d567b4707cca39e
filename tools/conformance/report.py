"""The suite's results as a table, as JSON, and as JUnit XML (one testcase per case,
classname = the clause, the seed a property) for CI."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from mrowa.commands.common import format_table
from mrowa.tools.conformance.clauses import NOT_A_NODE_CLAUSE, SPEC_CLAUSES
from mrowa.tools.conformance.runner import SuiteResult, leg_case_list, master_case_list

SUITE_NAME = "mrowa-conformance"


def _clause_key(c: str) -> tuple:
    return tuple(int(p) for p in c[1:].split("."))


def coverage() -> tuple[list[str], list[str]]:
    """(clauses some case checks, clauses none does), in the spec's order."""
    legs = leg_case_list()
    cited = {c.clause for c in legs} | {a for c in legs for a in c.also}
    cited |= {c.clause for c in master_case_list()}
    covered = [c for c in SPEC_CLAUSES if c in cited]
    return covered, [c for c in SPEC_CLAUSES if c not in cited]


def table(r: SuiteResult) -> str:
    rows = [[c.clause, c.name, c.verdict, f"{c.sim_ns / 1e6:.0f} ms"] for c in r.cases]
    lines = [format_table(["clause", "case", "verdict", "simulated"], rows)]
    for c in r.cases:
        for m in c.messages:
            lines.append(f"FAIL {c.clause} {c.name}: {m}")
    covered, missing = coverage()
    n_pass = sum(c.passed for c in r.cases)
    lines.append(f"clauses covered ({len(covered)}): {' '.join(covered)}")
    lines.append("clauses not covered: " + "; ".join(
        f"{c} ({NOT_A_NODE_CLAUSE.get(c, 'no case yet')})" for c in missing))
    lines.append(f"{n_pass}/{len(r.cases)} cases passed; node: {r.node} (leg {r.leg}); "
                 f"seed {r.seed}; {r.coupling} coupling; {r.processes} node start(s); {r.wall_s:.1f} s wall")
    return "\n".join(lines)


def to_json(r: SuiteResult) -> dict:
    covered, missing = coverage()
    return {"passed": r.passed, "seed": r.seed, "node": r.node, "leg": r.leg, "coupling": r.coupling,
            "wall_s": round(r.wall_s, 3), "node_starts": r.processes,
            "clauses_covered": covered, "clauses_not_covered": missing,
            "cases": [{"clause": c.clause, "case": c.name, "side": c.side, "title": c.title,
                       "verdict": c.verdict.lower(), "sim_ns": c.sim_ns,
                       "wall_s": round(c.wall_s, 4), "checks": c.checks,
                       "failures": c.messages} for c in r.cases]}


def junit(r: SuiteResult) -> ET.ElementTree:
    failures = sum(not c.passed for c in r.cases)
    suite = ET.Element("testsuite", name=SUITE_NAME, tests=str(len(r.cases)),
                       failures=str(failures), errors="0", skipped="0",
                       time=f"{r.wall_s:.3f}")
    props = ET.SubElement(suite, "properties")
    for k, v in (("seed", r.seed), ("node", r.node), ("leg", r.leg), ("coupling", r.coupling)):
        ET.SubElement(props, "property", name=k, value=str(v))
    for c in r.cases:
        tc = ET.SubElement(suite, "testcase", classname=c.clause, name=c.name,
                           time=f"{c.wall_s:.4f}")
        tp = ET.SubElement(tc, "properties")
        ET.SubElement(tp, "property", name="simulated_ns", value=str(c.sim_ns))
        if not c.passed:
            f = ET.SubElement(tc, "failure", message=c.messages[0] if c.messages else "failed",
                              type="ConformanceFailure")
            f.text = "\n".join(c.messages)
    root = ET.Element("testsuites", name=SUITE_NAME, tests=str(len(r.cases)),
                      failures=str(failures))
    root.append(suite)
    return ET.ElementTree(root)


def write_junit(r: SuiteResult, path: Path) -> None:
    """Whole under its name or not at all (mrowa/outfiles.py: OutputError naming it)."""
    from mrowa.outfiles import replacing
    tree = junit(r)
    ET.indent(tree)
    with replacing(path) as tmp:
        tree.write(tmp, encoding="utf-8", xml_declaration=True)
