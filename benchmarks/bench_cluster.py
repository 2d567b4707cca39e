"""The emulator cluster on the default scenario: real-time factor, sync efficiency,
where the CPU goes per process, start-up to the first SPI frame; beside it the two
floors that bound it on this machine: the lockstep exchange alone (no firmware, no
physics) and all the nodes' code run in one process (no exchange)."""

from __future__ import annotations

import json
import os
import statistics
import socket
import subprocess
import sys
import tempfile
import time

from mrowa.bus import nodelink
from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
from mrowa.cluster.world_node import PHASES

DURATION_S = "10"
REPEATS = 3
FLOOR_QUANTA = 5000


def _lockstep_floor(quanta: int = FLOOR_QUANTA) -> float:
    """Wall µs per quantum of the cluster's exchange with nothing else to do: a world
    loop and six leg processes trading real ADVANCE_LEG / DONE_LEG messages over
    SOCK_SEQPACKET pairs, as the cluster does every quantum, but with no firmware and no
    physics behind them. The least a 1 ms quantum costs here before any work."""
    pairs = [socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET) for _ in range(6)]
    children = []
    for i, (_, theirs) in enumerate(pairs):
        pid = os.fork()
        if pid == 0:                                  # a leg with no firmware
            try:
                for mine, _ in pairs:
                    mine.close()
                while True:
                    msg = theirs.recv(4096)
                    if nodelink.message_type(msg) == nodelink.SHUTDOWN:
                        break
                    nodelink.unpack_advance_leg_fast(msg)
                    theirs.send(nodelink.pack_done_leg_fast((0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0, (), b""))
            finally:
                os._exit(0)
        children.append(pid)
    q = (0.1, 0.2, 0.3)
    t0 = time.perf_counter()
    for k in range(1, quanta + 1):
        for mine, _ in pairs:
            mine.send(nodelink.pack_advance_leg_fast(k * 1_000_000, q, q, False, ()))
        for mine, _ in pairs:
            nodelink.unpack_done_leg_fast(mine.recv(4096))
    dt = time.perf_counter() - t0
    for mine, theirs in pairs:
        mine.send(nodelink.pack_shutdown())
        mine.close()
        theirs.close()
    for pid in children:
        os.waitpid(pid, 0)
    return dt / quanta * 1e6


def _in_process_rtf() -> float:
    """All eight nodes' code and the world in one process (cluster/inprocess.py, the
    same run bit for bit): simulated s per wall s with no exchange at all."""
    opts = RunOptions(duration_s=float(DURATION_S))
    t0 = time.perf_counter()
    inprocess.run(opts)
    return float(DURATION_S) / (time.perf_counter() - t0)


def _run(extra: list[str]) -> dict:
    out = subprocess.run([sys.executable, "-m", "mrowa", "run", "--json", "--no-progress",
                          "--duration", DURATION_S, *extra], capture_output=True, text=True)
    if not out.stdout.strip():
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout)


def run() -> list[tuple]:
    rows = []
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as d:
        two = os.path.join(d, "q2.toml")
        with open(two, "w") as f:
            f.write("[cluster]\nquantum_us = 2000\n")
        configs = [("quantum 1 ms (default)", []), ("quantum 2 ms", [two])]
        results = {name: [] for name, _ in configs}
        floors, twins = [], []
        for _ in range(REPEATS):              # interleaved, so all see the same load
            for name, extra in configs:
                results[name].append(_run(extra))
            floors.append(_lockstep_floor())
            twins.append(_in_process_rtf())
    floor = statistics.median(floors)
    rows.append(("lockstep floor: exchange alone, 1 ms quanta", floor, "µs/quantum",
                 f"world + 6 legs, no work; median of {REPEATS}"))
    rows.append(("  RTF ceiling it implies", 1000.0 / floor, "×", "before any firmware or physics"))
    rows.append(("in-process twin: all the code, no exchange", statistics.median(twins), "×",
                 "RTF on one core, incl. start-up"))
    for name, rs in results.items():
        med = lambda k: statistics.median(r[k] for r in rs)   # noqa: E731
        rows.append((f"{name}: loop RTF (start-up excluded)", med("loop_rtf"), "×",
                     f"median of {REPEATS}, {DURATION_S} s simulated"))
        rows.append((f"{name}: end-to-end RTF", med("rtf"), "×", "sim s ÷ wall s incl. start-up"))
        rows.append((f"{name}: sync efficiency", med("sync_efficiency"), "",
                     f"RTF ÷ ({cores} cores × sim s ÷ Σ CPU s)"))
        rows.append((f"{name}: start-up to first SPI frame", med("startup_s"), "s", "wall"))
        for phase in PHASES:
            rows.append((f"{name}: world's quantum: {phase}",
                         statistics.median(r["world_phase_us"][phase] for r in rs), "µs", "wall, mean"))
        per = {}
        for r in rs:
            for n in r["nodes"]:
                per.setdefault(n["name"], []).append(n["cpu_s"] / r["sim_s"])
        for node, v in per.items():
            rows.append((f"{name}: CPU of {node}", statistics.median(v) * 1000, "ms per sim s",
                         "incl. its start-up"))
        rows.append((f"{name}: digest equal across repeats",
                     str(len({r['digest'] for r in rs}) == 1), "", ""))
    return rows
