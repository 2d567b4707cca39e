"""`make mutation`: the conformance suite's mutation score (docs/conformance.md "Mutation
score"). mutmut mutates the reference leg endpoint (firmware/protocol/slave.py) and the
leg firmware's command handling (firmware/leg/spi_slave.py, the command methods of
firmware/leg/servo.py); the only test is the leg suite run against the built-in node in
this process (tools/mutation_suite.py, one pytest test per case); the score is the share
of non-equivalent mutants that some case kills.

mutmut names a mutant by the path of its file, and the trampoline it puts in each
function compares that name with the function's module. The package maps top-level
folders to `mrowa.*` (pyproject.toml package-dir), so the files are staged first as the
installed package lays them out, `src/mrowa/firmware/...`, and mutmut runs there
(build/mutation/); its paths are `src/mrowa/...`, its mutant names `mrowa.firmware...`.

    python -m mrowa.tools.mutation            # stage, run mutmut (one worker), report
    python -m mrowa.tools.mutation --report   # the report of the last run only
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

from mrowa.tools.package_layout import ROOT, stage as stage_package

STAGE = ROOT / "build" / "mutation"
# functions of a mutated file that are not command handling: no mutants there (the
# servo loop, construction and status of the leg firmware; the keypoint queue, which no
# protocol command reaches)
NOT_COMMAND_HANDLING = {
    "src/mrowa/firmware/leg/servo.py": ("__init__", "timer_period_ns", "on_timer", "status",
                                        "queue_keypoint", "_joint"),
}
SURVIVING = ("survived", "no tests", "suspicious", "not checked")


def _config() -> dict:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))
    return data["tool"]["mutmut"]


def _mark_not_mutated(path: Path, names: tuple[str, ...]) -> None:
    """`# pragma: no mutate block` on the header line of each named function."""
    src = path.read_text("utf-8")
    lines = src.splitlines(keepends=True)
    found = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name in names:
            i = node.body[0].lineno - 2          # the line ending the header (its colon)
            while not lines[i].rstrip().endswith(":"):
                i -= 1
            lines[i] = lines[i].rstrip("\n") + "  # pragma: no mutate block\n"
            found.add(node.name)
    missing = set(names) - found
    if missing:
        raise SystemExit(f"tools/mutation.py: {path}: no function {sorted(missing)}")
    path.write_text("".join(lines), "utf-8")


def stage(dest: Path = STAGE) -> None:
    """build/mutation/: src/mrowa as installed, the suite's test, and a pyproject.toml
    holding [tool.mutmut] (from ours) and a pytest table without our addopts."""
    cfg = _config()
    stage_package(dest / "src")
    for rel, names in NOT_COMMAND_HANDLING.items():
        _mark_not_mutated(dest / rel, names)
    (dest / "tests").mkdir(parents=True, exist_ok=True)
    shutil.copy2(ROOT / "tools" / "mutation_suite.py", dest / "tests" / "test_conformance_suite.py")
    toml = ["[tool.mutmut]"]
    for k, v in cfg.items():
        toml.append(f"{k} = {json.dumps(v)}")
    toml += ["", "[tool.pytest.ini_options]", 'addopts = "-p no:cacheprovider"', ""]
    (dest / "pyproject.toml").write_text("\n".join(toml), "utf-8")


def run_mutmut(extra: list[str]) -> int:
    env = {k: v for k, v in os.environ.items() if k not in ("MROWA_ROOT",)}
    env["PYTHONPATH"] = ""           # the staged src/ is what `mrowa` imports
    cmd = [sys.executable, "-m", "mutmut", "run", "--max-children", "1", *extra]
    return subprocess.call(cmd, cwd=STAGE, env=env)


def results() -> dict[str, str]:
    """mutant name -> status, from mutmut's .meta files."""
    from mutmut.stats import status_by_exit_code   # noqa: deferred: an optional dependency
    out = {}
    for meta in sorted((STAGE / "mutants").rglob("*.py.meta")):
        data = json.loads(meta.read_text("utf-8"))
        for name, code in data.get("exit_code_by_key", {}).items():
            out[name] = status_by_exit_code[code]
    return out


_EQUIV_ROW = re.compile(r"^\|\s*`(mrowa\.[^`]+__mutmut_\d+)`\s*\|\s*equivalent\b", re.M)


def equivalents(doc: Path = ROOT / "docs" / "conformance.md") -> set[str]:
    """The mutants docs/conformance.md argues equivalent (its survivor table)."""
    return set(_EQUIV_ROW.findall(doc.read_text("utf-8")))


def report(status: dict[str, str], equiv: set[str] | None = None) -> int:
    """Print the score and every survivor; 0 if the score is at least 90 %."""
    if not status:
        print("mutation: no results (run `make mutation` first)", file=sys.stderr)
        return 1
    equiv = equivalents() if equiv is None else equiv
    by_file: dict[str, list[str]] = {}
    for name in status:
        by_file.setdefault(name.split(".x")[0], []).append(name)
    survivors = sorted(n for n, s in status.items() if s in SURVIVING and n not in equiv)
    argued = sorted(n for n, s in status.items() if s in SURVIVING and n in equiv)
    stale = sorted(equiv - {n for n, s in status.items() if s in SURVIVING})
    counted = len(status) - len(argued)
    killed = counted - len(survivors)
    print("mutation score of the conformance suite (the leg cases, built-in node)")
    for mod, names in sorted(by_file.items()):
        k = sum(status[n] not in SURVIVING for n in names)
        print(f"  {mod:<40} {len(names):5d} mutants  {k:5d} killed")
    print(f"  mutants {len(status)}, argued equivalent {len(argued)}, "
          f"killed {killed} of {counted} non-equivalent")
    score = 100.0 * killed / counted if counted else 100.0
    print(f"score: {score:.1f} % of non-equivalent mutants killed (required: >= 90 %)")
    for n in survivors:
        print(f"survivor: {n} ({status[n]})")
    for n in stale:
        print(f"note: {n} is listed as equivalent in docs/conformance.md but did not survive")
    return 0 if score >= 90.0 else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.mutation")
    p.add_argument("--report", action="store_true", help="report the last run only")
    p.add_argument("mutants", nargs="*", help="re-run only these mutants (names from the report)")
    a = p.parse_args(argv)
    if not a.report:
        if importlib.util.find_spec("mutmut") is None:
            print("mutation: mutmut is not installed (pip install -e '.[mutation]')", file=sys.stderr)
            return 2
        stage()
        if not a.mutants and (STAGE / "mutants").exists():
            shutil.rmtree(STAGE / "mutants")      # a whole run starts from nothing cached
        code = run_mutmut(a.mutants)
        if code:
            print(f"mutation: mutmut exited with {code}", file=sys.stderr)
            return 1
    return report(results())


if __name__ == "__main__":
    sys.exit(main())
