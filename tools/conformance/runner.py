"""Runs the cases: the leg cases against one node process at a time (a new process only
where a case needs power-on state, or after the node died), then the master cases."""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from mrowa.cluster.options import RunOptions
from mrowa.firmware.protocol.codec import Codec
from mrowa.tools.conformance import leg_cases, master_cases, spec_cases
from mrowa.tools.conformance.bench import Bench
from mrowa.tools.conformance.nodeproc import DEFAULT_COMMAND, NodeGone, NodeUnderTest
from mrowa.tools.conformance.scoreboard import Scoreboard

QUANTUM_NS = 1_000_000
WINDOW_NS = 10_000_000          # windowed coupling: the longest window the cluster allows (half a gait tick)
COUPLINGS = ("windowed", "tight")


def leg_case_list() -> list:
    """Every leg case, in running order: leg_cases.py's, then spec_cases.py's."""
    return leg_cases.CASES + spec_cases.LEG_CASES


def master_case_list() -> list:
    return master_cases.MASTER_CASES + spec_cases.MASTER_CASES


@dataclass
class CaseResult:
    name: str
    clause: str
    title: str
    passed: bool
    sim_ns: int
    wall_s: float
    messages: list[str] = field(default_factory=list)
    checks: int = 0
    side: str = "leg"

    @property
    def verdict(self) -> str:
        return "pass" if self.passed else "FAIL"


@dataclass
class SuiteResult:
    seed: int
    node: str
    leg: int
    cases: list[CaseResult]
    wall_s: float
    processes: int
    coupling: str = "windowed"

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.cases)


def run_leg(command: str = DEFAULT_COMMAND, *, leg: int = 1, seed: int = 1,
            names: list[str] | None = None, node_factory=None,
            coupling: str = "windowed") -> tuple[list[CaseResult], int]:
    """The leg cases (all, or those named) against COMMAND, over the node link in either
    coupling (docs/node-link.md). `node_factory(leg, config)` replaces process start-up
    (the harness's own tests use an in-process node)."""
    window = WINDOW_NS if coupling == "windowed" else None
    cases = [c for c in leg_case_list() if names is None or c.name in names]
    results: list[CaseResult] = []
    started = 0
    with tempfile.TemporaryDirectory(prefix="mrowa-conformance-") as tmp:
        work = Path(tmp)
        configs: dict[str | None, tuple[Path, Codec]] = {}

        def config_for(crc: str | None) -> tuple[Path, Codec]:
            """run.json naming the CRC (None: the default, P3.2), and its codec (P3.1)."""
            if crc not in configs:
                path = work / ("run.json" if crc is None else f"run-{len(configs)}.json")
                RunOptions(seed=seed, crc=crc).write(path)
                configs[crc] = (path, Codec(crc))
            return configs[crc]

        config_for(None)
        bench: Bench | None = None
        bench_crc: str | None = None
        broken = ""                       # the node cannot be started: every case fails
        for c in cases:
            sb = Scoreboard()
            wall0 = time.monotonic()
            t0 = 0
            if broken:
                sb.fail(f"node could not be started: {broken}")
            else:
                try:
                    # a case that names another CRC gets a node started with it, and the
                    # next case one with the default again
                    if bench is None or c.fresh or c.crc != bench_crc:
                        if bench is not None:
                            bench.node.close()
                        config, codec = config_for(c.crc)
                        node = (node_factory(leg, config) if node_factory else
                                NodeUnderTest(command, leg, config, QUANTUM_NS, codec.frame_len, work))
                        started += 1
                        bench = Bench(node, codec, leg, QUANTUM_NS, window)
                        bench_crc = c.crc
                        if not c.fresh:
                            bench.step()          # the node loads its first response
                    t0 = bench.t_ns
                    c.run(bench, sb, seed)
                except NodeGone as e:
                    sb.fail(f"node: {e}")
                    if bench is None:
                        broken = str(e)
                    else:
                        bench.node.close()
                    bench = None
            sim = (bench.t_ns - t0) if bench is not None else 0
            results.append(CaseResult(c.name, c.clause, c.title, sb.passed, sim,
                                      time.monotonic() - wall0, sb.mismatches, sb.checks))
        if bench is not None:
            bench.node.close()
    return results, started


def run_master(seed: int = 1, names: list[str] | None = None) -> list[CaseResult]:
    out = []
    for c in master_case_list():
        if names is not None and c.name not in names:
            continue
        sb = Scoreboard()
        wall0 = time.monotonic()
        sim = c.run(seed, sb)
        out.append(CaseResult(c.name, c.clause, c.title, sb.passed, sim,
                              time.monotonic() - wall0, sb.mismatches, sb.checks, side="master"))
    return out


def run_all(command: str | None = None, *, leg: int = 1, seed: int = 1,
            master: bool = True, names: list[str] | None = None, node_factory=None,
            coupling: str = "windowed") -> SuiteResult:
    wall0 = time.monotonic()
    cmd = command or DEFAULT_COMMAND
    legs, started = run_leg(cmd, leg=leg, seed=seed, names=names, node_factory=node_factory,
                            coupling=coupling)
    ms = run_master(seed, names) if master else []
    return SuiteResult(seed, cmd, leg, legs + ms, time.monotonic() - wall0, started, coupling)


def all_case_ids() -> list[tuple[str, str]]:
    return ([(c.name, c.clause) for c in leg_case_list()]
            + [(c.name, c.clause) for c in master_case_list()])
