"""What every node process shares: its link to the world (a socket path to connect to,
or a connected descriptor the launcher passed down), say HELLO, then answer ADVANCE with
DONE until SHUTDOWN (or until the world goes away)."""

from __future__ import annotations

import os
import signal
import socket
import sys
from typing import Callable

from mrowa.bus import nodelink
from mrowa.cluster.liveness import recv_message


def connect(path: str) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    s.connect(path)
    return s


def add_link_arguments(p) -> None:
    """--config PATH | --config-fd N, --socket PATH | --link-fd N."""
    cfg = p.add_mutually_exclusive_group(required=True)
    cfg.add_argument("--config", help="the run options (JSON file)")
    cfg.add_argument("--config-fd", type=int, help="the run options, an inherited descriptor")
    link = p.add_mutually_exclusive_group(required=True)
    link.add_argument("--socket", help="the world's UNIX socket to connect to")
    link.add_argument("--link-fd", type=int, help="a connected SOCK_SEQPACKET descriptor")


def options(args):
    """The run options, checked against run.json's schema: bad ones end the node with
    one line naming the file and key, exit code 2."""
    from mrowa.cluster.options import RunOptions
    from mrowa.errors import InputError
    try:
        return RunOptions.read(args.config) if args.config else RunOptions.read_fd(args.config_fd)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def link(args) -> socket.socket:
    if args.socket:
        return connect(args.socket)
    return socket.socket(fileno=args.link_fd)


def serve(sock: socket.socket, hello: nodelink.Hello, on_welcome: Callable[[int, int], None],
          on_advance: Callable[[bytes], bytes]) -> int:
    """Run one node on its link `sock`: returns the process exit code."""
    # The launcher owns Ctrl-C; a node ends when the world says so or disappears.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # SIGTERM (the launcher's cleanup) ends a node at once, even in the middle of its
    # own exit: it holds no files, and the kernel closes its socket
    signal.signal(signal.SIGTERM, lambda *_: os._exit(0))
    try:
        sock.send(nodelink.pack_hello(hello))
        welcome = recv_message(sock)
        if not welcome:
            return 0
        on_welcome(*nodelink.unpack_welcome(welcome))
        while True:
            msg = recv_message(sock)
            if not msg:
                return 0            # the world closed the link
            kind = nodelink.message_type(msg)
            if kind == nodelink.SHUTDOWN:
                return 0
            sock.send(on_advance(msg))
    except (BrokenPipeError, ConnectionResetError):
        return 0
    except nodelink.LinkError as e:
        # a message this node cannot take: it closes the link (docs/node-link.md), and
        # the world books it dead
        name = "master" if hello.kind == nodelink.KIND_MASTER else f"leg {hello.leg}"
        print(f"{name}: link error: {e}", file=sys.stderr)
        return 1
    finally:
        sock.close()

