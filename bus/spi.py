"""The SPI wire (DESIGN.md §4, docs/protocol.md P1): one master, chip-selects CS0..CS6
(CS c < 6 selects leg c + 1, CS6 the IMU), full duplex, MSB first, timing from the bit
rate in integer nanoseconds; the fault chain sits between each sender and its receiver.
The legs run in SPI mode 0 at the bus's bit rate; a chip-select may have its own mode
and rate (the IMU: mode 3, at most 1 MHz), as the master's QSPI runs its queue.

Physics of the chip-selects: a leg drives MISO only while it sees its CS low. No leg
selected ⇒ MISO reads the pull-up, 0xFF; two selected ⇒ MISO is the AND of both
drivers (a 0 wins), and both legs clock in MOSI. Misrouting and drops act on the CS a
leg sees, so they change who drives MISO too; truncation ends the transfer for both lines.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Callable, Protocol

from mrowa.bus.faults import CS_COUNT, IMU_CS, FaultChain
from mrowa.bus.ledger import FrameClass, Ledger
from mrowa.firmware.protocol.codec import Codec, FrameError, WrongLeg

DEFAULT_BIT_RATE = 1_000_000     # P1.2: 1 MHz (HCS12 SPI slave allows up to bus/4)
IDLE = 0xFF                      # P1.4: MISO pulled up


class Slave(Protocol):
    """What the wire needs from a slave (LegEndpoint fits). A slave whose MISO depends
    on the MOSI clocking in (the IMU's word-by-word pipeline) also has
    `respond(mosi, t_ns) -> bytes`, asked instead of miso_frame() with the MOSI as it
    arrives; it must not change the slave (receive() does). A slave in another process
    says `remote = True`: it is handed its frames when a transfer starts and answers
    with a deferred verdict (an object with `bind`); its miso_frame() is the data
    register it had loaded before the frames of the transfer's queue."""

    def miso_frame(self) -> bytes: ...
    def receive(self, frame: bytes, t_ns: int): ...   # -> object with .accepted, .result


def bit_time_ns(bits: int, bit_rate: int) -> int:
    """Start of bit `bits` after the first, in integer ns (exact, rounded up)."""
    return -(-bits * 1_000_000_000 // bit_rate)


@dataclass
class Delivered:
    """One request delivery inside a transfer."""

    to_cs: int | None          # who got it (None: nobody)
    data: bytes                # as it arrived
    frame_class: FrameClass
    result: str                # the receiver's result name, or "lost"


@dataclass
class TransferResult:
    t_ns: int
    end_ns: int
    cs: int                    # the chip-select the master addressed
    cs_mask: int               # the chip-selects the master drove low
    cs_seen: int               # the chip-selects the legs saw low (after CS faults)
    sent_mosi: bytes
    sent_miso: bytes           # what the answering leg drove ("" if none did)
    mosi: bytes                # as it arrived at the leg that received it
    miso: bytes                # as it arrived at the master
    deliveries: list[Delivered] = field(default_factory=list)
    miso_class: FrameClass | None = None
    miso_accepted: bool = False
    pending: int = 0           # verdicts still to come from receivers in other processes
    bit_rate: int = DEFAULT_BIT_RATE   # the clock this transfer ran at
    mode: int = 0              # SPI mode (0: clock idles low; 3: idles high)
    # between start() and complete(): the requests through their faults, the slaves
    # driving MISO with their faults drawn, the bytes clocked, who answered
    _requests: list = field(default_factory=list, repr=False)
    _drivers: dict = field(default_factory=dict, repr=False)
    _clocked: int = 0
    _answerer: int | None = None
    _handed: set = field(default_factory=set, repr=False)   # the requests given to a slave

    @property
    def clocked_bytes(self) -> int:
        return len(self.miso)


class SpiWire:
    def __init__(self, frame_len: int, *, bit_rate: int = DEFAULT_BIT_RATE,
                 faults: FaultChain | None = None, ledger: Ledger | None = None,
                 codec: Codec | None = None,
                 judge: Callable[[int, bytes], tuple[bool, str]] | None = None,
                 tracers: tuple = (), cs_modes: dict[int, tuple[int, int]] | None = None):
        if bit_rate <= 0:
            raise ValueError(f"bit rate must be > 0, got {bit_rate}")
        self.frame_len = frame_len
        self.bit_rate = bit_rate
        # chip-select -> (SPI mode, highest bit rate) where it differs from the legs'
        self.cs_modes = dict(cs_modes or {})
        self.faults = faults or FaultChain()
        self.ledger = ledger if ledger is not None else Ledger()
        self.codec = codec or Codec()
        self.judge = judge or self._judge_miso
        self.tracers = list(tracers)
        self.slaves: dict[int, Slave] = {}
        self.busy_until = 0
        self._digest = hashlib.sha256()
        self._unwritten: list[TransferResult] = []   # in order, waiting for verdicts
        # a transfer goes to the traces as soon as its verdicts are in, unless the caller
        # writes them at a point of its own choosing (write_resolved): the world does,
        # beside the legs' ticks, rather than when the master's verdicts arrive
        self.write_at_once = True

    def attach(self, cs: int, slave: Slave) -> None:
        if not 0 <= cs < CS_COUNT:
            raise ValueError(f"chip-select must be 0..{CS_COUNT - 1}, got {cs}")
        self.slaves[cs] = slave

    def _judge_miso(self, leg: int, miso: bytes) -> tuple[bool, str]:
        """The master's acceptance rule P4.8 (integrity only). The IMU's words carry no
        check of their own: only the master's driver, which knows what it asked, can
        judge them (docs/imu.md)."""
        if leg - 1 == IMU_CS:
            return True, ""
        try:
            self.codec.decode_response(leg, miso)
        except FrameError as e:
            return False, "WRONG_LEG" if isinstance(e, WrongLeg) else e.result.name
        return True, ""

    @property
    def frame_ns(self) -> int:
        """Duration of one nominal frame (for the master's schedule)."""
        return self.duration_ns(self.frame_len)

    def duration_ns(self, nbytes: int, cs: int | None = None) -> int:
        return bit_time_ns(nbytes * 8, self.rate_of(cs))

    def rate_of(self, cs: int | None) -> int:
        """The bit rate the master clocks chip-select `cs` at."""
        if cs in self.cs_modes:
            return min(self.bit_rate, self.cs_modes[cs][1])
        return self.bit_rate

    def transfer(self, cs: int, mosi: bytes, t_ns: int, *, cs_mask: int | None = None) -> TransferResult:
        """One transfer addressed to chip-select `cs` at t_ns (integer ns). `cs_mask`
        (default 1 << cs) is what the master actually drives low: 0 or two bits model
        chip-select faults."""
        return self.complete(self.start(cs, mosi, t_ns, cs_mask=cs_mask))

    # A transfer in steps: start() is the wire up to its last clock (who is selected,
    # MOSI through its faults, the MISO faults drawn, the length clocked and the end) and
    # hands the request to the slaves in other processes, which take it ahead; complete()
    # drives MISO, hands the request to the slaves here, then the ledger, the digest and
    # the traces, each its own step. The windowed world starts a window's transfers
    # before the legs run and completes them once their data registers are known
    # (docs/node-link.md); transfer() does both at once.

    def start(self, cs: int, mosi: bytes, t_ns: int, *, cs_mask: int | None = None) -> TransferResult:
        res = self._clock(cs, mosi, t_ns, cs_mask)
        self._deliver(res, remote=True)
        res.pending += 1                       # the transfer itself, until complete()
        self._unwritten.append(res)            # the traces keep the order of the starts
        return res

    def complete(self, res: TransferResult) -> TransferResult:
        """Started transfers are completed in the order they were started."""
        self._drive(res)
        self._deliver(res, remote=False)
        self._book_miso(res)
        self._digest.update(res.t_ns.to_bytes(8, "big") + bytes((res.cs_mask, res.cs_seen, len(res.mosi)))
                            + res.mosi + res.miso)
        res.pending -= 1
        self._write_resolved()
        return res

    def _clock(self, cs: int, mosi: bytes, t_ns: int, cs_mask: int | None) -> TransferResult:
        """The wire's behaviour: chip-selects, faults, length and timing."""
        if not 0 <= cs < CS_COUNT:
            raise ValueError(f"chip-select must be 0..{CS_COUNT - 1}, got {cs}")
        if not 0 < len(mosi) <= 4096:
            raise ValueError(f"MOSI frame of {len(mosi)} bytes (1..4096)")
        if t_ns < self.busy_until:
            raise ValueError(f"transfer at {t_ns} ns overlaps the one ending at {self.busy_until} ns")
        mask = (1 << cs) if cs_mask is None else cs_mask
        if not 0 <= mask < (1 << CS_COUNT):
            raise ValueError(f"cs_mask {mask:#x} outside CS0..CS{CS_COUNT - 1}")
        selected = [c for c in range(CS_COUNT) if mask >> c & 1]
        # the master may clock any byte count (a conformance test of P4.2 does); a leg's
        # shift register runs dry after its frame and reads idle
        n = len(mosi)
        # MOSI deliveries through each selected chip-select's fault chain
        requests = [(c, self.faults.apply("mosi", c, mosi)) for c in selected]
        seen = sorted({d.cs for _, d in requests if d.cs is not None})
        # the slaves that see their CS drive MISO from the first clock (P1.3); what they
        # drive goes through their MISO faults, whose choices depend on the length alone
        drivers = {c: (self.slaves[c], self.faults.draw("miso", c, n)) for c in seen if c in self.slaves}
        # truncation: the CS rises early for everyone, both lines
        clocked = min([n] + [len(d.data) for _, d in requests] + [f.n for _, f in drivers.values()])
        rate = self.rate_of(cs)
        end = t_ns + bit_time_ns(clocked * 8, rate)
        self.busy_until = end
        res = TransferResult(t_ns=t_ns, end_ns=end, cs=cs, cs_mask=mask,
                             cs_seen=sum(1 << c for c in seen), sent_mosi=bytes(mosi),
                             sent_miso=b"", mosi=b"", miso=b"", bit_rate=rate,
                             mode=self.cs_modes.get(cs, (0, 0))[0])
        res._requests = requests
        res._drivers = drivers
        res._clocked = clocked
        if not requests:                       # no chip-select low: the request is lost
            t = self.ledger.offer(cs + 1, "mosi")
            fc = self.ledger.record(t, clean=False, accepted=False, reason="lost")
            res.deliveries.append(Delivered(None, b"", fc, "lost"))
        for c, d in requests:
            data = d.data[:clocked]
            if d.cs is not None and (not res.mosi or d.cs == cs):
                res.mosi = data                # the bytes on that leg's pins
            res.deliveries.append(Delivered(d.cs, data, None, "pending"))
        return res

    def _drive(self, res: TransferResult) -> None:
        """MISO as the master clocks it in: each driver's bytes through its faults, the
        line the AND of the drivers, pulled up where none drives."""
        n = len(res.sent_mosi)
        arriving = {}
        for _, d in res._requests:
            if d.cs is not None:
                arriving.setdefault(d.cs, d.data)
        driven = {}
        for c, (slave, _faults) in res._drivers.items():
            if hasattr(slave, "respond"):      # it shifts out as the MOSI it sees shifts in
                driven[c] = slave.respond(arriving[c], res.t_ns)[:n].ljust(n, bytes((IDLE,)))
            else:
                driven[c] = slave.miso_frame()[:n].ljust(n, bytes((IDLE,)))
        clocked = res._clocked
        line = bytearray([IDLE]) * clocked
        for c, f in driven.items():
            d = res._drivers[c][1].apply(f)
            if d.cs is None:
                continue                       # dropped: the master never hears it
            for i in range(clocked):
                line[i] &= d.data[i] if i < len(d.data) else IDLE
        res.miso = bytes(line)
        answerer = res.cs if res.cs in driven else (min(driven) if driven else None)
        res._answerer = answerer
        res.sent_miso = driven.get(answerer, b"")

    def _deliver(self, res: TransferResult, remote: bool) -> None:
        """Hand each request to the slave that received it (those in other processes, or
        those here); the ledger books each delivery, at once or when its verdict comes."""
        leg = res.cs + 1
        for k, ((c, d), dl) in enumerate(zip(res._requests, res.deliveries)):
            if k in res._handed:
                continue                       # given out at the start (booked when its
                                               # verdict comes, or lost if the leg died)
            slave = self.slaves.get(d.cs) if d.cs is not None else None
            if slave is not None and bool(getattr(slave, "remote", False)) != remote:
                continue
            if slave is None and remote:
                continue                       # booked as lost with the slaves here
            res._handed.add(k)
            t = self.ledger.offer(leg, "mosi")
            if slave is None:
                dl.data, dl.frame_class, dl.result = b"", self.ledger.record(
                    t, clean=False, accepted=False, reason="lost"), "lost"
                continue
            v = slave.receive(dl.data, res.end_ns)
            clean = d.cs == res.cs and dl.data == res.sent_mosi
            if hasattr(v, "bind"):
                # the receiver is another process: its verdict comes with its next answer
                v.bind(self._booker(t, clean, dl, res))
                res.pending += 1
            else:
                dl.result = getattr(v.result, "name", str(v.result))
                dl.frame_class = self.ledger.record(t, clean=clean, accepted=bool(v.accepted),
                                                    reason=dl.result)

    def _book_miso(self, res: TransferResult) -> None:
        """The response as the master clocked it in, judged and booked."""
        leg = res.cs + 1
        t = self.ledger.offer(leg, "miso")
        verdict = self.judge(leg, res.miso)
        clean = res._answerer == res.cs and res.miso == res.sent_miso
        if hasattr(verdict, "bind"):
            verdict.bind(self._booker(t, clean, None, res))
            res.pending += 1
        else:
            accepted, why = verdict
            res.miso_class = self.ledger.record(t, clean=clean, accepted=accepted, reason=why)
            res.miso_accepted = accepted

    def _booker(self, ticket, clean: bool, delivered: "Delivered | None", res: "TransferResult"):
        """The ledger entry of a deferred verdict, booked when it arrives; a transfer
        goes to the traces once all its verdicts are in (and all before it)."""
        def book(accepted: bool, reason: str) -> None:
            fc = self.ledger.record(ticket, clean=clean, accepted=bool(accepted),
                                    reason=reason or ("accepted" if accepted else "rejected"))
            if delivered is None:
                res.miso_class, res.miso_accepted = fc, bool(accepted)
            else:
                delivered.frame_class = fc
                delivered.result = reason or ("accepted" if accepted else "rejected")
            res.pending -= 1
            self._write_resolved()
        return book

    def _write_resolved(self) -> None:
        if self.write_at_once:
            self.write_resolved()

    def write_resolved(self) -> None:
        """The transfers whose verdicts are all in (and all before them), to the traces."""
        q = self._unwritten
        while q and q[0].pending == 0:
            r = q.pop(0)
            for tr in self.tracers:
                tr.write(r, self)

    def finish(self) -> str:
        """End of a run: close the tracers, check the ledger invariant (LedgerError if
        the books do not add up) and return the digest."""
        self.write_resolved()
        for tr in self.tracers:
            tr.close()
        self.tracers = []
        self.ledger.check()
        return self.digest()

    def digest(self) -> str:
        """SHA-256 over every transfer so far (time, chip-selects, bytes as arrived)."""
        return self._digest.hexdigest()
