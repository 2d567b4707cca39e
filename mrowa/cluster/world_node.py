"""The world process: the virtual clock, the SPI wire with its fault chain, ledger and
traces, and the MuJoCo physics. It advances the master and the six legs in lockstep
quanta over the node link (docs/node-link.md) and writes the run's result.

    python -m mrowa.cluster.world_node --config run.json --listen-fd N --result result.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mrowa.bus import nodelink
from mrowa.bus.ledger import Ledger
from mrowa.bus.spi import SpiWire
from mrowa.cluster import runsetup
from mrowa.cluster.options import RunOptions
from mrowa.errors import InputError
from mrowa.host.world_side import WorldHost

ACCEPT_TIMEOUT_S = 60.0
FRAME_GAP_NS = 2_000            # CS high between two frames of the QSPI queue ...
IMU_GAP_NS = 10_000             # ... and after an IMU frame: the part's stall (docs/imu.md)
HOLD_AFTER_HALT_NS = 500_000_000
SETTLE_AFTER_DONE_NS = 1_000_000_000
PROGRESS_EVERY_NS = 100_000_000
FALL_TILT_DEG = 45.0
# where the world's wall time goes in a quantum (docs/cluster.md "Performance"); read
# from the wall clock, so it is reported beside the run and never feeds into it
PHASES = ("advance", "master", "host", "legs", "physics", "bus", "books")


class Deferred:
    """A receiver's verdict that arrives a quantum later (the receiver is another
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
    """The wire's view of a leg that lives in another process."""

    def __init__(self, leg: int, sock: socket.socket, pid: int):
        self.leg = leg
        self.sock = sock
        self.pid = pid
        self.alive = True
        self.died_ns: int | None = None
        self.miso = b""
        self.inbox: list[tuple[int, bytes]] = []
        self.waiting: list[Deferred] = []     # verdicts due in the next DONE
        self.pending: list[Deferred] = []     # verdicts for the frames in inbox
        self.torque = np.zeros(3)
        self.q_ref = np.zeros(3)

    # the wire's Slave interface
    def miso_frame(self) -> bytes:
        return self.miso

    def receive(self, frame: bytes, t_ns: int) -> Deferred:
        d = Deferred()
        self.inbox.append((t_ns, bytes(frame)))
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
    falls: int = 0
    fallen: bool = False
    max_foot_error_mm: float = 0.0
    sum_sq_foot_error: float = 0.0
    n_foot_error: int = 0
    samples: list = field(default_factory=list)
    truth_rpy: dict = field(default_factory=dict)     # sample time -> (roll, pitch, yaw unwrapped)
    attitude_err: list = field(default_factory=list)  # (t, roll, pitch, yaw error) rad
    attitude_est: list = field(default_factory=list)  # (t, roll, pitch, yaw) the master's
    tilt_max_deg: float = 0.0
    tilt_ramp_max_deg: float | None = None


def _accept_nodes(listener: socket.socket) -> tuple[socket.socket, dict[int, tuple[socket.socket, int]]]:
    listener.settimeout(ACCEPT_TIMEOUT_S)
    master = None
    legs: dict[int, tuple[socket.socket, int]] = {}
    while master is None or len(legs) < 6:
        conn, _ = listener.accept()
        conn.settimeout(None)
        hello = nodelink.unpack_hello(conn.recv(nodelink.MAX_MESSAGE))
        if hello.kind == nodelink.KIND_MASTER and master is None:
            master = conn
        elif hello.kind == nodelink.KIND_LEG and 1 <= hello.leg <= 6 and hello.leg not in legs:
            legs[hello.leg] = (conn, hello.pid)
        else:
            conn.close()
            raise nodelink.LinkError(f"unexpected HELLO {hello}")
    return master, legs


def run(opts: RunOptions, listener: socket.socket, progress, truth=None) -> dict:
    master_sock, leg_socks = _accept_nodes(listener)
    listener.close()
    return lockstep(opts, master_sock, leg_socks, progress, watch_parent=True, truth=truth)


