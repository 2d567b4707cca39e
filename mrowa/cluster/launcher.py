"""The launcher: starts the world, the master and six legs as separate processes,
watches them, shows progress, and leaves no process and no file behind.

Nothing of a run is on disk: each node's link is a connected socket pair whose ends are
handed to the world and to the node as inherited descriptors, the run options are an
anonymous memory file every process inherits, and the world prints the result on its
stdout. So even a launcher killed outright (kill -9) leaves no folder, no socket file;
the world and the nodes then see their links close and exit.
"""

from __future__ import annotations

import json
import os
import secrets
import select
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

from mrowa.cluster import liveness
from mrowa.cluster.liveness import NodeFailed
from mrowa.cluster.options import RunOptions
from mrowa.errors import CheckFailed, InputError, Terminated
from mrowa.tools.conformance.nodeproc import command_argv

NODE_NAMES = ["world", "master"] + [f"leg {i}" for i in range(1, 7)]


@dataclass
class NodeExit:
    name: str
    pid: int
    returncode: int | None
    cpu_s: float = 0.0            # user + system CPU time of the process

    def describe(self) -> str:
        rc = self.returncode
        if rc is None:
            return f"{self.name} (pid {self.pid}) still running"
        if rc < 0:
            return f"{self.name} (pid {self.pid}) killed by signal {-rc} ({signal.Signals(-rc).name})"
        return f"{self.name} (pid {self.pid}) exited with code {rc}"


@dataclass
class RunOutcome:
    result: dict
    exits: list[NodeExit] = field(default_factory=list)
    wall_s: float = 0.0
    startup_s: float | None = None   # launch to the first SPI frame on the wire, wall clock


ESTIMATE_AFTER_NS = 1_000_000_000


def estimate_line(total_ns: int, t_ns: int, rtf: float) -> str:
    """The run's wall time, said up front from the pace of its first simulated second."""
    left = (total_ns - t_ns) / 1e9 / rtf
    when = f"{left:.0f} s" if left < 120 else f"{left / 60:.1f} min"
    return (f"{total_ns / 1e9:.1f} s to simulate: about {when} more of wall time at the pace "
            f"of the first simulated second (RTF {rtf:.2f})")


