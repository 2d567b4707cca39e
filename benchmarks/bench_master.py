"""The master's CPU per simulated second, and the IMU's share of it: the driver (the CS6
frames queued and judged) and the attitude filter (calibration, the plan's body
acceleration taken out, the update). The master is measured on its own, as its process
runs in the cluster: a run's ADVANCE messages to it are recorded, then replayed into a
fresh master (it is deterministic: the same inputs give the same work) with nothing
else in the process."""

from __future__ import annotations

import statistics
import time

from mrowa.cluster import inprocess
from mrowa.cluster.master_node import MasterNode, build, host_link
from mrowa.cluster.options import RunOptions
from mrowa.firmware.master import attitude, central, imu

DURATION_S = 10.0
REPEATS = 5

# what counts as "the IMU read and the filter"
IMU_PARTS = ((imu.ImuDriver, "queue"), (imu.ImuDriver, "judge"),
             (attitude.Attitude, "update"), (attitude.Attitude, "calibrate"),
             (attitude.Attitude, "finish_calibration"),
             (central.CentralUnit, "_planned_body_accel_g"))


def _record(opts: RunOptions) -> list[bytes]:
    """The messages the world sends the master in one run (the in-process twin)."""
    seen: list[bytes] = []
    on_advance = MasterNode.on_advance

    def tap(self, msg):
        seen.append(bytes(msg))
        return on_advance(self, msg)

    MasterNode.on_advance = tap
    try:
        inprocess.run(opts)
    finally:
        MasterNode.on_advance = on_advance
    return seen


class _Clock:
    """CPU time spent in wrapped functions, less what the wrapping itself costs."""

    def __init__(self):
        self.s = 0.0
        self.calls = 0
        self.depth = 0

    def wrap(self, fn):
        def timed(*a, **k):
            if self.depth:
                return fn(*a, **k)
            self.depth += 1
            self.calls += 1
            t0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                self.s += time.process_time() - t0
                self.depth -= 1
        return timed

    def overhead_s(self, n: int = 20000) -> float:
        """What one timed call of nothing costs, inside and around the clock."""
        probe = _Clock()
        nothing = probe.wrap(lambda: None)
        t0 = time.process_time()
        for _ in range(n):
            nothing()
        return (time.process_time() - t0) / n


def _replay(opts: RunOptions, messages: list[bytes], parts: _Clock | None) -> float:
    """CPU s of a fresh master (with its host link, as in the cluster) fed `messages`."""
    node = MasterNode(build(opts), *host_link(opts))
    node.on_welcome(1_000_000, 0)
    saved = [(cls, name, getattr(cls, name)) for cls, name in IMU_PARTS]
    try:
        if parts is not None:
            for cls, name, fn in saved:
                setattr(cls, name, parts.wrap(fn))
        t0 = time.process_time()
        for m in messages:
            node.on_advance(m)
        return time.process_time() - t0
    finally:
        for cls, name, fn in saved:
            setattr(cls, name, fn)


def run():
    opts = RunOptions(duration_s=DURATION_S)
    messages = _record(opts)
    total, share, plain = [], [], []
    for _ in range(REPEATS):            # interleaved: both see the same load
        parts = _Clock()
        t = _replay(opts, messages, parts)
        t -= parts.calls * parts.overhead_s()        # the clock's own cost is not the master's
        mine = max(0.0, parts.s - parts.calls * parts.overhead_s() / 2)
        total.append(t / DURATION_S)
        share.append(mine / (t - mine))
        plain.append(_replay(opts, messages, None) / DURATION_S)
    yield ("master CPU per simulated s (its process's work)", statistics.median(plain) * 1e3, "ms",
           f"median of {REPEATS}: default course, {DURATION_S:g} s, {len(messages)} messages replayed")
    yield ("the IMU read and the filter", statistics.median(share) * 100, "%",
           "added to the rest of the master; target <= 5 % (issue 14); per run: "
           + ", ".join(f"{100 * v:.1f}" for v in share))
