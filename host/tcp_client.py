"""The host PC's serial port to the robot when the robot is another process: a TCP
client of the world's Bluetooth bridge (host/tcp_bridge.py) on 127.0.0.1, pumping bytes
between the socket and an endpoint with receive/transmit (host/dashboard/feed.LiveHost)."""

from __future__ import annotations

import select
import socket
import threading
import time


def pump(addr: tuple[str, int], endpoint, stop: threading.Event, poll_s: float = 0.02,
         sock: socket.socket | None = None) -> None:
    """Trade bytes between the robot's link at `addr` and `endpoint` until the link
    closes or `stop` is set; `sock`: a connection already made to it (then used, and
    closed at the end)."""
    if addr[0] not in ("127.0.0.1", "localhost"):
        raise ValueError("the host link connects to 127.0.0.1 only")
    if sock is None:
        sock = socket.create_connection(addr, timeout=10)
    sock.setblocking(False)
    t0 = time.monotonic()
    try:
        while not stop.is_set():
            now_ns = int((time.monotonic() - t0) * 1e9)   # paces the host's heartbeats only
            r, _w, _x = select.select([sock], [], [], poll_s)
            if r:
                data = sock.recv(4096)
                if not data:
                    return
                endpoint.receive(now_ns, data)
            out = endpoint.transmit(now_ns)
            if out:
                sock.sendall(out)
    finally:
        sock.close()
