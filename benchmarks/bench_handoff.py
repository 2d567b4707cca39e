"""A hand-off between two processes (µs): a message and its answer over a SEQPACKET pair.

What the eight processes pay each time one wakes another (docs/notes.md, "A pipelined
window, emulated"): a forked Python process echoes a 1-byte message over a UNIX
SOCK_SEQPACKET socket pair, as the node link does; the round trip is two hand-offs.
Median and 99th percentile of 20 000 round trips, with both processes free to run on any
core, and with both pinned to one (where the OS allows it)."""

from __future__ import annotations

import os
import socket
import time

ROUND_TRIPS = 20_000
WARM_UP = 2_000


def _round_trips(pin: bool) -> list[int]:
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    pid = os.fork()
    if pid == 0:                              # the echo: nothing but recv and send
        try:
            a.close()
            if pin:
                os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
            while True:
                m = b.recv(16)
                if not m or m == b"q":
                    break
                b.send(m)
        finally:
            os._exit(0)
    b.close()
    mask = os.sched_getaffinity(0)
    try:
        if pin:
            os.sched_setaffinity(0, {min(mask)})
        for _ in range(WARM_UP):
            a.send(b"x")
            a.recv(16)
        out = []
        for _ in range(ROUND_TRIPS):
            t = time.perf_counter_ns()
            a.send(b"x")
            a.recv(16)
            out.append(time.perf_counter_ns() - t)
    finally:
        os.sched_setaffinity(0, mask)
        a.send(b"q")
        os.waitpid(pid, 0)
        a.close()
    return sorted(out)


def run():
    rows = []
    pins = [False, True] if hasattr(os, "sched_setaffinity") else [False]
    for pin in pins:
        rt = _round_trips(pin)
        where = "one core" if pin else "any core"
        rows.append((f"round trip, {where}: median", rt[len(rt) // 2] / 1e3, "µs",
                     f"{ROUND_TRIPS} round trips, two hand-offs each"))
        rows.append((f"round trip, {where}: 99th percentile", rt[len(rt) * 99 // 100] / 1e3, "µs", ""))
    return rows
