"""The master-side cases (docs/protocol.md P12): the real central-unit firmware
(firmware/master/central.py, built as the master process builds it) walking the default
scenario, six reference leg endpoints (firmware/protocol/slave.py) on the real SPI wire,
and the fault chain (bus/faults.py) switched on for chosen gait ticks.

The master is in-process: its error policy is judged on its decisions (halted, which
leg, the targets it sends), not on a user's node.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mrowa.bus.faults import FaultChain, FaultSpec
from mrowa.bus.ledger import Ledger
from mrowa.bus.spi import SpiWire
from mrowa.cluster.master_node import build as build_master
from mrowa.cluster.options import RunOptions
from mrowa.firmware.protocol.host_messages import MasterState
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.slave import LegEndpoint
from mrowa.scenario import default as default_scenario
from mrowa.tools.conformance.scoreboard import Scoreboard

QUANTUM_NS = 1_000_000
FRAME_GAP_NS = 2_000
WALKING_FROM_TICK = 50          # past the start-up handshake and the stand-up: feet moving


@dataclass
class Sent:
    tick: int
    t_ns: int
    leg: int
    command: C.Command


@dataclass
class MasterBench:
    seed: int
    faults_by_tick: dict[int, list[FaultSpec]] = field(default_factory=dict)
    dead_from_tick: dict[int, int] = field(default_factory=dict)     # leg -> tick

    def __post_init__(self):
        self.unit = build_master(RunOptions(seed=self.seed))
        self.codec = self.unit.links[1].codec
        geometry = default_scenario().geometry
        self.accepted: dict[int, list[C.Command]] = {leg: [] for leg in range(1, 7)}
        self.endpoints = {leg: LegEndpoint(leg, self.codec, geometry=geometry.leg(leg),
                                           on_command=self.accepted[leg].append)
                          for leg in range(1, 7)}
        self.wire = SpiWire(self.codec.frame_len, faults=FaultChain(), ledger=Ledger(),
                            codec=self.codec)
        for leg, ep in self.endpoints.items():
            self.wire.attach(leg - 1, ep)
        self.sent: list[Sent] = []
        self.verdicts: list[tuple[int, int, bool]] = []    # (tick, leg, endpoint accepted)
        self.tick = 0
        self.t_ns = 0
        self._miso: list[tuple[int, int, bytes]] = []     # (transfer time, cs, MISO)

    def run_ticks(self, n: int) -> None:
        end = self.tick + n
        while self.tick < end:
            self.step()

    def step(self) -> None:
        t_end = self.t_ns + QUANTUM_NS
        self.unit.on_frames(self._miso)         # what the last boundary clocked in
        self._miso = []
        transfers = self.unit.advance(self.t_ns, t_end)
        for ep in self.endpoints.values():
            ep.poll(t_end)
        self.t_ns = t_end
        if not transfers:
            return
        self.tick += 1
        for leg, tick in self.dead_from_tick.items():
            if self.tick == tick:
                self.wire.slaves.pop(leg - 1, None)      # the leg is gone: MISO idles high
        self.wire.faults = FaultChain(self.faults_by_tick.get(self.tick, []), self.seed)
        t_x = t_end
        for cs, mask, mosi in transfers:
            if cs < 6:               # (CS6 is the IMU's: no part on this bench, MISO idles)
                self.sent.append(Sent(self.tick, t_x, cs + 1,
                                      self.codec.decode_request(cs + 1, mosi).command))
            r = self.wire.transfer(cs, mosi, t_x, cs_mask=mask)
            for d in r.deliveries:
                if d.to_cs == cs and cs < 6:
                    self.verdicts.append((self.tick, cs + 1, d.result in ("OK", "OK_SOME_LOST",
                                                                          "ESTOP_LATCHED")))
            self._miso.append((r.t_ns, cs, r.miso))
            t_x = r.end_ns + FRAME_GAP_NS
        self.wire.faults = FaultChain()

    def targets(self, leg: int, from_tick: int = 0) -> list[tuple[int, C.FootTarget]]:
        return [(s.tick, s.command) for s in self.sent
                if s.leg == leg and s.tick >= from_tick and isinstance(s.command, C.FootTarget)]


def _truncate(direction: str, cs: int, keep: int) -> FaultSpec:
    return FaultSpec("truncate", (direction,), (cs,), {"p": 1.0, "keep_bytes": keep},
                     name=f"conformance.truncate.{direction}.cs{cs}")


def case_supersede(b_seed: int, sb: Scoreboard) -> int:
    """One rejected foot target; the next tick's target supersedes it."""
    tick = WALKING_FROM_TICK
    b = MasterBench(b_seed, faults_by_tick={tick: [_truncate("mosi", 0, 12)]})
    b.run_ticks(tick + 10)
    rejected = [v for t, leg, v in b.verdicts if t == tick and leg == 1]
    sb.equal("leg 1's verdict on the truncated frame", [False], rejected)
    sb.equal("master state (one bad tick < K)", False, b.unit.state == MasterState.HALTED)
    tg = dict(b.targets(1, tick))
    sb.true("the walk moves leg 1's target between the two ticks",
            tg.get(tick) != tg.get(tick + 1), f"{tg.get(tick)} vs {tg.get(tick + 1)}")
    after = [v for t, leg, v in b.verdicts if t == tick + 1 and leg == 1]
    sb.equal("leg 1's verdict on the next tick's target", [True], after)
    acc = [c for c in b.accepted[1] if isinstance(c, C.FootTarget)]
    sb.true("the rejected target was never applied", tg.get(tick) not in acc,
            f"{tg.get(tick)} among the accepted targets")
    last_sent = b.targets(1)[-1][1]
    sb.equal("leg 1 ends at the master's latest target", last_sent, acc[-1] if acc else None)
    return b.t_ns


