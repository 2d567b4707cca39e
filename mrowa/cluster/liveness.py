"""Liveness: every node is held to a deadline in wall time (docs/cluster.md, "When a
node stops answering").

Virtual time is the run's; wall time only says whether a node is still there. In the
run, a node must answer each ADVANCE within `grace_s` past the slowest answer seen so
far (so a loaded machine that slows every node alike trips nothing); at start-up, every
node must say HELLO within `startup_s` of the world's start. A node that misses its
deadline is named, with the virtual time at which it stopped answering; the run ends
there with the failure in its `problems`, and the launcher kills the node outright (a
stopped process takes no SHUTDOWN). A leg that dies is a dead leg (the robot halts);
the master that dies ends the run the same way.
"""

from __future__ import annotations

import socket
import time

from mrowa.bus import nodelink

DEFAULT_GRACE_S = 5.0        # past the slowest answer seen
DEFAULT_STARTUP_S = 30.0     # every HELLO, from the world's start (imports, MuJoCo's model)
MAX_DEADLINE_S = 3600.0


class NodeFailed(Exception):
    """A node the run cannot go on without: `node` ("master", "leg 3") missed its
    deadline (`hung`: its process may still be there, stopped), or, for the master,
    closed its link."""

    def __init__(self, node: str, message: str, hung: bool):
        super().__init__(message)
        self.node, self.hung = node, hung

    @classmethod
    def stopped(cls, node: str, t_ns: int, waited_s: float) -> "NodeFailed":
        return cls(node, f"{node} stopped answering at t = {t_ns / 1e9:.3f} s "
                         f"(nothing in {waited_s:.1f} s of wall time)", hung=True)

    @classmethod
    def no_hello(cls, node: str, waited_s: float) -> "NodeFailed":
        return cls(node, f"{node} said no HELLO within {waited_s:.1f} s of start-up", hung=True)

    @classmethod
    def closed(cls, node: str, t_ns: int | None) -> "NodeFailed":
        when = "before its HELLO" if t_ns is None else f"at t = {t_ns / 1e9:.3f} s"
        return cls(node, f"{node} died: its link closed {when}", hung=False)


def recv_message(sock) -> bytes:
    """One whole message from a SEQPACKET link (b"" when it closed); a message longer
    than nodelink.MAX_MESSAGE is a LinkError, never silently truncated. In-process
    links (cluster/inprocess) have only recv()."""
    recvmsg = getattr(sock, "recvmsg", None)
    if recvmsg is None:
        return sock.recv(nodelink.MAX_MESSAGE)
    data, _anc, flags, _addr = recvmsg(nodelink.MAX_MESSAGE)
    if flags & socket.MSG_TRUNC:
        raise nodelink.LinkError(f"a message over {nodelink.MAX_MESSAGE} bytes")
    return data


class Deadline:
    """The run's deadline on every answer."""

    def __init__(self, grace_s: float = DEFAULT_GRACE_S):
        self.grace_s = grace_s
        self.slowest_s = 0.0

    @property
    def limit_s(self) -> float:
        return self.grace_s + self.slowest_s

    def recv(self, link, node: str, t_ns: int) -> bytes:
        """`node`'s next message on `link` (b"" when the link closed), or NodeStopped at
        virtual time t_ns if none comes in time. Any other OSError propagates."""
        settimeout = getattr(link, "settimeout", None)
        if settimeout is None:                 # in-process: it has answered already
            return recv_message(link)
        limit = self.limit_s
        if link.gettimeout() != limit:
            settimeout(limit)
        start = time.perf_counter()
        try:
            data = recv_message(link)
        except TimeoutError:
            raise NodeFailed.stopped(node, t_ns, limit) from None
        waited = time.perf_counter() - start
        if waited > self.slowest_s:
            self.slowest_s = waited
        return data


def failed_result(opts, problems: list[str], unresponsive: list[str]) -> dict:
    """The summary of a run that never got going, or whose world stopped answering:
    what is known without the world's books (the fields every summary has, empty)."""
    sc = opts.scenario()
    return {"scenario": sc.name, "seed": opts.seed if opts.seed is not None else sc.seed,
            "crc": opts.crc or sc.bus.crc, "ber": opts.ber or 0.0, "sim_s": 0.0,
            "world_wall_s": 0.0, "problems": list(problems), "unresponsive": list(unresponsive),
            "dead_legs": [], "files": {}, "digest": None}


def proc_stat(pid: int) -> list[str] | None:
    """/proc/PID/stat's fields after the command name (the state first: "T" stopped), or
    None if it cannot be read (the process is gone, or there is no procfs)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