def lockstep(opts: RunOptions, master_sock, leg_socks: dict, progress,
             watch_parent: bool = False, host: WorldHost | None = None, truth=None) -> dict:
    """The run itself. `master_sock` and the legs' links need only send(bytes) and
    recv(n) -> bytes (b"" when closed): sockets, or in-process links (cluster/inprocess).
    `truth(gt)`, if given, sees the latest ground-truth sample at each progress point
    (for the dashboard, host/truth.py); it only reads what the run samples anyway."""
    setup = runsetup.build(opts)
    sc = setup.scenario
    quantum = sc.cluster.quantum_ns
    duration_ns = setup.duration_ns
    legs = {i: RemoteLeg(i, *leg_socks[i]) for i in sorted(leg_socks)}
    welcome = nodelink.pack_welcome(quantum)
    master_sock.send(welcome)
    for leg in legs.values():
        try:
            leg.sock.send(welcome)
        except OSError:          # a leg that died in start-up: booked dead once the wire is up
            leg.alive = False

    world = setup.world()
    ledger = Ledger()
    tracers = setup.tracers()
    master_inbox: list[tuple[int, int, bytes]] = []
    master_pending: list[Deferred] = []
    master_waiting: list[Deferred] = []

    def judge_miso(leg: int, miso: bytes) -> Deferred:
        d = Deferred()
        master_pending.append(d)
        return d

    wire = SpiWire(setup.frame_len, bit_rate=setup.bit_rate, faults=setup.faults,
                   ledger=ledger, codec=setup.codec, judge=judge_miso, tracers=tuple(tracers),
                   cs_modes=runsetup.CS_MODES)
    for i, leg in legs.items():
        wire.attach(i - 1, leg)
    imu = setup.imu(world, wire)             # the localisation module on CS6, if fitted
    if host is None:                         # the Bluetooth serial link (docs/host-link.md)
        host = WorldHost.build(opts, setup)
    uart_rx = b""                            # bytes for the master, kept while it idles

    stats = Stats()
    problems: list[str] = []
    q, qd, contact = world.current_arrays()
    torque = np.zeros((6, 3))
    for leg in legs.values():
        if not leg.alive:
            _leg_died(leg, 0, wire, torque)
    t = 0
    master_state = nodelink.MASTER_STANDING
    master_idle_until = 0
    first_frame = True
    progress_line = getattr(progress, "line", lambda text: None)
    failed_leg = 0
    commanded = (0.0, 0.0, 0.0)
    end_ns = duration_ns
    halted_at = None
    done_at = None
    wall0 = time.monotonic()
    next_progress = 0
    sample_every = sc.master.gait_tick_ns
    next_sample = 0
    reported_dead: set[int] = set()
    clock = time.perf_counter
    spent = dict.fromkeys(PHASES, 0.0)
    quanta = 0

    try:
        while t < end_ns:
            t_end = t + quantum
            c0 = clock()
            # 1. ADVANCE to every node (the master only when it has something to do)
            master_due = master_idle_until < t_end
            if master_due:
                master_sock.send(nodelink.pack_advance_master(
                    nodelink.AdvanceMaster(t_end, master_inbox, uart_rx)))
                master_waiting, master_pending, master_inbox = master_pending, [], []
                uart_rx = b""
            q_rows, qd_rows = q.tolist(), qd.tolist()
            for i, leg in legs.items():
                if not leg.alive:
                    continue
                msg = nodelink.pack_advance_leg_fast(t_end, q_rows[i - 1], qd_rows[i - 1],
                                                     contact[i - 1], leg.inbox)
                leg.waiting, leg.pending, leg.inbox = leg.pending, [], []
                try:
                    leg.sock.send(msg)
                except OSError:
                    _leg_died(leg, t, wire, torque)
            # 2. DONE from every node
            c1 = clock()
            transfers = ()
            if master_due:
                dm = nodelink.unpack_done_master(_recv(master_sock, "master"))
                for d, v in zip(master_waiting, dm.verdicts):
                    d.resolve(v, "" if v else "rejected by the master")
                master_state, failed_leg, commanded = dm.state, dm.failed_leg, dm.commanded
                if dm.attitude_rad is not None:
                    _attitude(stats, dm.idle_until_ns - sc.master.gait_tick_ns, dm.attitude_rad)
                master_idle_until = dm.idle_until_ns
                transfers = dm.transfers
            c2 = clock()
            # the UART wire runs every quantum, whether or not the master was advanced
            uart_rx += host.exchange(t_end, dm.uart if master_due else b"")
            c3 = clock()
            for i, leg in legs.items():
                if not leg.alive:
                    continue
                try:
                    data = leg.sock.recv(nodelink.MAX_MESSAGE)
                except OSError:
                    data = b""
                if not data:
                    _leg_died(leg, t, wire, torque)
                    continue
                tq, q_ref, _flags, verdicts, miso = nodelink.unpack_done_leg_fast(data)
                if leg.waiting:
                    for d, v in zip(leg.waiting, verdicts):
                        d.resolve(v, "" if v else "rejected by the leg")
                    for d in leg.waiting[len(verdicts):]:     # a node that said nothing
                        d.resolve(False, "no verdict from the leg")
                    leg.waiting = []
                torque[i - 1] = tq
                leg.q_ref = q_ref
                if miso:                 # empty: the data register did not change
                    leg.miso = miso
            for i, leg in legs.items():
                if not leg.alive and i not in reported_dead:
                    reported_dead.add(i)
                    problems.append(f"leg {i} (pid {leg.pid}) died: its link closed at "
                                    f"t = {leg.died_ns / 1e9:.3f} s")
            if master_state == nodelink.MASTER_HALTED and halted_at is None:
                halted_at = t_end
                end_ns = min(end_ns, t_end + HOLD_AFTER_HALT_NS)
                problems.append(f"the master stopped the walk at t = {t_end / 1e9:.3f} s: "
                                f"leg {failed_leg} failed its link")
            if master_state == nodelink.MASTER_DONE and done_at is None:
                done_at = t_end
                end_ns = min(end_ns, t_end + SETTLE_AFTER_DONE_NS)
            # 3. physics over the quantum, then the boundary's SPI transfers (none at
            # the run's last boundary: nobody would be advanced to receive them)
            c4 = clock()
            q, qd, contact = world.step_arrays(torque)
            if imu is not None:
                imu.flush(t_end)
            c5 = clock()
            t_x = t_end
            if t_end >= end_ns:
                transfers = ()
            if transfers and first_frame:
                first_frame = False
                progress_line("first-frame")
            for cs, mask, mosi in transfers:
                setup.note_sent(cs, mosi, t_x)
                r = wire.transfer(cs, mosi, t_x, cs_mask=mask)
                master_inbox.append((r.t_ns, cs, r.miso))
                t_x = r.end_ns + (IMU_GAP_NS if cs == runsetup.IMU_CS else FRAME_GAP_NS)
            t = t_end
            c6 = clock()
            # ground truth, once per gait tick
            if t >= next_sample:
                next_sample += sample_every
                _sample(world, stats, legs, q, t, setup)
            if t >= next_progress:
                next_progress += PROGRESS_EVERY_NS
                if truth is not None and stats.samples:
                    truth(stats.samples[-1][1])
                progress(t, end_ns)
            if opts.realtime:
                lag = t / 1e9 - (time.monotonic() - wall0)
                if lag > 0:
                    time.sleep(lag)
            c7 = clock()
            spent["advance"] += c1 - c0
            spent["master"] += c2 - c1
            spent["host"] += c3 - c2
            spent["legs"] += c4 - c3
            spent["physics"] += c5 - c4
            spent["bus"] += c6 - c5
            spent["books"] += c7 - c6
            quanta += 1
            if watch_parent and t % PROGRESS_EVERY_NS == 0 and os.getppid() == 1:
                # the launcher is gone (killed outright): do not linger
                problems.append("the launcher went away")
                break
        # the MISO frames the idle master has not been shown yet: a last, empty quantum
        # lets it judge them (no gait tick falls in it)
        if master_pending:
            master_sock.send(nodelink.pack_advance_master(nodelink.AdvanceMaster(t, master_inbox)))
            master_waiting, master_pending, master_inbox = master_pending, [], []
            dm = nodelink.unpack_done_master(_recv(master_sock, "master"))
            for d, v in zip(master_waiting, dm.verdicts):
                d.resolve(v, "" if v else "rejected by the master")
    finally:
        for s in [master_sock] + [leg.sock for leg in legs.values()]:
            try:
                s.send(nodelink.pack_shutdown())
                s.close()
            except OSError:
                pass
    # frames still in flight when the run ended never got a verdict: book them as lost
    for d in master_waiting + master_pending:
        d.resolve(False, "run ended")
    for leg in legs.values():
        for d in leg.waiting + leg.pending:
            d.resolve(False, "run ended")
    wire.finish()                     # closes the traces, checks the ledger invariant
    progress(t, end_ns)
    result = setup.summary(world, wire, ledger, stats, t, problems, commanded, legs, wall0, imu)
    host_result = host.finish(opts.out_dir)
    result["files"].update(host_result.pop("files", {}))
    result.update(host_result)
    result["world_phase_us"] = {k: v / quanta * 1e6 if quanta else 0.0 for k, v in spent.items()}
    return result


