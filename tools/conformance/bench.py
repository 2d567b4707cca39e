"""The harness's world: the driver that clocks frames to the leg under test at chosen
virtual times, and the monitor that records everything that comes back.

As the world does (docs/node-link.md): the frames transferred at the boundary t go to
the node in the next ADVANCE, taken at its tick at t; the MISO bytes of a transfer are
the node's data register from before that tick. In tight coupling every ADVANCE is one
quantum; in windowed coupling an ADVANCE_LEG_WINDOW runs up to a window of quanta (as
long as the case lets time run without a transfer), with the clamped joints as an
infinite load inertia, and each quantum's torque comes back in the window's DONE. The transfers go through the
real SPI wire (bus/spi.py), so chip-select faults (none, two) and short or long frames
are what the wire makes of them; a second leg on another chip-select is the reference
endpoint (firmware/protocol/slave.py), there to drive MISO against the node under test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mrowa.bus import nodelink
from mrowa.bus.faults import FaultChain
from mrowa.bus.ledger import Ledger
from mrowa.bus.spi import SpiWire
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec, FrameError
from mrowa.firmware.protocol.slave import LegEndpoint
from mrowa.tools.conformance.nodeproc import NodeGone, NodeUnderTest
from mrowa.tools.conformance.stand import ClampedLeg

FRAME_PERIOD_NS = 10_000_000        # twice the master's rate (P1.5: 20 ms): a leg takes either
CS_GAP_NS = 2_000                   # P1.5: the chip-select gap between two transfers
CLEAR_M = 0.05                      # windowed: the clamped foot's height off the bench when up


class _Verdict:
    """The node's verdict on a frame, known only at its next DONE; the wire books it
    then (the ledger's deferred-verdict interface, bus/spi.py)."""

    __slots__ = ("_book",)

    def __init__(self):
        self._book = None

    def bind(self, book) -> None:
        self._book = book

    def resolve(self, accepted: bool) -> None:
        if self._book is not None:
            self._book(accepted, "accepted" if accepted else "rejected by the leg")
            self._book = None


class NodeOnTheWire:
    """The wire's view of the node under test (bus/spi.py's Slave): what it clocks out
    is its data register from the last DONE; what it clocks in waits for the next
    ADVANCE."""

    def __init__(self):
        self.miso = b""                                   # nothing before the first DONE
        self.inbox: list[tuple[int, bytes]] = []
        self.pending: list[_Verdict] = []

    def miso_frame(self) -> bytes:
        return self.miso

    def receive(self, frame: bytes, t_ns: int) -> _Verdict:
        v = _Verdict()
        self.inbox.append((t_ns, bytes(frame)))
        self.pending.append(v)
        return v


@dataclass
class Transfer:
    """One transfer to the leg under test, as the monitor saw it."""

    index: int
    t_ns: int
    mosi: bytes                       # as the master clocked it
    cs_mask: int
    miso: bytes                       # as the master clocked it in
    status: C.Status | None           # MISO decoded (P4.8), None if it failed
    miso_error: str = ""
    verdict: bool | None = None       # the node's verdict on the frame (None: it never got it)
    delivered: bool = False


@dataclass
class Sample:
    """One DONE_LEG: the node's outputs over the quantum that ended at t_ns."""

    t_ns: int
    torque_nm: tuple[float, float, float]
    flags: int | None                 # the status flags (tight coupling's DONE_LEG only)
    miso: bytes


@dataclass
class Monitor:
    transfers: list[Transfer] = field(default_factory=list)
    samples: list[Sample] = field(default_factory=list)

    def last_torque(self) -> tuple[float, float, float]:
        return self.samples[-1].torque_nm if self.samples else (0.0, 0.0, 0.0)


class Bench:
    """Driver + monitor around one node process (or an in-process stand-in with the
    same advance(AdvanceLeg) -> DoneLeg)."""

    def __init__(self, node: NodeUnderTest, codec: Codec, leg: int, quantum_ns: int,
                 window_ns: int | None = None):
        self.node = node
        self.codec = codec
        self.leg = leg
        self.cs = leg - 1
        self.quantum_ns = quantum_ns
        self.window_ns = window_ns                 # None: tight coupling
        self.t_ns = 0                              # the boundary we are at
        self.stand = ClampedLeg()
        self.monitor = Monitor()
        self.seq = 0                               # the master's counter for this leg (P7.1)
        self.remote = NodeOnTheWire()
        self.wire = SpiWire(codec.frame_len, faults=FaultChain(), ledger=Ledger(), codec=codec,
                            judge=lambda leg_, miso: (True, ""))
        self.wire.attach(self.cs, self.remote)
        # the neighbour on another chip-select, driving MISO when both are selected
        self.other_leg = 2 if leg == 1 else 1
        self.neighbour = LegEndpoint(self.other_leg, codec)
        self.wire.attach(self.other_leg - 1, self.neighbour)
        self._at_boundary: list[Transfer] = []      # delivered at this boundary: verdicts due

    # ---- requests ----------------------------------------------------------------
    def next_seq(self) -> int:
        s = self.seq
        self.seq = (self.seq + 1) & 0xFF
        return s

    def request(self, cmd: C.Command, seq: int | None = None) -> bytes:
        return self.codec.encode_request(self.leg, self.next_seq() if seq is None else seq, cmd)

    def raw(self, code: int, payload: bytes = b"", **kw) -> bytes:
        """A request built field by field (malformed on purpose if asked); takes the
        next sequence number unless `seq` is given."""
        seq = kw.pop("seq", None)
        return self.codec.encode_raw_request(self.leg, self.next_seq() if seq is None else seq,
                                             code, payload, **kw)

    # ---- time ----------------------------------------------------------------------
    def transfer(self, mosi: bytes, cs_mask: int | None = None, cs: int | None = None) -> Transfer:
        """Clock one frame at the current boundary, then run one quantum (the node gets
        the frame and answers). `cs` is the chip-select addressed (default the leg's),
        `cs_mask` the ones driven low (default the addressed one)."""
        x = self.clock(mosi, cs_mask, cs)
        self.step()
        return x

    def clock(self, mosi: bytes, cs_mask: int | None = None, cs: int | None = None,
              after_last: bool = False) -> Transfer:
        """Clock one frame at the current boundary; the node gets it with the next step.
        `after_last`: clock it CS_GAP_NS after the transfer before it ends instead (a
        second frame in the same quantum, taken at the same tick)."""
        cs = self.cs if cs is None else cs
        mask = (1 << cs) if cs_mask is None else cs_mask
        t_ns = max(self.t_ns, self.wire.busy_until + CS_GAP_NS) if after_last else self.t_ns
        if t_ns >= self.t_ns + self.quantum_ns:
            raise ValueError("no room for another transfer in this quantum")
        if not mosi:
            # CS low with no clock edge: nothing crosses the wire (bus/spi.py clocks 1…
            # bytes); the leg sees an empty frame, the master reads nothing
            x = Transfer(len(self.monitor.transfers), self.t_ns, b"", mask, b"", None,
                         "no bytes clocked", delivered=bool(mask >> self.cs & 1))
            self.monitor.transfers.append(x)
            if x.delivered:
                self.remote.receive(b"", self.t_ns)
                self._at_boundary.append(x)
            return x
        r = self.wire.transfer(cs, mosi, t_ns, cs_mask=mask)
        try:
            st, err = self.codec.decode_response(self.leg, r.miso), ""
        except FrameError as e:
            st, err = None, str(e)
        x = Transfer(len(self.monitor.transfers), t_ns, bytes(mosi), mask, r.miso, st, err,
                     delivered=bool(r.cs_seen >> self.cs & 1))
        self.monitor.transfers.append(x)
        if x.delivered:
            self._at_boundary.append(x)
        return x

    def step(self, quanta: int = 1) -> Sample:
        """`quanta` quanta (more than one only in windowed coupling): ADVANCE the node
        with the frames clocked at the boundary."""
        t0 = self.t_ns
        t_end = t0 + quanta * self.quantum_ns
        q, qd, contact = self.stand.inputs()
        frames = self.remote.inbox
        deferred = self.remote.pending
        self.remote.inbox, self.remote.pending = [], []
        delivered, self._at_boundary = self._at_boundary, []
        if self.window_ns is None:
            if quanta != 1:
                raise ValueError("tight coupling: one quantum an ADVANCE")
            d = self.node.advance(nodelink.AdvanceLeg(t_end, q, qd, contact, frames))
            verdicts = d.verdicts
            if d.miso:
                self.remote.miso = d.miso
            samples = [Sample(t_end, tuple(d.torque_nm), d.flags, self.remote.miso)]
        else:
            d = self.node.advance_window(nodelink.AdvanceLegWindow(
                t_end, q, qd, contact, (math.inf,) * 3, (0.0,) * 3, (0.0,) * 3,
                0.0 if contact else CLEAR_M, (0.0,) * 3, 0.0, [(t0, t, f) for t, f in frames]))
            verdicts = d.verdicts
            if len(d.torque_nm) != quanta:
                raise NodeGone(f"DONE_LEG_WINDOW has {len(d.torque_nm)} torques for {quanta} quanta")
            registers = list(d.registers)
            samples = []
            for k, torque in enumerate(d.torque_nm):
                t_k = t0 + k * self.quantum_ns
                while registers and registers[0][0] <= t_k:
                    self.remote.miso = registers.pop(0)[1]
                samples.append(Sample(t_k + self.quantum_ns, tuple(float(x) for x in torque),
                                      None, self.remote.miso))
            if registers:
                raise NodeGone(f"DONE_LEG_WINDOW: a register loaded at {registers[0][0]} ns, "
                               f"outside the window [{t0}, {t_end}) ns")
        for dd, v in zip(deferred, verdicts):
            dd.resolve(v)
        for x, v in zip(delivered, verdicts):
            x.verdict = v
        self.neighbour.poll(t_end)
        self.t_ns = t_end
        self.monitor.samples.extend(samples)
        return samples[-1]

    def idle_ns(self, ns: int) -> None:
        """Let time run: quantum by quantum, or in windows of up to window_ns."""
        end = self.t_ns + ns
        while self.t_ns < end:
            if self.window_ns is None:
                self.step()
            else:
                left = -(-(end - self.t_ns) // self.quantum_ns)
                self.step(min(left, self.window_ns // self.quantum_ns))

    def frame(self, mosi: bytes, cs_mask: int | None = None, cs: int | None = None,
              period_ns: int = FRAME_PERIOD_NS) -> Transfer:
        """A transfer, then the rest of the frame period with no traffic (in windowed
        coupling the frame and the quiet that follows go in one window)."""
        x = self.clock(mosi, cs_mask, cs)
        self.idle_ns(period_ns)
        return x

    def send(self, cmd: C.Command, **kw) -> Transfer:
        return self.frame(self.request(cmd), **kw)

    def answer(self, x: Transfer) -> C.Status | None:
        """The response that answers transfer x: clocked during the next transfer to this
        leg (P1.3). Sends a NOP to fetch it if none followed yet."""
        if x.index + 1 >= len(self.monitor.transfers):
            self.send(C.Nop())
        return self.monitor.transfers[x.index + 1].status

    def sync(self) -> C.Status | None:
        """Between cases: RESET (in sequence, P5.9), HOLD, and a NOP that fetches the
        RESET's answer; the leg is then torque-off, counters zero, flags clear."""
        r = self.send(C.Reset())
        self.send(C.Hold())
        self.send(C.Nop())
        return self.monitor.transfers[r.index + 1].status
