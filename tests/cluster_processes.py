"""The processes of a run as a test finds them from the launcher's pid: its children are
the world and the node spawner (and any outside leg); the spawner's children are the
master and the six legs it forked, each named by its comm (mrowa/cluster/spawner.py)."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path


def children_of(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def _read(pid: int, what: str) -> bytes | None:
    try:
        return Path(f"/proc/{pid}/{what}").read_bytes()
    except OSError:
        return None                       # a process that has just exited


def node_pids(launcher_pid: int) -> dict[str, int]:
    """{"world": pid, "spawner": pid, "master": pid, "leg 1": pid, ...}: those seen now."""
    found = {}
    for child in children_of(launcher_pid):
        cmd = (_read(child, "cmdline") or b"").split(b"\0")
        if b"mrowa.cluster.world_node" in cmd:
            found["world"] = child
        elif b"mrowa.cluster.spawner" in cmd:
            found["spawner"] = child
            for node in children_of(child):
                comm = (_read(node, "comm") or b"").strip().decode()
                if comm == "mrowa-master":
                    found["master"] = node
                elif comm.startswith("mrowa-leg"):
                    found[f"leg {comm[-1]}"] = node
    return found


def all_eight(launcher_pid: int) -> bool:
    """The world, the master and six legs are all there."""
    return len(set(node_pids(launcher_pid)) - {"spawner"}) == 8


def wait_for(what: str, condition, timeout_s: float = 120.0) -> None:
    """Poll `condition` (a process's state: there is no event to wait on) until it
    holds; the timeout is a safety net that fails with a message, not a bound."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"never saw {what}"
        time.sleep(0.02)