def _recv(sock: socket.socket, name: str) -> bytes:
    data = sock.recv(nodelink.MAX_MESSAGE)
    if not data:
        raise ConnectionError(f"{name} closed its link")
    return data


def _leg_died(leg: RemoteLeg, t_ns: int, wire: SpiWire, torque: np.ndarray) -> None:
    """A leg process is gone: its board is dead, its motors unpowered, and it drives
    neither MISO nor reads MOSI any more (the wire sees no slave on its chip-select)."""
    leg.alive = False
    leg.died_ns = t_ns
    torque[leg.leg - 1] = 0.0
    wire.slaves.pop(leg.leg - 1, None)
    for d in leg.waiting + leg.pending:
        d.resolve(False, "lost: leg dead")
    leg.waiting, leg.pending, leg.inbox = [], [], []


def _sample(world, stats: Stats, legs, q, t_ns: int, setup) -> None:
    gt = world.ground_truth()
    stats.samples.append((t_ns, gt, np.array([leg.q_ref for leg in legs.values()]), q.copy()))
    if stats.t0_body is None:
        stats.t0_body = np.array(gt.body_position_mm[:2])
    yaw = float(gt.body_rpy_rad[2])
    if stats.last_yaw is not None:
        stats.yaw_unwrapped += (yaw - stats.last_yaw + math.pi) % (2 * math.pi) - math.pi
    stats.last_yaw = yaw
    stats.truth_rpy[t_ns] = (float(gt.body_rpy_rad[0]), float(gt.body_rpy_rad[1]), stats.yaw_unwrapped)
    if len(stats.truth_rpy) > 8:
        del stats.truth_rpy[min(stats.truth_rpy)]
    stats.min_margin_mm = min(stats.min_margin_mm, gt.stability_margin_mm)
    stats.margin_ticks += 1
    stats.margin_ticks_below_zero += gt.stability_margin_mm < 0.0
    tilt = max(abs(math.degrees(gt.body_rpy_rad[0])), abs(math.degrees(gt.body_rpy_rad[1])))
    stats.tilt_max_deg = max(stats.tilt_max_deg, tilt)
    if setup.scenario.terrain.over_ramp(*gt.body_position_mm[:2]):
        stats.tilt_ramp_max_deg = max(stats.tilt_ramp_max_deg or 0.0, tilt)
    fallen = gt.body_on_ground or tilt > FALL_TILT_DEG
    if fallen and not stats.fallen:
        stats.falls += 1
    stats.fallen = fallen
    for e in setup.foot_errors_mm(q, t_ns):
        stats.max_foot_error_mm = max(stats.max_foot_error_mm, e)
        stats.sum_sq_foot_error += e * e
        stats.n_foot_error += 1


