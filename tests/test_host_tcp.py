"""The live TCP path: the world's Bluetooth bridge on 127.0.0.1 and the host's client,
bytes both ways through a UART wire."""

import select
import threading
import time

from mrowa.bus.uart import UartWire
from mrowa.firmware.protocol import host_frames as HF
from mrowa.firmware.protocol import host_messages as M
from mrowa.host.link import HostClient
from mrowa.host.tcp_bridge import TcpBridge
from mrowa.host.tcp_client import pump

HANG_S = 120              # a hang guard, not a bound


class Recorder(HostClient):
    def receive(self, t_ns, data):
        self.feed(data)

    def transmit(self, t_ns):
        return self.take()


def test_bridge_and_client_carry_frames_both_ways():
    bridge = TcpBridge(0)
    assert bridge.server.getsockname()[0] == "127.0.0.1"
    wire = UartWire(bridge)
    host = Recorder()
    host.send(M.HostCommand(M.WALK, distance_mm=120.0))
    stop = threading.Event()
    th = threading.Thread(target=pump, args=(("127.0.0.1", bridge.port), host, stop), daemon=True)
    th.start()
    master = HF.Deframer()
    got = []
    tel = HF.encode(M.TOUCHDOWN, 0, M.pack_touchdown(M.TouchdownEvent(5, 2, True, (1.0, 2.0, 9.5), 0)))
    # the client's connection first (what the world sends before it goes into the air)
    ready, _, _ = select.select([bridge.server], [], [], HANG_S)
    assert ready, f"the host client did not connect to the bridge within {HANG_S} s"
    # then quanta of virtual time until both ends have their frame; the pause is the
    # client's turn (it runs in a thread), the condition decides, the deadline is a hang guard
    deadline = time.monotonic() + HANG_S
    t = 0
    while not (got and host.touchdowns):
        assert time.monotonic() < deadline, (f"after {HANG_S} s the master has {len(got)} frames, "
                                             f"the host {len(host.touchdowns)} touchdowns")
        t += 1_000_000
        got += master.feed(wire.exchange(t, tel if t % 50_000_000 == 0 else b""))
        time.sleep(0.001)
    stop.set()
    th.join(timeout=HANG_S)
    assert not th.is_alive(), "the host client's pump did not stop"
    bridge.close()
    assert [M.unpack_command(f.kind, f.body) for f in got] == [M.HostCommand(M.WALK, distance_mm=120.0)]
    assert host.touchdowns[0].foot_mm == (1.0, 2.0, 9.5) and host.rx_dropped == 0