class Progress:
    """One line on stderr, rewritten in place on a terminal, every 10 % otherwise."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.last_decile = -1
        self.first = None           # (wall, t_ns) of the first report: the pace is measured
                                    # from there, the start-up left out
        self.estimated = False      # the run's wall time said once, after a simulated second

    def update(self, t_ns: int, total_ns: int) -> None:
        if not self.enabled or total_ns <= 0:
            return
        frac = min(1.0, t_ns / total_ns)
        now = time.monotonic()
        if self.first is None:
            self.first = (now, t_ns)
        wall, sim_ns = now - self.first[0], t_ns - self.first[1]
        if wall > 0 and sim_ns > 0:
            rtf = sim_ns / 1e9 / wall
            pace = f"RTF {rtf:5.1f}  ETA {(total_ns - t_ns) / 1e9 / rtf:5.1f} s"
            if not self.estimated and sim_ns >= ESTIMATE_AFTER_NS and t_ns < total_ns:
                self.estimated = True
                sys.stderr.write(("\n" if self.tty else "") + estimate_line(total_ns, t_ns, rtf) + "\n")
        else:
            pace = "RTF    --  ETA    --  "
        bar = "#" * int(frac * 30)
        line = f"[{bar:<30}] {t_ns / 1e9:6.2f}/{total_ns / 1e9:.2f} s simulated  {pace}"
        if self.tty:
            sys.stderr.write("\r" + line)
            sys.stderr.flush()
        elif int(frac * 10) > self.last_decile:
            self.last_decile = int(frac * 10)
            sys.stderr.write(line + "\n")

    def close(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")


def _python() -> list[str]:
    return [sys.executable, "-m"]


STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _raise_terminated(signum, _frame):
    for sig in STOP_SIGNALS:            # one is enough: let the clean-up run to its end
        signal.signal(sig, signal.SIG_IGN)
    raise Terminated(signum)


def launch(opts: RunOptions, progress: bool = True, on_start=None, on_truth=None,
           leg_nodes: dict[int, str] | None = None) -> RunOutcome:
    """Run the cluster to its end. `on_start(procs)` (tests) sees the node processes;
    `on_truth(Truth)` the world's truth lines (a run with a dashboard, host/truth.py);
    `leg_nodes` {leg: COMMAND} starts those legs from an outside program (OutsideLeg).
    SIGTERM and SIGHUP unwind the run as Ctrl-C does (everything stopped, the run's
    directory and socket removed); an inherited ignored SIGHUP (nohup) stays ignored."""
    opts.scenario()                                # bad input fails here, before any process
    outside = {leg: OutsideLeg(leg, command) for leg, command in (leg_nodes or {}).items()}
    if threading.current_thread() is not threading.main_thread():
        return _launch(opts, progress, on_start, on_truth, outside)
    previous = {}
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            previous[sig] = signal.signal(sig, _raise_terminated)
    try:
        return _launch(opts, progress, on_start, on_truth, outside)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


MAX_SOCKET_PATH = 107             # sun_path is 108 bytes with its terminating NUL


class OutsideLeg:
    """A leg node that is not the built-in one: COMMAND under the conformance suite's
    contract (docs/conformance.md: shlex-split, never a shell; {socket}, {leg}, {config}
    and MROWA_SOCKET, MROWA_LEG, MROWA_CONFIG). {socket} is a listening SOCK_SEQPACKET
    socket in the temporary folder, under a random name; the world accepts the node's
    connection on it and removes the name at once, so it exists only during start-up.
    {config} is the run options' memory file as the launcher holds it
    (/proc/PID/fd/N: nothing on disk)."""

    def __init__(self, leg: int, command: str):
        self.leg = leg
        self.command = command
        self.path = os.path.join(tempfile.gettempdir(), f"mrowa-leg{leg}-{secrets.token_hex(8)}.sock")
        if len(os.fsencode(self.path)) > MAX_SOCKET_PATH:
            raise InputError(f"argument --leg-node: the socket's path {self.path} is longer than "
                             f"a UNIX socket takes ({MAX_SOCKET_PATH} bytes): set TMPDIR to a "
                             f"shorter folder")
        probe = command_argv(command, {"socket": self.path, "leg": str(leg), "config": "CONFIG"},
                             argument="--leg-node")
        if shutil.which(probe[0]) is None:
            raise InputError(f"argument --leg-node: {leg}={command}: no program {probe[0]!r}")
        self.listener: socket.socket | None = None

    def listen(self) -> socket.socket:
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.listener.bind(self.path)
        self.listener.listen(1)
        return self.listener

    def start(self, config_fd: int, env: dict) -> subprocess.Popen:
        config = f"/proc/{os.getpid()}/fd/{config_fd}"
        values = {"socket": self.path, "leg": str(self.leg), "config": config}
        env = dict(env, MROWA_SOCKET=self.path, MROWA_LEG=str(self.leg), MROWA_CONFIG=config)
        return subprocess.Popen(command_argv(self.command, values, argument="--leg-node"),
                                stdin=subprocess.DEVNULL, start_new_session=True, env=env)

    def close(self) -> None:
        if self.listener is not None:
            self.listener.close()
            self.listener = None
        try:
            os.unlink(self.path)        # the world has, once the node connected
        except FileNotFoundError:
            pass


def _launch(opts: RunOptions, progress: bool, on_start, on_truth=None,
            outside: dict[int, OutsideLeg] | None = None) -> RunOutcome:
    from mrowa.cluster.world_node import RESULT_PREFIX
    outside = outside or {}
    config = opts.memfd()
    pairs = [socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET) for _ in NODE_NAMES[1:]]
    procs: list = []                      # subprocess.Popen or SpawnedNode, as NODE_NAMES
    helpers: list[Spawner] = []
    bar = Progress(progress)
    t_wall0 = time.monotonic()
    env = dict(os.environ)
    env.setdefault("PYTHONHASHSEED", "0")
    # each node is one thread: numpy's OpenBLAS would start a pool of threads per core in
    # all eight and never use it (measured: 0.14 s less CPU for a 1 s run without them)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    cfg = ["--config-fd", str(config)]
    try:
        # an outside leg's link is a listening socket the world accepts on
        world_ends = [outside[k].listen().fileno() if k in outside else a.fileno()
                      for k, (a, _) in enumerate(pairs)]
        world = subprocess.Popen(
            _python() + ["mrowa.cluster.world_node", *cfg,
                         "--link-fds", ",".join(map(str, world_ends))],
            pass_fds=[config, *world_ends], stdout=subprocess.PIPE, start_new_session=True, env=env)
        procs.append(world)
        for a, _ in pairs:
            a.close()
        for o in outside.values():
            o.listener.close()            # the world has its own copy
        # the built-in nodes are forked from one interpreter that imported their code
        # once (cluster/spawner.py); an outside leg is its own program
        built_in = {k: b.fileno() for k, (_, b) in enumerate(pairs) if k not in outside}
        if built_in:
            report_r, report_w = os.pipe()
            try:
                spawner = Spawner(subprocess.Popen(
                    _python() + ["mrowa.cluster.spawner", *cfg, "--report-fd", str(report_w),
                                 "--link-fds", ",".join(f"{'master' if k == 0 else k}={fd}"
                                                        for k, fd in built_in.items())],
                    pass_fds=[config, report_w, *built_in.values()], start_new_session=True,
                    env=env), report_r, opts.startup_deadline_s)
            except BaseException:
                os.close(report_r)
                raise
            finally:
                os.close(report_w)
            helpers.append(spawner)
        for k, (_, b) in enumerate(pairs):
            procs.append(outside[k].start(config, env) if k in outside else
                         SpawnedNode(spawner, NODE_NAMES[k + 1]))
            b.close()
        if not outside:                   # an outside leg may open it by its /proc path
            os.close(config)
            config = None
        if on_start is not None:
            on_start(procs)
        try:
            first_frame, result_text = _watch(world, bar, RESULT_PREFIX, opts, on_truth)
        except NodeFailed as e:          # the world itself stopped answering
            bar.close()
            exits = _reap(procs, force=True, grace_s=0.0) + _reap_helpers(helpers)
            return RunOutcome(liveness.failed_result(opts, [str(e)], ["world"]), exits,
                              time.monotonic() - t_wall0, None)
        bar.close()
        result = json.loads(result_text) if result_text is not None else None
        # a node the world found hung may be stopped: it takes no SHUTDOWN
        hung = set(result.get("unresponsive", ())) if result else set()
        for name, p in zip(NODE_NAMES, procs):
            if name in hung and p.poll() is None:
                p.kill()
        exits = _reap(procs) + _reap_helpers(helpers)
        if result is None:
            raise CheckFailed("the world ended without a result: "
                              + "; ".join(e.describe() for e in exits if e.returncode))
        return RunOutcome(result, exits, time.monotonic() - t_wall0,
                          first_frame - t_wall0 if first_frame is not None else None)
    except BaseException:
        bar.close()
        _reap(procs, force=True)
        _reap_helpers(helpers, force=True)
        raise
    finally:
        for a, b in pairs:
            a.close()
            b.close()
        for o in outside.values():
            o.close()
        if config is not None:
            os.close(config)


def _watch(world: subprocess.Popen, bar: Progress, result_prefix: str, opts: RunOptions,
           on_truth=None) -> tuple[float | None, str | None]:
    """Follow the world's lines until its stdout closes (it exited): progress, the first
    SPI frame, the truth lines (handed to `on_truth`) and the result. Returns (the
    monotonic time of the first frame, the result's JSON).

    The world is held to a deadline as it holds the nodes (cluster/liveness.py), one
    grace longer than its own, so a node it waits for is named by the world: its first
    line within the start-up deadline, then each within twice the grace past the
    slowest gap seen; once its loop has ended ("finishing": the books, the plots) it
    has the start-up deadline again. A world that misses it is a NodeFailed."""
    from mrowa.host.truth import TAG, parse_line
    sel = selectors.DefaultSelector()
    sel.register(world.stdout, selectors.EVENT_READ)
    buf = b""
    first_frame = None
    result = None
    prefix = result_prefix.encode()
    t_ns = 0
    phase = "start"                       # "run" from the first frame, then "finishing"
    slowest = 0.0
    last = time.monotonic()
    while True:
        limit = {"start": opts.startup_deadline_s + 2 * opts.deadline_s,
                 "run": 2 * opts.deadline_s + slowest}.get(phase, opts.startup_deadline_s)
        ready = sel.select(timeout=max(0.0, last + limit - time.monotonic()))
        now = time.monotonic()
        if not ready:
            raise NodeFailed.stopped("the world", t_ns, limit)
        if phase == "run":
            slowest = max(slowest, now - last)
        last = now
        for _key, _ in ready:
            chunk = os.read(world.stdout.fileno(), 1 << 16)
            if not chunk:
                sel.unregister(world.stdout)
                _wait(world)
                return first_frame, result
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for line in lines:
                if line.startswith(prefix):
                    result = line[len(prefix):].decode()
                    continue
                parts = line.split()
                if len(parts) == 3 and parts[0] == b"progress":
                    t_ns = int(parts[1])
                    bar.update(t_ns, int(parts[2]))
                elif parts == [b"finishing"]:
                    phase = "finishing"
                elif parts == [b"first-frame"] and first_frame is None:
                    first_frame = time.monotonic()
                    phase = "run"
                elif parts[:1] == [TAG] and on_truth is not None:
                    truth = parse_line(line)
                    if truth is not None:
                        on_truth(truth)


class Spawner:
    """The node spawner's process (cluster/spawner.py) and what its report has said so
    far: each node's pid when it was forked, then its exit code and CPU time."""

    def __init__(self, proc: subprocess.Popen, report_fd: int, startup_s: float):
        self.proc, self.fd, self.startup_s = proc, report_fd, startup_s
        self.pids: dict[str, int] = {}
        self.exits: dict[int, tuple[int, float]] = {}
        self.closed = False
        self.own_cpu_s: float | None = None      # its own, without the nodes it reaped
        self.reap_by: float | None = None        # one deadline for all its nodes' last waits
        self._buf = b""

    def _pump(self, timeout: float | None) -> bool:
        """Read what the report has (waiting up to `timeout`); False if nothing came."""
        if self.closed:
            return False
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return False
        chunk = os.read(self.fd, 1 << 12)
        if not chunk:
            self.closed = True
            os.close(self.fd)
            return True
        *lines, self._buf = (self._buf + chunk).split(b"\n")
        for line in lines:
            f = line.decode().split(" ")
            if f[0] == "spawned" and len(f) >= 3:
                self.pids[" ".join(f[1:-1])] = int(f[-1])
            elif f[0] == "exit" and len(f) == 4:
                self.exits[int(f[1])] = (int(f[2]), float(f[3]))
            elif f[0] == "done" and len(f) == 2:
                self.own_cpu_s = float(f[1])
        return True

    def stopped(self) -> bool:
        """The spawner is stopped (kill -STOP, a debugger): it reports nothing until it
        runs again, so nothing is waited for from it."""
        fields = liveness.proc_stat(self.proc.pid)
        return bool(fields) and fields[0] in ("T", "t")

    def until(self, done, timeout: float | None) -> bool:
        """Read the report until done() holds, it closed, or `timeout` passed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not done():
            if self.closed or (timeout != 0.0 and self.stopped()):
                return False
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not self._pump(left) and left == 0.0:
                return False
        return True

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            os.close(self.fd)


REAP_WAIT_S = 10.0           # the longest the launcher waits for its forked nodes' last exits


class SpawnedNode:
    """A node the spawner forked, as the launcher handles a process it started itself
    (a subprocess.Popen's pid, poll, wait, terminate, kill and returncode): its exit and
    CPU time come from the spawner's report, its signals go to its pid."""

    stdout = None

    def __init__(self, spawner: Spawner, name: str):
        self.spawner, self.name = spawner, name
        self.returncode: int | None = None

    @property
    def pid(self) -> int:
        """0 if the spawner never forked it (it failed first)."""
        sp = self.spawner
        sp.until(lambda: self.name in sp.pids, sp.startup_s)
        return sp.pids.get(self.name, 0)

    def wait_for(self, timeout: float | None) -> bool:
        """Its exit (True), or False if it still runs when `timeout` runs out. Never
        forever: the spawner that reaps it may be stopped or gone, and the launcher must
        still end. "No timeout" shares one REAP_WAIT_S among all the spawner's nodes, and
        a spawner that is stopped, or gone without a word of the node, ends the wait: the
        node is killed outright (if it is there at all) and booked so."""
        if self.returncode is not None:
            return True
        pid, sp = self.pid, self.spawner
        if timeout is None:
            sp.reap_by = sp.reap_by or time.monotonic() + REAP_WAIT_S
            timeout = max(0.0, sp.reap_by - time.monotonic())
            final = True
        else:
            final = False
        if pid:
            sp.until(lambda: pid in sp.exits, timeout)
        if pid in sp.exits:
            self.returncode, _CPU[pid] = sp.exits[pid]
        elif sp.closed or not pid or (final and (sp.stopped() or timeout == 0.0)):
            if pid:
                _signal_pid(pid, signal.SIGKILL)
            self.returncode = -signal.SIGKILL if pid else 1
        return self.returncode is not None

    def poll(self) -> int | None:
        self.wait_for(0.0)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            _signal_pid(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def _signal_pid(pid: int, sig: int) -> None:
    if pid > 0:                            # never 0 or -1: a process group, everything
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def _reap_helpers(helpers: list[Spawner], force: bool = False) -> list[NodeExit]:
    """The spawner ends once it has reaped its nodes (or is ended); its exit, and the
    CPU its one start-up took for all the nodes it forked."""
    exits = []
    for sp in helpers:
        if force and sp.proc.poll() is None:
            sp.proc.terminate()
        if not _wait(sp.proc, 5.0):
            sp.proc.kill()
            _wait(sp.proc, None)
        sp.until(lambda: sp.own_cpu_s is not None, 0.0)
        sp.close()
        # wait4's figure holds the nodes it reaped too: the nodes' are booked as theirs
        whole = _CPU.pop(sp.proc.pid, 0.0)
        cpu = sp.own_cpu_s if sp.own_cpu_s is not None else max(
            0.0, whole - sum(c for _code, c in sp.exits.values()))
        exits.append(NodeExit("spawner", sp.proc.pid, sp.proc.returncode, cpu))
    return exits


def _reap(procs: list[subprocess.Popen], force: bool = False, grace_s: float = 5.0) -> list[NodeExit]:
    """Wait for every process; terminate then kill whatever does not end in time."""
    if force:
        for p in procs:
            if p.poll() is None:
                p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        if not _wait(p, max(0.0, deadline - time.monotonic())):
            p.terminate()
            if not _wait(p, 1.0):
                p.kill()
                _wait(p, None)
    for p in procs:
        if p.stdout is not None:
            p.stdout.close()
    return [NodeExit(name, p.pid, p.returncode, _CPU.pop(p.pid, 0.0))
            for name, p in zip(NODE_NAMES, procs)]


_CPU: dict[int, float] = {}        # pid -> CPU seconds, from wait4's resource usage


def _wait(p, timeout: float | None = None) -> bool:
    """Reap `p` with wait4, keeping its CPU time; False if it is still running when
    `timeout` runs out. A forked node's comes from the spawner's report."""
    if p.returncode is not None:
        return True
    if isinstance(p, SpawnedNode):
        return p.wait_for(timeout)
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        try:
            pid, status, usage = os.wait4(p.pid, 0 if deadline is None else os.WNOHANG)
        except ChildProcessError:
            p.wait()
            return True
        if pid == p.pid:
            _CPU[p.pid] = usage.ru_utime + usage.ru_stime
            p.returncode = os.waitstatus_to_exitcode(status)
            return True
        if deadline is not None and time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