def _attitude(stats: Stats, t_ns: int, est) -> None:
    """The master's estimate at its gait tick t_ns beside the world's truth then."""
    truth = stats.truth_rpy.get(t_ns)
    stats.attitude_est.append((t_ns, *est))
    if truth is None:
        return
    stats.attitude_err.append((t_ns, est[0] - truth[0], est[1] - truth[1], est[2] - truth[2]))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mrowa.cluster.world_node")
    p.add_argument("--config", required=True)
    p.add_argument("--listen-fd", type=int, required=True)
    p.add_argument("--result", required=True)
    args = p.parse_args(argv)
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the launcher owns Ctrl-C
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(3))
    listener = socket.socket(fileno=args.listen_fd)

    def progress(t_ns: int, total_ns: int) -> None:
        sys.stdout.write(f"progress {t_ns} {total_ns}\n")
        sys.stdout.flush()

    def line(text: str) -> None:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()

    progress.line = line

    try:
        opts = RunOptions.read(args.config)
        truth = None
        if opts.host_port is not None:            # a dashboard watches: the truth for it
            from mrowa.host.truth import Truth, format_line
            truth = lambda gt: line(format_line(Truth.of(gt)))   # noqa: E731
        result = run(opts, listener, progress, truth)
    except InputError as e:
        print(f"world: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the launcher is gone (its end of our stdout closed); lockstep's `finally` has
        # told the nodes to shut down. Quiet the interpreter's last flush of stdout.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    Path(args.result).write_text(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
