"""The world's loop: the virtual clock, the SPI wire, the UART, the physics and the books,
advancing the master and the six legs over the node link (docs/node-link.md) one exchange
window at a time. In tight coupling the window is the 1 ms quantum and the legs trade
torques every quantum; in windowed coupling each leg integrates its own joints over the
window against the load the world reports, and returns the torques it applied.

One window [t0, t1), phase by phase (WorldLoop.window_step; docs/node-link.md):

1. bus (start): the transfers the master queued for the boundaries in [t0, t1) are
   clocked to their last bit; their MOSI frames go to the legs, stamped with the tick at
   which the leg takes them (the boundary of their queue).
2. exchange: ADVANCE to every leg and, a window ahead of the legs, to the master for
   its due quantum, with the UART wire every quantum; the DONEs back.
3. verdicts: the legs' verdicts on their frames booked, a dead leg reported.
4. physics, quantum by quantum: MuJoCo steps with the legs' torques, and (sampling) the
   ground truth is taken at the gait ticks.
5. pacing: progress, --realtime, and a launcher that has gone away.

The bus's side of a window's physics trails it (_complete_bus): once the next window's
ADVANCEs are out, so that it runs beside the legs' ticks, each transfer is completed
(MISO from the legs' data registers as they were when its queue was taken, the IMU's
answer, ledger, digest) at the point where the physics reached its time on the timestep
grid, and the IMU's truth is flushed after each quantum, each reading the truth only as
far as the physics had written it then; then the transfers whose verdicts are all in go
to the traces. Nothing it computes feeds the physics or the legs; the master's next
ADVANCE, which carries its MISO frames, waits for it.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from mrowa.bus import nodelink
from mrowa.bus.ledger import Ledger
from mrowa.bus.spi import SpiWire
from mrowa.cluster import liveness, outcome, runsetup
from mrowa.cluster.liveness import NodeFailed
from mrowa.cluster.options import RunOptions
from mrowa.firmware.protocol.host_messages import MasterState
from mrowa.host.world_side import WorldHost

FRAME_GAP_NS = 2_000            # CS high between two frames of the QSPI queue ...
IMU_GAP_NS = 10_000             # ... and after an IMU frame: the part's stall (docs/imu.md)
HOLD_AFTER_HALT_NS = 500_000_000
SETTLE_AFTER_DONE_NS = 1_000_000_000
PROGRESS_EVERY_NS = 100_000_000
FALL_TILT_DEG = 45.0
IMU_CS = runsetup.IMU_CS
# where the world's wall time goes, per quantum (docs/cluster.md "Performance"); read
# from the wall clock, so it is reported beside the run and never feeds into it
PHASES = ("advance", "master", "host", "legs", "physics", "bus", "books")


class Deferred:
    """A receiver's verdict that arrives with its next DONE (the receiver is another
    process). The wire binds the ledger entry to it; `resolve` books it."""

    __slots__ = ("_book", "accepted", "result")

    def __init__(self):
        self._book = None
        self.accepted = None
        self.result = "pending"

    def bind(self, book) -> None:
        self._book = book

    def resolve(self, accepted: bool, reason: str) -> None:
        self.accepted, self.result = accepted, reason
        if self._book is not None:
            self._book(accepted, reason)
            self._book = None


class RemoteLeg:
    """The wire's view of a leg that lives in another process: it takes its frames at
    the tick of their queue's boundary and answers with the data register it had loaded
    before that tick (P1.3)."""

    remote = True

    def __init__(self, leg: int, sock, pid: int):
        self.leg = leg
        self.sock = sock
        self.pid = pid
        self.alive = True
        self.died_ns: int | None = None
        self.link_error = ""             # why the world closed the link, if it did
        self.miso = b""                  # what it drives in the transfers being completed
        self.register = b""              # its data register before the ticks in `loaded` ...
        self.loaded: list[tuple[int, bytes]] = []   # ... and as it loaded it since (tick, bytes)
        self.take_ns = 0                 # the tick at which the frames now sent are taken
        self.inbox: list[tuple[int, int, bytes]] = []   # (take ns, t ns, MOSI)
        self.waiting: list[Deferred] = []     # verdicts due in the next DONE ...
        self.verdicts = ()                    # ... as it gave them
        self.pending: list[Deferred] = []     # verdicts for the frames in inbox
        self.torque = np.zeros((1, 3))   # one row per quantum of the window
        self.q_ref = np.zeros(3)

    def register_before(self, t_ns: int) -> bytes:
        """The data register as it was just before the tick at t_ns."""
        out = self.register
        for t, frame in self.loaded:
            if t >= t_ns:
                break
            out = frame
        return out

    def forget_before(self, t_ns: int) -> None:
        """No transfer taken before the tick at t_ns is left to complete."""
        k = 0
        for t, frame in self.loaded:
            if t >= t_ns:
                break
            self.register = frame
            k += 1
        del self.loaded[:k]

    # the wire's Slave interface
    def miso_frame(self) -> bytes:
        return self.miso

    def receive(self, frame: bytes, t_ns: int) -> Deferred:
        d = Deferred()
        self.inbox.append((self.take_ns, t_ns, bytes(frame)))
        self.pending.append(d)
        return d


@dataclass
class Stats:
    """What the summary needs, gathered as the run goes."""

    t0_body: np.ndarray | None = None
    yaw_unwrapped: float = 0.0
    last_yaw: float | None = None
    min_margin_mm: float = math.inf
    margin_ticks: int = 0                # gait ticks sampled ...
    margin_ticks_below_zero: int = 0     # ... and those with the margin below zero
    margin_dips: int = 0                 # runs of consecutive ticks below zero
    margin_below: bool = False           # the last tick's margin was below zero
    falls: int = 0
    fallen: bool = False
    fall_ns: int | None = None           # the first fall, and how (mrowa/cluster/outcome.py)
    fall_why: str = ""
    max_foot_error_mm: float = 0.0
    sum_sq_foot_error: float = 0.0
    n_foot_error: int = 0
    samples: list = field(default_factory=list)
    truth_rpy: dict = field(default_factory=dict)     # sample time -> (roll, pitch, yaw unwrapped)
    attitude_err: list = field(default_factory=list)  # (t, roll, pitch, yaw error) rad
    attitude_est: list = field(default_factory=list)  # (t, roll, pitch, yaw) the master's
    tilt_max_deg: float = 0.0
    tilt_ramp_max_deg: float | None = None

    def book_margin(self, margin_mm: float) -> None:
        """One gait tick's static stability margin: the least, the ticks below zero, and
        the dips (a dip is a run of consecutive ticks below zero, however long)."""
        self.min_margin_mm = min(self.min_margin_mm, margin_mm)
        self.margin_ticks += 1
        below = margin_mm < 0.0
        self.margin_ticks_below_zero += below
        self.margin_dips += below and not self.margin_below
        self.margin_below = below


class LoadRule:
    """The windowed coupling's rule (docs/node-link.md): from the world's load on each
    joint during a window, the load the legs integrate against in the next. "hold": the
    last timestep's, constant; "mean": the window's mean, constant; "extrapolate": the
    last timestep's, changing at the rate between the last two windows' ends."""

    def __init__(self, rule: str, world):
        self.rule = rule
        self.inertia, self.torque = world.joint_load()   # at rest, before the first window
        self.rate = np.zeros((6, 3))
        self._end = self.torque
        self._sum = np.zeros((6, 3))
        self._n = 0
        self._last: np.ndarray | None = None

    @property
    def every_quantum(self) -> bool:
        return self.rule == "mean"

    def sample(self, world) -> None:
        """After a quantum of the window (every quantum for "mean")."""
        inertia, torque = world.joint_load()
        self._sum += torque
        self._n += 1
        self.inertia = inertia
        self._end = torque

    def close_window(self, window_s: float) -> None:
        end = self._end
        if self.rule == "mean" and self._n:
            self.torque = self._sum / self._n
        else:
            self.torque = end
        if self.rule == "extrapolate" and self._last is not None:
            self.rate = (end - self._last) / window_s
        self._last = end
        self._sum[:] = 0.0
        self._n = 0


class WorldLoop:
    """One run. `master_link` and the legs' links need only send(bytes) and recv(n) ->
    bytes (b"" when closed): sockets, or in-process links (cluster/inprocess).
    `truth(gt)`, if given, sees the latest ground-truth sample at each progress point
    (for the dashboard, host/truth.py); it only reads what the run samples anyway."""

    def __init__(self, opts: RunOptions, master_link, leg_links: dict, progress,
                 watch_parent: bool = False, host: WorldHost | None = None, truth=None):
        self.opts = opts
        self.setup = setup = runsetup.build(opts)
        sc = setup.scenario
        self.quantum = q = sc.cluster.quantum_ns
        self.window = setup.window_ns
        self.windowed = setup.coupling == "windowed"
        self.gait_tick_ns = sc.master.gait_tick_ns
        self.master = master_link
        self.legs = {i: RemoteLeg(i, *leg_links[i]) for i in sorted(leg_links)}
        self.progress = progress
        self.progress_line = getattr(progress, "line", lambda text: None)
        self.truth = truth
        self.watch_parent = watch_parent

        self.world = setup.world()
        self.timestep = self.world.timestep_ns
        self.ledger = Ledger()
        # --out's traces, each under a temporary name until the run closes it whole; a
        # trace that fails to write (a full disk) stops the run at the window's end
        self.traces = setup.tracers()
        self.output_error: str | None = None
        self.wire = SpiWire(setup.frame_len, bit_rate=setup.bit_rate, faults=setup.faults,
                            ledger=self.ledger, codec=setup.codec, judge=self._judge_miso,
                            tracers=tuple(self.traces), cs_modes=runsetup.CS_MODES)
        for i, leg in self.legs.items():
            self.wire.attach(i - 1, leg)
        self.wire.write_at_once = False       # _complete_bus writes the traces
        self.imu = setup.imu(self.world, self.wire)   # the localisation module on CS6, if fitted
        welcome = nodelink.pack_welcome(q)
        master_link.send(welcome)
        for leg in self.legs.values():
            try:
                leg.sock.send(welcome)
            except OSError:                            # gone before the run began
                self._leg_died(leg, 0)
        # the Bluetooth serial link (docs/host-link.md)
        self.host = host if host is not None else WorldHost.build(opts, setup)
        self.load = LoadRule(sc.cluster.load, self.world) if self.windowed else None
        # the foot switch through a window: predicted from the foot's clearance, or
        # (`contact = "hold"`) held as it was at the window's start: no gradient, no rate
        self.predict_contact = sc.cluster.contact == "predict"

        # the master's side: MISO frames for it, verdicts, what it said last
        self.master_inbox: list[tuple[int, int, bytes]] = []
        self.master_pending: list[Deferred] = []
        self.master_waiting: list[Deferred] = []
        self.master_until = 0            # the master and the UART have run to here
        self.master_idle_until = 0
        self.master_state = MasterState.STANDING
        self.failed_leg = 0
        self.commanded = (0.0, 0.0, 0.0)
        self.uart_rx = b""               # bytes for the master, kept while it idles
        self.attitudes: list[tuple[int, tuple]] = []   # estimates waiting for their truth

        # the bus: queues by boundary, then transfers started and not yet completed
        self.queues: dict[int, list[tuple[int, int, bytes]]] = {}
        self.in_flight: list[tuple[int, object]] = []  # (queue boundary, TransferResult)
        self.first_frame = True
        self.bus_behind: tuple[int, int] | None = None   # the physics window whose bus trails

        self.stats = Stats()
        self.problems: list[str] = []
        self.deadline = liveness.Deadline(opts.deadline_s)
        self.failed: NodeFailed | None = None    # the node that ended the run, if one did
        self.reported_dead: set[int] = set()
        self.t = 0
        self.end_ns = setup.duration_ns
        self.halted_at: int | None = None
        self.halted_leg = 0
        self.halted_cause = 0
        self.done_at: int | None = None
        self.next_sample = 0
        self.next_progress = 0
        self.wall0 = time.monotonic()
        self.spent = dict.fromkeys(PHASES, 0.0)
        self.cpu = dict.fromkeys(PHASES, 0.0)
        self._cpu_mark = time.thread_time()
        self.quanta = 0
        self._mark = time.perf_counter()

    # -- the run ----------------------------------------------------------------------

    def run(self) -> dict:
        try:
            try:
                while self.t < self.end_ns:
                    if not self.window_step():
                        break
                self._complete_bus()
                self._complete_in_flight(math.inf)
                # the MISO frames the idle master has not been shown yet: a last, empty
                # quantum lets it judge them (no gait tick falls in it)
                if self.master_pending:
                    self._send_master(self.t, uart=False)
                    self._recv_master(self.t, count=False)
            except NodeFailed as e:
                # a node the run cannot wait for: the run ends here, the books as they are
                # (the bus as far as the physics went)
                self._complete_bus()
                self.failed = e
                self.problems.append(str(e))
        except BaseException:
            for tr in self.traces:           # no half-written trace, even on Ctrl-C
                tr.abort()
            raise
        finally:
            self._shutdown()
        self.progress_line("finishing")        # the launcher's deadline: the books and plots
        return self._summary()

    def window_step(self) -> bool:
        """One window; False when the run must stop at once (the launcher is gone)."""
        t0 = self.t
        t1 = min(t0 + self.window, self.end_ns)
        self._lap("books")
        if self.master_until < t1 - self.quantum:    # the first window: its queues
            self._run_master(t1 - self.quantum)
        self._bus_start(t0, t1)
        until = self._master_horizon(t1)
        due = self._exchange(t0, t1, until)
        self._verdicts()
        self._physics(t0, t1)
        if due is not None:
            self._finish_master(due, until)
        self._pair_attitudes(t1)
        self.t = t1
        self.quanta += (t1 - t0) // self.quantum
        return self._pace(t1)

    def _lap(self, phase: str) -> None:
        """Book the wall time since the last lap to `phase`."""
        now = time.perf_counter()
        self.spent[phase] += now - self._mark
        self._mark = now
        cpu = time.thread_time()          # the world's own work, without its waits
        self.cpu[phase] += cpu - self._cpu_mark
        self._cpu_mark = cpu

    # -- bus --------------------------------------------------------------------------

    def _judge_miso(self, leg: int, miso: bytes) -> Deferred:
        d = Deferred()
        self.master_pending.append(d)
        return d

    def _bus_start(self, t0: int, t1: int) -> None:
        """Clock the queues of the boundaries in [t0, t1): back to back from the
        boundary at the bus's rate, a gap after each frame; MOSI reaches the legs."""
        setup, wire = self.setup, self.wire
        for b in sorted(k for k in self.queues if k < t1):
            if b < t0:
                raise RuntimeError(f"the queue of {b} ns was not clocked in its window")
            transfers = self.queues.pop(b)
            if self.first_frame:
                self.first_frame = False
                self.progress_line("first-frame")
            for leg in self.legs.values():
                leg.take_ns = b
            t_x = b
            for cs, mask, mosi in transfers:
                setup.note_sent(cs, mosi, t_x)
                x = wire.start(cs, mosi, t_x, cs_mask=mask)
                self.in_flight.append((b, x))
                t_x = x.end_ns + (IMU_GAP_NS if cs == IMU_CS else FRAME_GAP_NS)
        self._lap("bus")

    def _complete_bus(self) -> None:
        """The bus's side of the last window's physics, as the physics went: at each
        quantum's start the transfers it has reached are completed, and after each quantum
        the IMU catches up with the truth, each seeing only the truth written by then
        (module docstring)."""
        if self.bus_behind is None:
            return
        t0, t1 = self.bus_behind
        self.bus_behind = None
        q, truth, imu = self.quantum, self.world.imu_truth, self.imu
        try:
            for c in range(t0, t1, q):
                if self.in_flight:
                    truth.horizon_ns = c
                    self._complete_in_flight(c)
                if imu is not None:
                    truth.horizon_ns = c + q
                    imu.flush(c + q)
        finally:
            truth.horizon_ns = None
        self.wire.write_resolved()            # and the transfers whose verdicts came since
        self._lap("bus")

    def _complete_in_flight(self, physics_ns: float) -> None:
        """Complete, in order, the transfers whose time on the timestep grid the physics
        has reached: the IMU answers from the truth up to then, each leg drives the data
        register it had before its frames' tick."""
        done = 0
        ts = self.timestep
        for b, x in self.in_flight:
            if x.t_ns // ts * ts > physics_ns:
                break
            for leg in self.legs.values():
                leg.miso = leg.register_before(b)
            self.wire.complete(x)
            self.master_inbox.append((x.t_ns, x.cs, x.miso))
            done += 1
        if done:
            del self.in_flight[:done]

    # -- exchange ---------------------------------------------------------------------

    def _master_horizon(self, t1: int) -> int:
        """The end of the last quantum the master runs to in the window ending at t1: a
        window ahead."""
        return min(t1 + self.window - self.quantum, self.end_ns)

    def _exchange(self, t0: int, t1: int, until: int) -> int | None:
        """ADVANCE the legs over [t0, t1) and the master (with the UART) over the
        quanta ending up to `until`, a window ahead; then the legs' DONEs. Returns the
        quantum whose DONE the master still owes, if it was due: that DONE (the queue of
        a boundary in the next window) is taken after the physics, which the master's
        gait tick thus overlaps (_finish_master)."""
        self._send_legs(t0, t1)
        self._complete_bus()                  # the last window's, beside the legs' ticks
        self._recv_legs(t0, t1)
        return self._run_master(until, overlap=True)

    def _finish_master(self, e: int, until: int) -> None:
        """The master's DONE for the quantum ending at e, then the UART's and the
        master's quanta after it up to `until`, as _run_master would have run them."""
        self._uart(e, self._recv_master(e))
        self.master_until = e
        self._run_master(until)

    def _run_master(self, until: int, overlap: bool = False) -> int | None:
        """The master's quanta and the UART's, in order, up to the one ending at
        `until`. With `overlap`, it returns at the first quantum the master is due, its
        ADVANCE sent and its DONE not yet taken (_finish_master takes it); else None."""
        q = self.quantum
        e = self.master_until + q
        while e <= until:
            tx = b""
            if self.master_idle_until < e:
                self._send_master(e)
                if overlap:
                    return e
                tx = self._recv_master(e)
            elif len(self.uart_rx) >= nodelink.UART_BLOCK_MAX:
                tx = self._wake_master_for_uart(e)
            self._uart(e, tx)
            self.master_until = e
            e += q
        return None

    # -- UART -------------------------------------------------------------------------

    def _uart(self, t_end: int, master_tx: bytes) -> None:
        """The UART wire over the quantum ending at t_end, whether or not the master was
        advanced; what reaches the master waits for its next ADVANCE."""
        self.uart_rx += self.host.exchange(t_end, master_tx)
        self._lap("host")

    def _wake_master_for_uart(self, t_end: int) -> bytes:
        """The idle master's UART buffer is full: it is advanced to t_end for the bytes
        alone, as a receive interrupt would wake it, so that no ADVANCE carries more
        than UART_BLOCK_MAX bytes and a quantum's worth, whatever the baud and the gait
        tick. Its MISO frames wait for its due quantum; no gait tick falls before it, so
        nothing but the deframing moves earlier, and a command still takes effect at
        the next tick."""
        self._master_send(nodelink.pack_advance_master(nodelink.AdvanceMaster(t_end, [], self.uart_rx)))
        self.uart_rx = b""
        data = self._master_recv()
        self._lap("master")
        return nodelink.unpack_done_master(data).uart

    def _master_recv(self) -> bytes:
        """The master's DONE within its deadline; a closed link ends the run."""
        data = self.deadline.recv(self.master, "master", self.t)
        if not data:
            raise NodeFailed.closed("master", self.t)
        return data

    def _master_send(self, msg: bytes) -> None:
        try:
            self.master.send(msg)
        except OSError:
            raise NodeFailed.closed("master", self.t) from None

    def _send_master(self, t_end: int, uart: bool = True) -> None:
        self._complete_bus()                  # its MISO frames first
        self._master_send(nodelink.pack_advance_master(
            nodelink.AdvanceMaster(t_end, self.master_inbox, self.uart_rx if uart else b"")))
        self.master_waiting, self.master_pending, self.master_inbox = self.master_pending, [], []
        if uart:
            self.uart_rx = b""
        self._lap("advance")

    def _recv_master(self, t_end: int, count: bool = True) -> bytes:
        data = self._master_recv()
        dm = nodelink.unpack_done_master(data)
        for d, v in zip(self.master_waiting, dm.verdicts):
            d.resolve(v, "" if v else "rejected by the master")
        self.master_waiting = []
        self._lap("master")
        if not count:
            return dm.uart
        self.master_state, self.failed_leg, self.commanded = dm.state, dm.failed_leg, dm.commanded
        if dm.attitude_rad is not None:
            self.stats.attitude_est.append((dm.idle_until_ns - self.gait_tick_ns, *dm.attitude_rad))
            self.attitudes.append((dm.idle_until_ns - self.gait_tick_ns, dm.attitude_rad))
        self.master_idle_until = dm.idle_until_ns
        if self.master_state == MasterState.HALTED and self.halted_at is None:
            # a problem unless the scenario's [expect] allows it (mrowa/cluster/outcome.py)
            self.halted_at = t_end
            self.halted_leg = self.failed_leg
            self.halted_cause = dm.halt_cause
            self.end_ns = min(self.end_ns, t_end + HOLD_AFTER_HALT_NS)
        if self.master_state == MasterState.DONE and self.done_at is None:
            self.done_at = t_end
            self.end_ns = min(self.end_ns, t_end + SETTLE_AFTER_DONE_NS)
        # the queue clocked at the boundary t_end (none at the run's last boundary:
        # nobody would be advanced to receive it)
        if dm.transfers and t_end < self.end_ns:
            self.queues[t_end] = dm.transfers
        return dm.uart

    def _leg_window_inputs(self, t0: int) -> list[tuple]:
        """What each leg's window starts from, the world's now (windowed coupling): per
        leg, in order 1..6, the fields of its ADVANCE_LEG_WINDOW between the window's end
        and its frames, as Python numbers (each array converted at once). A study may
        hand older ones (tools/pipeline_study.py)."""
        world, load = self.world, self.load
        q, qd, contact = world.current_arrays()
        clearance, per_rad, body_rate = world.foot_clearance()
        if not self.predict_contact:
            per_rad, body_rate = np.zeros((6, 3)), np.zeros(6)
        return list(zip(q.tolist(), qd.tolist(), contact.tolist(), load.inertia.tolist(),
                        load.torque.tolist(), load.rate.tolist(), clearance.tolist(),
                        per_rad.tolist(), body_rate.tolist()))

    def _send_legs(self, t0: int, t1: int) -> None:
        windowed = self.load is not None
        if windowed:
            inputs = self._leg_window_inputs(t0)
        else:
            q, qd, contact = self.world.current_arrays()
            q_rows, qd_rows = q.tolist(), qd.tolist()
        for i, leg in self.legs.items():
            if not leg.alive:
                continue
            if windowed:
                a = nodelink.AdvanceLegWindow(t1, *inputs[i - 1], leg.inbox)
                # in-process (the twin), the window goes as it is, not packed
                msg = None if hasattr(leg.sock, "send_window") else nodelink.pack_advance_leg_window(a)
            else:
                msg = nodelink.pack_advance_leg_fast(
                    t1, q_rows[i - 1], qd_rows[i - 1], contact[i - 1],
                    [(t, f) for _take, t, f in leg.inbox])
            leg.waiting, leg.pending, leg.inbox = leg.pending, [], []
            if msg is None:
                leg.sock.send_window(a)
                continue
            try:
                leg.sock.send(msg)
            except OSError:
                self._leg_died(leg, t0)
        self._lap("advance")

    def _recv_legs(self, t0: int, t1: int) -> None:
        n = (t1 - t0) // self.quantum
        for leg in self.legs.values():
            if not leg.alive:
                continue
            try:
                data = self.deadline.recv(leg.sock, f"leg {leg.leg}", t0)
                if not data:
                    self._leg_died(leg, t0)
                    continue
                tq, q_ref, verdicts, registers = self._unpack_done_leg(data, t0, t1, n)
            except OSError:                   # its link is gone
                self._leg_died(leg, t0)
                continue
            except nodelink.LinkError as e:
                # a link error: the receiver closes the link (docs/node-link.md), and
                # the leg is dead from here on
                leg.link_error = str(e)
                leg.sock.close()
                self._leg_died(leg, t0)
                continue
            if self.load is None:
                leg.torque[0] = tq
            else:
                leg.torque = tq
            leg.verdicts = verdicts
            leg.q_ref = q_ref
            leg.loaded.extend(registers)
        self._lap("legs")

    def _unpack_done_leg(self, data: bytes, t0: int, t1: int, n: int):
        """A leg's DONE, checked against its window: (torques, reference angles,
        verdicts, register changes); LinkError if it does not fit."""
        if self.load is None:
            tq, q_ref, _flags, verdicts, miso = nodelink.unpack_done_leg_fast(data)
            return tq, q_ref, verdicts, ([(t0, miso)] if miso else ())   # empty: unchanged
        d = data if isinstance(data, nodelink.DoneLegWindow) else nodelink.unpack_done_leg_window(data)
        if len(d.torque_nm) != n:
            raise nodelink.LinkError(f"DONE_LEG_WINDOW has {len(d.torque_nm)} torques for "
                                     f"{n} quanta")
        ticks = [t for t, _ in d.registers]
        if any(not t0 <= t < t1 for t in ticks) or ticks != sorted(ticks):
            raise nodelink.LinkError(f"DONE_LEG_WINDOW: data register changes not in order "
                                     f"within the window [{t0}, {t1}) ns")
        return d.torque_nm, d.q_ref_rad, d.verdicts, d.registers

    def _leg_died(self, leg: RemoteLeg, t_ns: int) -> None:
        """A leg process is gone: its board is dead, its motors unpowered, and it drives
        neither MISO nor reads MOSI any more (the wire sees no slave on its chip-select)."""
        leg.alive = False
        leg.died_ns = t_ns
        leg.torque = np.zeros((1, 3))
        self.wire.slaves.pop(leg.leg - 1, None)
        for d in leg.waiting + leg.pending:
            d.resolve(False, "lost: leg dead")
        leg.waiting, leg.pending, leg.inbox = [], [], []

    # -- verdicts ---------------------------------------------------------------------

    def _verdicts(self) -> None:
        """The legs' verdicts on the frames of their ADVANCE, booked (the master's are,
        with its DONE); a leg gone is reported once."""
        for i, leg in self.legs.items():
            if leg.waiting:
                for d, v in zip(leg.waiting, leg.verdicts):
                    d.resolve(v, "" if v else "rejected by the leg")
                for d in leg.waiting[len(leg.verdicts):]:     # a node that said nothing
                    d.resolve(False, "no verdict from the leg")
                leg.waiting = []
            if not leg.alive and i not in self.reported_dead:
                self.reported_dead.add(i)
                if leg.link_error:
                    self.problems.append(f"leg {i} (pid {leg.pid}) broke its link at t = "
                                         f"{leg.died_ns / 1e9:.3f} s ({leg.link_error}); "
                                         f"the world closed it")
                else:
                    who = f"leg {i} (pid {leg.pid}) died" if leg.pid else f"leg {i} died before its HELLO"
                    self.problems.append(f"{who}: its link closed at t = {leg.died_ns / 1e9:.3f} s")

    # -- physics ----------------------------------------------------------------------

    def _physics(self, t0: int, t1: int) -> None:
        world, q = self.world, self.quantum
        n = (t1 - t0) // q
        torque = np.zeros((n, 6, 3))
        for i, leg in self.legs.items():
            if leg.alive:
                torque[:, i - 1] = leg.torque
        load = self.load
        self._complete_bus()                  # a no-op (done beside the legs): never two behind
        self.bus_behind = (t0, t1)
        for k in range(n):
            c = t0 + k * q
            world.step_arrays(torque[k])
            if load is not None and (load.every_quantum or k == n - 1):
                load.sample(world)
            self._lap("physics")
            if c + q >= self.next_sample:
                self.next_sample += self.gait_tick_ns
                self._sample(c + q)
                self._lap("books")
        if load is not None:
            load.close_window((t1 - t0) * 1e-9)
        oldest = self.in_flight[0][0] if self.in_flight else t1
        for leg in self.legs.values():
            leg.forget_before(oldest)

    # -- sampling ---------------------------------------------------------------------

    def _sample(self, t_ns: int) -> None:
        """Ground truth, once per gait tick."""
        world, stats, setup = self.world, self.stats, self.setup
        q = world.current_arrays()[0]
        gt = world.ground_truth()
        stats.samples.append((t_ns, gt, np.array([leg.q_ref for leg in self.legs.values()]), q.copy()))
        if stats.t0_body is None:
            stats.t0_body = np.array(gt.body_position_mm[:2])
        yaw = float(gt.body_rpy_rad[2])
        if stats.last_yaw is not None:
            stats.yaw_unwrapped += (yaw - stats.last_yaw + math.pi) % (2 * math.pi) - math.pi
        stats.last_yaw = yaw
        stats.truth_rpy[t_ns] = (float(gt.body_rpy_rad[0]), float(gt.body_rpy_rad[1]), stats.yaw_unwrapped)
        if len(stats.truth_rpy) > 8:
            del stats.truth_rpy[min(stats.truth_rpy)]
        stats.book_margin(gt.stability_margin_mm)
        tilt = max(abs(math.degrees(gt.body_rpy_rad[0])), abs(math.degrees(gt.body_rpy_rad[1])))
        stats.tilt_max_deg = max(stats.tilt_max_deg, tilt)
        if setup.scenario.terrain.over_ramp(*gt.body_position_mm[:2]):
            stats.tilt_ramp_max_deg = max(stats.tilt_ramp_max_deg or 0.0, tilt)
        fallen = gt.body_on_ground or tilt > FALL_TILT_DEG
        if fallen and not stats.fallen:
            stats.falls += 1
            if stats.fall_ns is None:
                stats.fall_ns = t_ns
                stats.fall_why = ("its body plate touched the ground" if gt.body_on_ground else
                                  f"the body tilted {tilt:.0f}°, past {FALL_TILT_DEG:g}°")
        stats.fallen = fallen
        for e in setup.foot_errors_mm(q, t_ns):
            stats.max_foot_error_mm = max(stats.max_foot_error_mm, e)
            stats.sum_sq_foot_error += e * e
            stats.n_foot_error += 1

    def _pair_attitudes(self, t_ns: int) -> None:
        """The master's estimates beside the world's truth at their gait ticks, once the
        physics has passed them (the master runs a window ahead)."""
        keep = []
        for tick, est in self.attitudes:
            if tick > t_ns:
                keep.append((tick, est))
                continue
            truth = self.stats.truth_rpy.get(tick)
            if truth is not None:
                self.stats.attitude_err.append((tick, est[0] - truth[0], est[1] - truth[1],
                                                est[2] - truth[2]))
        self.attitudes = keep

    # -- pacing -----------------------------------------------------------------------

    def _pace(self, t: int) -> bool:
        if self.output_error is None:
            failed = next((tr.error for tr in self.traces if tr.error), None)
            if failed is not None:
                self._output_failed(f"{failed}: the run stopped at t = {t / 1e9:.3f} s")
                return False
        if t >= self.next_progress:
            while self.next_progress <= t:
                self.next_progress += PROGRESS_EVERY_NS
            if self.truth is not None and self.stats.samples:
                self.truth(self.stats.samples[-1][1])
            self.progress(t, self.end_ns)
            if self.watch_parent and os.getppid() == 1:
                # the launcher is gone (killed outright): do not linger
                self.problems.append("the launcher went away")
                return False
        if self.opts.realtime:
            lag = t / 1e9 - (time.monotonic() - self.wall0)
            if lag > 0:
                time.sleep(lag)
        self._lap("books")
        return True

    # -- the end ----------------------------------------------------------------------

    def _shutdown(self) -> None:
        for s in [self.master] + [leg.sock for leg in self.legs.values()]:
            try:
                s.send(nodelink.pack_shutdown())
                s.close()
            except OSError:
                pass

    def _events(self) -> outcome.Events:
        sc = self.setup.scenario
        reached = self.t >= sc.duration_ns or self.done_at is not None
        why = "" if reached else (
            f"distance and heading not judged: the run ended at t = {self.t / 1e9:.3f} s, "
            f"before the scenario's {sc.duration_s:g} s and with its walk not done")
        return outcome.Events(self.stats.fall_ns, self.stats.fall_why, self.halted_at,
                              self.halted_leg, reached, why, self.halted_cause)

    def _output_failed(self, problem: str) -> None:
        """An output file could not be written: the run stops, every trace is given up
        (none is left half-written) and no further file is written."""
        self.output_error = problem
        self.problems.append(problem)
        for tr in self.traces:
            tr.abort()

    def _close_traces(self) -> dict[str, str]:
        """The traces closed, each renamed to its name once whole; the files written."""
        from mrowa.bus.trace import FrameLog, PcapWriter
        from mrowa.errors import OutputError
        if self.output_error is None:
            self.wire.write_resolved()        # what the verdicts since the last window resolved
        files = {}
        for tr in self.traces:
            if self.output_error is not None:
                tr.abort()
                continue
            try:
                tr.close()
            except OutputError as e:
                self._output_failed(f"{e}: the run's remaining files were not written")
                continue
            files[{FrameLog: "frames", PcapWriter: "pcap"}.get(type(tr), "vcd")] = str(tr.path)
        self.wire.tracers = []
        return files

    def _summary(self) -> dict:
        # the loop's wall time: not the books, the traces' closing or the files written now
        loop_wall_s = time.monotonic() - self.wall0
        # frames still in flight when the run ended never got a verdict: book them as lost
        for d in self.master_waiting + self.master_pending:
            d.resolve(False, "run ended")
        for leg in self.legs.values():
            for d in leg.waiting + leg.pending:
                d.resolve(False, "run ended")
        traces = self._close_traces()
        self.wire.finish()                 # checks the ledger invariant
        self.progress(self.t, self.end_ns)
        result = self.setup.summary(self.world, self.wire, self.ledger, self.stats, self.t,
                                    self.problems, self.commanded, self.legs, loop_wall_s, self.imu,
                                    events=self._events(), traces=traces,
                                    write=self.output_error is None)
        self.output_error = self.output_error or self.setup.output_error
        host_result = self.host.finish(self.opts.out_dir if self.output_error is None else None)
        failed = host_result.pop("output_error", None)
        if failed is not None:
            self.output_error = failed
            result["problems"].append(failed)
        result["files"].update(host_result.pop("files", {}))
        result.update(host_result)
        q = self.quanta
        result["world_phase_us"] = {k: v / q * 1e6 if q else 0.0 for k, v in self.spent.items()}
        result["world_cpu_us"] = {k: v / q * 1e6 if q else 0.0 for k, v in self.cpu.items()}
        result["world_loop_cpu_s"] = sum(self.cpu.values())
        result["coupling"] = self.setup.coupling
        result["window_ns"] = self.window
        result["unresponsive"] = [self.failed.node] if self.failed and self.failed.hung else []
        return result


def lockstep(opts: RunOptions, master_sock, leg_socks: dict, progress,
             watch_parent: bool = False, host: WorldHost | None = None, truth=None) -> dict:
    """The run itself: WorldLoop(...).run()."""
    return WorldLoop(opts, master_sock, leg_socks, progress, watch_parent, host, truth).run()
