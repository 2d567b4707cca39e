"""A leg node on the test stand, in lockstep quanta, with a trace; and the step-response
metrics `mrowa leg bench` reports (docs/leg-node.md "Bench metrics"):
- rise time: 10 % -> 90 % of the move, on the measured position;
- overshoot: the largest excursion past the target, % of the move;
- settling time: from the move's start until the position stays within the settling
  band (2 % of the move or 1 encoder count, whichever is larger) of the target;
- steady-state error: |target - mean position| over the last 100 ms, deg;
- peak current: the largest |current| of the moved joint, A.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mrowa.firmware.kinematics import LegGeometry, ik
from mrowa.firmware.leg.config import LegFirmwareConfig
from mrowa.firmware.leg.encoder import COUNTS_PER_RAD

from .board import BoardConfig, LegNode
from .stand import StandParams, TestStand

QUANTUM_NS = 1_000_000


@dataclass
class Trace:
    t_ms: list = field(default_factory=list)
    seek: list = field(default_factory=list)          # per sample: 3 seek positions, counts
    position: list = field(default_factory=list)      # 3 measured positions, counts
    velocity: list = field(default_factory=list)      # 3 link velocities, rad/s (the stand's)
    drive: list = field(default_factory=list)         # 3 signed duties
    current: list = field(default_factory=list)       # 3 motor currents, A
    contact: list = field(default_factory=list)       # debounced foot switch


class StandRun:
    """A node and a stand, stepped together; `run(ms)` records every quantum."""

    def __init__(self, geom: LegGeometry, q0_rad=None, firmware: LegFirmwareConfig | None = None,
                 board: BoardConfig | None = None, stand: StandParams | None = None,
                 seed: int | str = 0, quantum_ns: int = QUANTUM_NS, torque_on: bool = True):
        from mrowa.firmware.leg.commands import SetTorque
        q0 = q0_rad if q0_rad is not None else ik(geom, geom.neutral_foot_mm)
        board = board or BoardConfig()
        self.stand = TestStand(geom, board.motor, stand, q0)
        self.state = self.stand.state()
        self.node = LegNode(geom, firmware, board, seed, initial=self.state)
        self.quantum_ns = quantum_ns
        self.t_ns = 0
        self.trace = Trace()
        if torque_on:
            self.node.command(SetTorque(True))

    def run(self, ms: float) -> Trace:
        n = round(ms * 1e6 / self.quantum_ns)
        fw, board, tr = self.node.firmware, self.node.board, self.trace
        for _ in range(n):
            self.t_ns += self.quantum_ns
            drive = self.node.advance(self.t_ns, self.state)
            self.state = self.stand.advance(self.t_ns, drive)
            tr.t_ms.append(self.t_ns / 1e6)
            tr.seek.append(tuple(fw.seek))
            tr.position.append(tuple(fw.position))
            tr.velocity.append(tuple(float(v) for v in self.state.qd_rad_s))
            tr.drive.append(tuple(fw.drive))
            tr.current.append(tuple(board.current_a))
            tr.contact.append(fw.debounce.state)
        return tr


def step_metrics(tr: Trace, joint: int, start_index: int, start_counts: float,
                 target_counts: float) -> dict:
    """The metrics of one joint's move (joint 0..2) recorded from start_index on."""
    pos = [p[joint] for p in tr.position[start_index:]]
    t = [x - tr.t_ms[start_index - 1] if start_index else x for x in tr.t_ms[start_index:]]
    cur = [abs(c[joint]) for c in tr.current[start_index:]]
    span = target_counts - start_counts
    sgn = 1.0 if span >= 0 else -1.0
    mag = abs(span)
    out = {"peak_current_a": max(cur) if cur else 0.0}
    tail = pos[-100:] if len(pos) >= 100 else pos
    mean_tail = sum(tail) / len(tail)
    out["steady_state_error_deg"] = math.degrees(abs(target_counts - mean_tail) / COUNTS_PER_RAD)
    if mag < 1.0:
        out.update(rise_time_ms=0.0, overshoot_pct=0.0, settling_time_ms=0.0)
        return out
    frac = [(p - start_counts) * sgn / mag for p in pos]
    t10 = next((t[i] for i, f in enumerate(frac) if f >= 0.1), None)
    t90 = next((t[i] for i, f in enumerate(frac) if f >= 0.9), None)
    out["rise_time_ms"] = (t90 - t10) if t10 is not None and t90 is not None else None
    out["overshoot_pct"] = max(0.0, (max(frac) - 1.0) * 100.0)
    band = max(0.02 * mag, 1.0)
    settle = None
    for i in range(len(pos) - 1, -1, -1):
        if abs(pos[i] - target_counts) > band:
            settle = t[i + 1] if i + 1 < len(t) else None
            break
    else:
        settle = t[0]
    out["settling_time_ms"] = settle
    out["settling_band_counts"] = band
    return out


def response_metrics(t_ms: list, y: list) -> dict:
    """Rise time (10-90 %), overshoot and 2 % settling time of a response y(t) that
    starts at y[0] and ends at its final value (the motor tests' speed or current)."""
    y0, yf = y[0], y[-1]
    span = yf - y0
    if span == 0:
        return {"rise_time_ms": 0.0, "overshoot_pct": 0.0, "settling_time_ms": 0.0}
    frac = [(v - y0) / span for v in y]
    t10 = next(t_ms[i] for i, f in enumerate(frac) if f >= 0.1)
    t90 = next(t_ms[i] for i, f in enumerate(frac) if f >= 0.9)
    settle = t_ms[0]
    for i in range(len(y) - 1, -1, -1):
        if abs(frac[i] - 1.0) > 0.02:
            settle = t_ms[i + 1] if i + 1 < len(t_ms) else t_ms[-1]
            break
    return {"rise_time_ms": t90 - t10, "overshoot_pct": max(0.0, (max(frac) - 1.0) * 100.0),
            "settling_time_ms": settle}
