"""The node under test: a program started from a COMMAND line that connects to the
harness's SOCK_SEQPACKET socket and speaks the node link (docs/node-link.md).

The COMMAND contract (docs/conformance.md): the command is split with shlex (never a
shell); in every argument the placeholders {socket}, {leg} and {config} are replaced by
the socket path, the leg number and the run-options file; the same three values are in
the environment as MROWA_SOCKET, MROWA_LEG and MROWA_CONFIG.
"""

from __future__ import annotations

import os
import shlex
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mrowa.bus import nodelink
from mrowa.errors import InputError

DEFAULT_COMMAND = (f"{shlex.quote(sys.executable)} -m mrowa.cluster.leg_node "
                   "--config {config} --socket {socket} --leg {leg}")
CONNECT_TIMEOUT_S = 20.0
ANSWER_TIMEOUT_S = 10.0
PLACEHOLDERS = ("socket", "leg", "config")


def _has_fileno(stream) -> bool:
    try:
        stream.fileno()
        return True
    except (AttributeError, OSError, ValueError):
        return False


class NodeGone(RuntimeError):
    """The node closed its link, crashed, or did not answer in time."""


def command_argv(command: str, values: dict[str, str], argument: str = "--node") -> list[str]:
    """shlex-split COMMAND and substitute the placeholders argument by argument
    (`argument`: the option that gave COMMAND, for the error)."""
    try:
        argv = shlex.split(command)
    except ValueError as e:
        raise InputError(f"argument {argument}: {e}") from None
    if not argv:
        raise InputError(f"argument {argument}: empty command")
    out = []
    for a in argv:
        for k in PLACEHOLDERS:
            a = a.replace("{" + k + "}", values[k])
        out.append(a)
    return out


class NodeUnderTest:
    """One started node process and its link. `advance(msg)` sends ADVANCE_LEG and
    returns the DONE_LEG; any trouble on the link raises NodeGone."""

    def __init__(self, command: str, leg: int, config: Path, quantum_ns: int,
                 frame_len: int, workdir: Path):
        self.leg = leg
        self.quantum_ns = quantum_ns
        self._dir = tempfile.mkdtemp(prefix="node-", dir=workdir)
        path = os.path.join(self._dir, "link.sock")
        values = {"socket": path, "leg": str(leg), "config": str(config)}
        argv = command_argv(command, values)
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        listener.bind(path)
        listener.listen(1)
        env = dict(os.environ, MROWA_SOCKET=path, MROWA_LEG=str(leg), MROWA_CONFIG=str(config))
        env.setdefault("OPENBLAS_NUM_THREADS", "1")     # as mrowa run's nodes (launcher.py)
        try:
            # the node's stdout goes to our stderr: stdout carries the report (--json)
            self.proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                         stdout=sys.stderr.fileno() if _has_fileno(sys.stderr)
                                         else subprocess.DEVNULL)
        except OSError as e:
            listener.close()
            raise InputError(f"argument --node: cannot start {argv[0]!r}: {e}") from None
        try:
            self.sock = self._accept(listener)
        finally:
            listener.close()
        self.sock.settimeout(ANSWER_TIMEOUT_S)
        try:
            hello = nodelink.unpack_hello(self._recv())
        except nodelink.LinkError as e:
            self.close()
            raise NodeGone(f"bad HELLO: {e}") from None
        self.hello = hello
        if hello.kind != nodelink.KIND_LEG or hello.leg != leg:
            self.close()
            raise NodeGone(f"HELLO says kind {hello.kind} leg {hello.leg}, expected a leg {leg}")
        if hello.frame_len != frame_len:
            self.close()
            raise NodeGone(f"HELLO says frame length {hello.frame_len}, the protocol's is {frame_len}")
        self.sock.send(nodelink.pack_welcome(quantum_ns, 0))

    def _accept(self, listener: socket.socket) -> socket.socket:
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        listener.settimeout(0.05)
        while True:
            try:
                conn, _ = listener.accept()
                return conn
            except socket.timeout:
                pass
            code = self.proc.poll()
            if code is not None:
                raise NodeGone(f"the node exited with code {code} before connecting")
            if time.monotonic() > deadline:
                self._kill()
                raise NodeGone(f"the node did not connect within {CONNECT_TIMEOUT_S:.0f} s")

    def _recv(self) -> bytes:
        try:
            data = self.sock.recv(nodelink.MAX_MESSAGE)
        except socket.timeout:
            raise NodeGone(f"no answer within {ANSWER_TIMEOUT_S:.0f} s") from None
        except OSError as e:
            raise NodeGone(f"link error: {e}") from None
        if not data:
            raise NodeGone("the node closed its link")
        return data

    def advance(self, a: nodelink.AdvanceLeg) -> nodelink.DoneLeg:
        return self._trade(nodelink.pack_advance_leg(a), nodelink.unpack_done_leg, "DONE_LEG",
                           len(a.frames))

    def advance_window(self, a: nodelink.AdvanceLegWindow) -> nodelink.DoneLegWindow:
        """Windowed coupling: ADVANCE_LEG_WINDOW out, DONE_LEG_WINDOW back."""
        return self._trade(nodelink.pack_advance_leg_window(a), nodelink.unpack_done_leg_window,
                           "DONE_LEG_WINDOW", len(a.frames))

    def _trade(self, msg: bytes, unpack, name: str, frames: int):
        """One ADVANCE out, its DONE back: a verdict for each of its frames."""
        try:
            self.sock.send(msg)
        except OSError as e:
            raise NodeGone(f"link error: {e}") from None
        try:
            d = unpack(self._recv())
        except nodelink.LinkError as e:
            raise NodeGone(f"bad {name}: {e}") from None
        if len(d.verdicts) != frames:
            raise NodeGone(f"{name} has {len(d.verdicts)} verdicts for {frames} frames")
        return d

    def _kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()          # our own child, by its handle
        self.proc.wait()

    def close(self) -> None:
        """SHUTDOWN, then wait briefly for the node to exit (kill it if it lingers)."""
        try:
            self.sock.send(nodelink.pack_shutdown(0))
        except OSError:
            pass
        try:
            self.sock.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self._kill()


class LocalNode:
    """The built-in leg node called in this process through the same messages: for the
    harness's own tests and quick checks, never for judging a user's node."""

    def __init__(self, leg: int, opts, quantum_ns: int):
        from mrowa.cluster.leg_node import LegProcess
        self.proc = LegProcess(leg, opts)
        self.proc.on_welcome(quantum_ns, 0)
        self.hello = nodelink.Hello(nodelink.KIND_LEG, leg, self.proc.frame_len, os.getpid())

    def advance(self, a: nodelink.AdvanceLeg) -> nodelink.DoneLeg:
        return nodelink.unpack_done_leg(self.proc.on_advance(nodelink.pack_advance_leg(a)))

    def advance_window(self, a: nodelink.AdvanceLegWindow) -> nodelink.DoneLegWindow:
        return nodelink.unpack_done_leg_window(
            self.proc.on_advance(nodelink.pack_advance_leg_window(a)))

    def close(self) -> None:
        pass
