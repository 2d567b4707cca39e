"""The Bluetooth serial module for live use: a TCP server on 127.0.0.1 that stands at
the far end of the world's UART wire (bus/uart.py). One host client at a time; bytes it
sends go to the master, bytes the master sends go to it. Wall-clock timing enters here,
so a run with a TCP host is interactive, not reproducible; scripted sessions
(host/session.py) are what make mapping runs deterministic.

    bridge = TcpBridge(port=0)          # 0: an ephemeral port, see bridge.port
    wire = UartWire(bridge, baud)       # in the world; exchange() once per quantum
"""

from __future__ import annotations

import socket


READ_MAX = 4096


class TcpBridge:
    def __init__(self, port: int = 0, host: str = "127.0.0.1"):
        if host not in ("127.0.0.1", "localhost"):
            raise ValueError("the host link listens on 127.0.0.1 only")
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", port))
        self.server.listen(1)
        self.server.setblocking(False)
        self.port = self.server.getsockname()[1]
        self.client: socket.socket | None = None
        self.lost_to_host = 0            # bytes a slow or absent client could not take
        self.clients = 0

    def _accept(self) -> None:
        if self.client is not None:
            return
        try:
            conn, _addr = self.server.accept()
        except (BlockingIOError, InterruptedError):
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = conn
        self.clients += 1

    def _drop_client(self) -> None:
        if self.client is not None:
            self.client.close()
        self.client = None

    def receive(self, t_ns: int, data: bytes) -> None:
        self._accept()
        if not data:
            return
        if self.client is None:
            self.lost_to_host += len(data)   # nobody listening: the radio sends into air
            return
        try:
            n = self.client.send(data)
            self.lost_to_host += len(data) - n
        except BlockingIOError:
            self.lost_to_host += len(data)
        except OSError:
            self._drop_client()

    def transmit(self, t_ns: int) -> bytes:
        """What the host sent since the last quantum, at most READ_MAX bytes: more than
        the line carries in a quantum at any baud (300 bytes a millisecond at 3 Mbaud)
        and than the module's buffer holds, so nothing the line could take is held
        back, and a host sending flat out is slowed by TCP's own flow control instead
        of holding the world in this loop."""
        self._accept()
        if self.client is None:
            return b""
        try:
            chunk = self.client.recv(READ_MAX)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            self._drop_client()
            return b""
        if not chunk:                        # the host hung up; another may connect
            self._drop_client()
        return chunk

    def close(self) -> None:
        self._drop_client()
        self.server.close()
