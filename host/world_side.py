"""The world process's part of the host link, in one object so world_node.py needs four
lines (docs/host-integration.md): the UART wire, its far end (the scenario's scripted
session, or the Bluetooth bridge on 127.0.0.1 for a live host), and the map built from
the bytes that reach the host, for `mrowa run --out` and the summary.

    host = WorldHost.build(opts, setup)                 # before the loop
    uart_rx = host.exchange(t_end, dm.uart)             # each quantum, after DONE_MASTER
    ... AdvanceMaster(t_end, master_inbox, uart_rx) ...  # in the next ADVANCE
    result.update(host.finish(opts.out_dir))            # after the summary
"""

from __future__ import annotations

from typing import Any

from mrowa.bus.uart import UartFaults, UartWire
from mrowa.firmware.protocol import host_messages as M
from mrowa.host.link import HostClient
from mrowa.host.mapper import HeightMap
from mrowa.host.session import HostSessionConfig, ScriptedHost

CELL_MM = 20.0


class _Tap:
    """The far end plus a listener: every byte delivered to the host is also decoded
    here, so the run's map is what the host could build from the same bytes."""

    def __init__(self, far, hmap: HeightMap):
        self.far = far
        self.map = hmap
        # every touchdown, trusted or not: what the map would be without the pose check
        self.map_all = HeightMap(hmap.cell_mm, hmap.foot_radius_mm, hmap.start)
        self.client = HostClient()

    def receive(self, t_ns: int, data: bytes) -> None:
        for msg in self.client.feed(data):
            if isinstance(msg, M.TouchdownEvent):
                self.map.add_event(msg)
                self.map_all.add(msg.foot_mm)
        self.far.receive(t_ns, data)

    def transmit(self, t_ns: int) -> bytes:
        return self.far.transmit(t_ns)


class WorldHost:
    def __init__(self, far, session: HostSessionConfig, seed: int, terrain, foot_radius_mm: float,
                 start: tuple[float, float, float]):
        self.map = HeightMap(CELL_MM, foot_radius_mm, start)
        self.tap = _Tap(far, self.map)
        self.far = far
        self.terrain = terrain
        self.wire = UartWire(self.tap, session.baud, UartFaults(session.faults, seed))

    @classmethod
    def build(cls, opts, setup=None, far=None) -> "WorldHost":
        sc = setup.scenario if setup is not None else opts.scenario()
        seed = setup.seed if setup is not None else opts.seed_or
        session = sc.host or HostSessionConfig()
        if far is None:
            if opts.host_port is not None:
                from mrowa.host.tcp_bridge import TcpBridge
                far = TcpBridge(opts.host_port)
            else:
                far = ScriptedHost.for_scenario(session, sc)
        p = sc.initial_pose
        return cls(far, session, seed, sc.terrain, sc.model.foot_radius_mm,
                   (p.x_mm, p.y_mm, p.yaw_deg))

    def exchange(self, t_end_ns: int, master_tx: bytes) -> bytes:
        return self.wire.exchange(t_end_ns, master_tx)

    def finish(self, out_dir: str | None) -> dict[str, Any]:
        """Summary keys (map_rmse_mm, map_coverage, ...; `host_link` with the counters)
        and, with out_dir, the map files under `files`."""
        s: dict[str, Any] = dict(self.map.compare(self.terrain))
        c = self.tap.client
        every = self.tap.map_all.compare(self.terrain)
        s["map_rmse_all_touchdowns_mm"] = every["map_rmse_mm"]
        s["map_cells_all_touchdowns"] = every["map_cells"]
        s["host_link"] = {
            "touchdowns_received": len(c.touchdowns),
            "touchdowns_untrusted": self.map.rejected,
            "touchdowns_lost": c.touchdown_gaps,
            "host_rx_dropped": c.rx_dropped,
            "host_rx_dropped_by_reason": {k: v for k, v in c.deframer.dropped.items() if v},
            "master_rx_dropped": c.telemetry.rx_dropped if c.telemetry else None,
            "uart": self.wire.counters(),
        }
        nav = getattr(self.far, "navigator", None)
        if nav is not None:                 # the session's goal_mm (host/navigator.py)
            s["navigation"] = nav.snapshot()
        if hasattr(self.far, "close"):
            self.far.close()
        if out_dir:
            from mrowa.errors import OutputError
            s["files"] = {}
            try:
                self.map.save(out_dir, self.terrain, s["files"])
            except OutputError as e:            # the world's loop reports it
                s["output_error"] = f"{e}: the run's remaining files were not written"
        return s
