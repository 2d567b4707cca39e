"""The world process: the virtual clock, the SPI wire with its fault chain, ledger and
traces, the UART and the MuJoCo physics (mrowa/cluster/worldloop.py). It advances the
master and the six legs over the node link (docs/node-link.md) and prints the run's
result as its last line of stdout.

    python -m mrowa.cluster.world_node --config-fd N --link-fds A,B,C,D,E,F,G

The launcher passes the run options as an anonymous memory file and the world's end of
a connected socket pair per node, the master's first, then legs 1..6 (nothing on disk);
each node's HELLO must say the same.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time

from mrowa.bus import nodelink
from mrowa.cluster import liveness
from mrowa.cluster.liveness import NodeFailed
from mrowa.cluster.options import RunOptions
from mrowa.cluster.worldloop import lockstep
from mrowa.errors import InputError

RESULT_PREFIX = "result "


def greet(links: list[socket.socket], startup_s: float,
          started: float) -> tuple[socket.socket, dict[int, tuple[socket.socket, int]], int]:
    """Each node's HELLO on its link, links in the launcher's order (the master, then
    legs 1..6), all by `startup_s` after `started` (monotonic). A leg whose link closes
    before its HELLO (killed during start-up) is a dead leg from the start, pid 0, its
    link closed; the run goes on without it, as it would later. A master that does so,
    and any node still silent at the deadline, is a NodeFailed: no run. Returns the
    master's link, the legs' links and pids, and the master's pid."""
    legs: dict[int, tuple[socket.socket, int]] = {}
    master, master_pid = None, 0
    for k, conn in enumerate(links):
        name = "master" if k == 0 else f"leg {k}"
        try:
            if conn.getsockopt(socket.SOL_SOCKET, socket.SO_ACCEPTCONN):
                conn = links[k] = _accept(conn, started + startup_s - time.monotonic())
            conn.settimeout(max(1e-3, started + startup_s - time.monotonic()))
            data = liveness.recv_message(conn)
        except TimeoutError:
            raise NodeFailed.no_hello(name, startup_s) from None
        except OSError:
            data = b""
        conn.settimeout(None)
        if not data:
            if k == 0:
                raise NodeFailed.closed("master", None)
            conn.close()                   # a late HELLO would be taken for its DONE
            legs[k] = (conn, 0)
            continue
        hello = nodelink.unpack_hello(data)
        want = (nodelink.KIND_MASTER, 0) if k == 0 else (nodelink.KIND_LEG, k)
        if (hello.kind, hello.leg) != want:
            raise nodelink.LinkError(f"link {k}: unexpected HELLO {hello}")
        if k == 0:
            master, master_pid = conn, hello.pid
        else:
            legs[k] = (conn, hello.pid)
    if master is None or len(legs) != 6:
        raise nodelink.LinkError(f"expected the master and six legs on {len(links)} links")
    return master, legs, master_pid


def process_cpu_s(pid: int) -> float | None:
    """A process's CPU time so far (user + system), from procfs: its scheduler's
    nanoseconds on a CPU, else its clock ticks; None if it cannot be read."""
    try:
        with open(f"/proc/{pid}/schedstat") as f:
            return int(f.read().split()[0]) * 1e-9
    except (OSError, ValueError, IndexError):
        pass
    fields = liveness.proc_stat(pid)
    try:
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (TypeError, ValueError, IndexError):
        return None


def _accept(listener: socket.socket, timeout_s: float) -> socket.socket:
    """An outside leg's link (launcher.OutsideLeg): its one connection, and the socket's
    name removed at once (nothing of the run stays on disk)."""
    listener.settimeout(max(1e-3, timeout_s))
    try:
        conn, _ = listener.accept()
    finally:
        try:
            os.unlink(listener.getsockname())
        except OSError:
            pass
        listener.close()
    return conn


def run(opts: RunOptions, links: list[socket.socket], progress, truth=None,
        started: float | None = None) -> dict:
    try:
        master, legs, master_pid = greet(links, opts.startup_deadline_s,
                                         time.monotonic() if started is None else started)
    except NodeFailed as e:
        for conn in links:
            conn.close()                   # the nodes that did say HELLO end with their link
        return liveness.failed_result(opts, [str(e)], [e.node] if e.hung else [])
    # a node says HELLO once it is set up and then waits for WELCOME: its CPU now is its
    # start-up's, and the rest of its CPU is the run's (the summary's nodes' loop_cpu_s)
    pids = {"master": master_pid, **{f"leg {k}": pid for k, (_c, pid) in legs.items() if pid}}
    startup = {name: process_cpu_s(pid) for name, pid in pids.items()}
    result = lockstep(opts, master, legs, progress, watch_parent=True, truth=truth)
    result["startup_cpu_s"] = {name: cpu for name, cpu in startup.items() if cpu is not None}
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mrowa.cluster.world_node")
    p.add_argument("--config-fd", type=int, required=True)
    p.add_argument("--link-fds", required=True, help="comma-separated descriptors, one a node")
    args = p.parse_args(argv)
    started = time.monotonic()
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the launcher owns Ctrl-C
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(3))
    links = [socket.socket(fileno=int(fd)) for fd in args.link_fds.split(",")]

    def progress(t_ns: int, total_ns: int) -> None:
        sys.stdout.write(f"progress {t_ns} {total_ns}\n")
        sys.stdout.flush()

    def line(text: str) -> None:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()

    progress.line = line

    try:
        opts = RunOptions.read_fd(args.config_fd)
        truth = None
        if opts.host_port is not None:            # a dashboard watches: the truth for it
            from mrowa.host.truth import Truth, format_line
            truth = lambda gt: line(format_line(Truth.of(gt)))   # noqa: E731
        result = run(opts, links, progress, truth, started)
    except InputError as e:
        print(f"world: {e}", file=sys.stderr)
        return 2
    except nodelink.LinkError as e:                # the master's (a leg's ends the leg)
        print(f"world: link error: {e}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # the launcher is gone (its end of our stdout closed); lockstep's `finally` has
        # told the nodes to shut down. Quiet the interpreter's last flush of stdout.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    try:
        line(RESULT_PREFIX + json.dumps(result, sort_keys=True))
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
