"""The world process: the virtual clock, the SPI wire with its fault chain, ledger and
traces, and the MuJoCo physics. It advances the master and the six legs in lockstep
quanta over the node link (docs/node-link.md) and writes the run's result.

    python -m mrowa.cluster.world_node --config run.json --listen-fd N --result result.json
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
from pathlib import Path

from mrowa.bus import nodelink
from mrowa.cluster.options import RunOptions
from mrowa.cluster.worldloop import FRAME_GAP_NS, IMU_GAP_NS, PHASES, lockstep  # noqa: F401
from mrowa.errors import InputError

ACCEPT_TIMEOUT_S = 60.0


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


def run(opts: RunOptions, listener: socket.socket, progress) -> dict:
    master_sock, leg_socks = _accept_nodes(listener)
    listener.close()
    return lockstep(opts, master_sock, leg_socks, progress, watch_parent=True)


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
        result = run(opts, listener, progress)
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
