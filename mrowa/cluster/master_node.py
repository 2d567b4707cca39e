"""The master process: the central unit's firmware (firmware/master/central.py) on the
node link. `python -m mrowa.cluster.master_node --config run.json --socket PATH` (or --config-fd /
--link-fd: descriptors the launcher passes down)"""

from __future__ import annotations

import argparse
import os
import sys

from mrowa.bus import nodelink
from mrowa.cluster import noderuntime, runsetup
from mrowa.cluster.options import RunOptions
from mrowa.firmware.master import walk
from mrowa.firmware.master.central import CentralUnit, MasterSettings
from mrowa.firmware.master.host_link import HostLink
from mrowa.firmware.protocol.host_messages import MasterState


def build(opts: RunOptions) -> CentralUnit:
    setup = runsetup.build(opts)
    sc = setup.scenario
    planner = walk.WalkPlanner(sc.geometry.legs, sc.gait.timing, sc.commands, sc.master.limits)
    settings = MasterSettings(gait_tick_ns=sc.master.gait_tick_ns, k_ticks=sc.master.k_ticks,
                              watchdog_ms=sc.master.watchdog_ms, kp=sc.master.kp, kd=sc.master.kd,
                              turn_kp=sc.master.turn_kp, turn_kd=sc.master.turn_kd,
                              imu_fitted=sc.master.imu, levelling=sc.master.levelling)
    return CentralUnit(planner, setup.codec, settings)


def host_link(opts: RunOptions) -> tuple[HostLink, bool]:
    """The master's end of the host link, and whether a host is attached (the scenario's
    [host] session or a live host port): then the master is never done, for more
    commands may come, and the run lasts its duration."""
    sc = opts.scenario()
    return (HostLink(sc.geometry.legs, sc.model.foot_radius_mm),
            sc.host is not None or opts.host_port is not None)


class MasterNode:
    """Node-link adapter: ADVANCE_MASTER in, DONE_MASTER out. The host link's UART bytes
    ride in both (docs/node-link.md); its tick runs after each quantum with a gait tick,
    with that tick's time, so a host command reaches the planner at the next tick."""

    def __init__(self, unit: CentralUnit, link: HostLink | None = None, interactive: bool = False):
        self.unit = unit
        self.t_ns = 0
        self.link = link
        self.interactive = interactive
        self.miso_bad = {leg: 0 for leg in range(1, 7)}

    def on_welcome(self, quantum_ns: int, t0_ns: int) -> None:
        self.t_ns = t0_ns

    def on_advance(self, msg: bytes) -> bytes:
        a = nodelink.unpack_advance_master(msg)
        u = self.unit
        link = self.link
        if link is not None and a.uart:
            link.on_rx(a.uart)
        verdicts = u.on_frames(a.frames)
        for (_t, cs, _f), ok in zip(a.frames, verdicts):
            if not ok and 0 <= cs < 6:           # the legs' (the IMU's: docs/imu.md)
                self.miso_bad[cs + 1] += 1
        ticks = u.ticks
        transfers = u.advance(self.t_ns, a.t_end_ns)
        self.t_ns = a.t_end_ns
        state, tx = u.state, b""
        if link is not None:
            if u.ticks != ticks:
                link.tick(u.next_tick_ns - u.settings.gait_tick_ns, u.state, u.last_status,
                          u.planner, self.miso_bad, u.attitude_rpy())
            tx = link.take_tx()
            if self.interactive and state == MasterState.DONE:
                state = MasterState.STANDING
        return nodelink.pack_done_master(nodelink.DoneMaster(
            state, u.failed_leg, u.planner.commanded_mm_rad, verdicts, transfers,
            u.next_tick_ns, tx, u.attitude_rpy(), u.halt_cause))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mrowa.cluster.master_node")
    noderuntime.add_link_arguments(p)
    args = p.parse_args(argv)
    opts = noderuntime.options(args)
    node = MasterNode(build(opts), *host_link(opts))
    hello = nodelink.Hello(nodelink.KIND_MASTER, 0, 0, os.getpid())
    return noderuntime.serve(noderuntime.link(args), hello, node.on_welcome, node.on_advance)


if __name__ == "__main__":
    sys.exit(main())