def _version_bit(cs: int) -> FaultSpec:
    """The MSB of the response's version byte stuck at 1 (0x01 -> 0x81): every MISO frame
    of that chip-select fails the master's checks, and the request is untouched."""
    return FaultSpec("stuck_at", ("miso",), (cs,), {"bits": (0,), "value": 1},
                     name=f"conformance.stuck.miso.cs{cs}")


def _k_run(b_seed: int, bad_ticks: int) -> MasterBench:
    start = WALKING_FROM_TICK
    b = MasterBench(b_seed, faults_by_tick={start + i: [_version_bit(2)]
                                            for i in range(bad_ticks)})
    b.run_ticks(start + bad_ticks + 15)
    return b


def case_k_tick_stop(b_seed: int, sb: Scoreboard) -> int:
    """K bad ticks in a row on leg 3 ⇒ halted naming leg 3, targets frozen; K − 1 ⇒ walking."""
    k = build_master(RunOptions(seed=b_seed)).settings.k_ticks
    near = _k_run(b_seed, k - 1)
    sb.equal(f"{k - 1} bad ticks: master halted", False, near.unit.state == MasterState.HALTED)
    b = _k_run(b_seed, k)
    sb.equal(f"{k} bad ticks: master halted", True, b.unit.state == MasterState.HALTED)
    sb.equal(f"{k} bad ticks: failed leg", 3, b.unit.failed_leg)
    halt_tick = WALKING_FROM_TICK + k
    for leg in range(1, 7):
        frozen = {(c.x_mm, c.y_mm, c.z_mm) for t, c in b.targets(leg, halt_tick + 1)}
        sb.true(f"leg {leg}'s targets after the halt", len(frozen) == 1,
                f"expected one frozen target, got {len(frozen)} different")
    return near.t_ns + b.t_ns


def case_dead_leg(b_seed: int, sb: Scoreboard) -> int:
    """Leg 5 stops answering (MISO idles at 0xFF) ⇒ halted naming leg 5 after K ticks."""
    k = build_master(RunOptions(seed=b_seed)).settings.k_ticks
    dead = WALKING_FROM_TICK
    b = MasterBench(b_seed, dead_from_tick={5: dead})
    b.run_ticks(dead + k - 2)
    sb.equal(f"{k - 2} ticks after leg 5 died: halted", False, b.unit.state == MasterState.HALTED)
    b.run_ticks(4)
    sb.equal(f"{k + 2} ticks after leg 5 died: halted", True, b.unit.state == MasterState.HALTED)
    sb.equal("failed leg", 5, b.unit.failed_leg)
    return b.t_ns


@dataclass(frozen=True)
class MasterCase:
    name: str
    clause: str
    title: str
    run: object        # (seed, scoreboard) -> simulated ns


MASTER_CASES = [
    MasterCase("master_supersedes_rejected_target", "P12.1",
               "a rejected foot target is superseded by the next gait tick's", case_supersede),
    MasterCase("master_k_tick_stop", "P12.2",
               "K bad ticks in a row ⇒ halted, the leg named, targets frozen (K − 1: walking)",
               case_k_tick_stop),
    MasterCase("master_dead_leg", "P12.3",
               "a leg that stops answering (MISO 0xFF) ⇒ halted naming it", case_dead_leg),
]
