"""The in-process cluster (mrowa/cluster/inprocess.py) with the host link attached: the
master runs firmware/master/host_link.py beside its central unit, a UART wire
(bus/uart.py) carries the bytes, and a scripted host (host/session.py) or any other
endpoint sits at the far end. Everything in virtual time: same scenario and seed, same
map, bit for bit.

The master's side is the real one (mrowa/cluster/master_node.py with its HostLink); the
world's UART duty is the world's loop's own (worldloop.WorldLoop), with this module's WorldHost at its far end.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from mrowa.cluster.inprocess import LocalLegLink, LocalLink
from mrowa.cluster.leg_node import LegProcess
from mrowa.cluster.master_node import MasterNode, build, host_link
from mrowa.cluster.options import RunOptions
from mrowa.cluster.worldloop import WorldLoop
from mrowa.host.mapper import HeightMap
from mrowa.host.session import HostSessionConfig, ScriptedHost
from mrowa.host.world_side import WorldHost


@dataclass
class HostedRun:
    result: dict
    master: MasterNode
    host: Any
    map: HeightMap
    summary: dict = field(default_factory=dict)


def run(opts: RunOptions, session: HostSessionConfig | None = None, host=None,
        progress=lambda t, total: None, interactive: bool | None = None, truth=None,
        scripted: bool = True) -> HostedRun:
    """Run the scenario with a host. `session` defaults to the far end's, the scenario's
    [host] table, or an empty session; `host` replaces the scripted host (the dashboard's
    LiveHost, a TCP bridge). The map is built from the bytes that reach the host.
    `truth(Truth)` sees the world's truth every 100 ms of virtual time (host/truth.py:
    the dashboard's; reading it leaves the run as it is). `scripted=False`: the
    scenario's own [[commands]] are not run, the robot stands until the host moves it
    (`mrowa host`: the dashboard steers from the start, docs/host-link.md H9).
    `interactive`: the master is never done, for more commands may come, and the run
    lasts its duration; by default as `mrowa run` has it (master_node.host_link): when a
    session or a host is attached, or the scenario has a [host] table."""
    world, finish = loop(opts, session, host, progress, interactive, truth, scripted)
    return finish(world.run())


def loop(opts: RunOptions, session: HostSessionConfig | None = None, host=None,
         progress=lambda t, total: None, interactive: bool | None = None, truth=None,
         scripted: bool = True) -> tuple[WorldLoop, Callable[[dict], HostedRun]]:
    """The hosted run set up and not yet run, as run() takes it: the world's loop (its
    `.stats` keep the samples) and what turns the loop's result into the HostedRun."""
    unit = build(opts)
    if not scripted:
        unit.planner.pending.clear()
    sc = opts.scenario()
    link, attached = host_link(opts)
    if interactive is None:          # a session or a host given here is attached too
        interactive = attached or session is not None or host is not None
    session = session or getattr(host, "config", None) or sc.host or HostSessionConfig()
    far = host if host is not None else ScriptedHost.for_scenario(session, sc)
    p = sc.initial_pose
    world_host = WorldHost(far, session, opts.seed_or, sc.terrain, sc.model.foot_radius_mm,
                           (p.x_mm, p.y_mm, p.yaw_deg))
    master = MasterNode(unit, link, interactive)
    links = {leg: (LocalLegLink(LegProcess(leg, opts)), 0) for leg in range(1, 7)}
    seen = None
    if truth is not None:
        from mrowa.host.truth import Truth
        seen = lambda gt: truth(Truth.of(gt))    # noqa: E731

    def finish(result: dict) -> HostedRun:
        out = HostedRun(result, master, far, world_host.map)
        out.summary = world_host.finish(opts.out_dir if world.output_error is None else None)
        out.summary.pop("output_error", None)       # the loop's result has it
        out.summary.update(summary(out))
        out.summary["uart"] = out.summary["host_link"]["uart"]
        return out
    world = WorldLoop(opts, LocalLink(master.on_welcome, master.on_advance), links, progress,
                      host=world_host, truth=seen)
    return world, finish


def summary(r: HostedRun) -> dict:
    """The master's side of the counters, and the far end's when it keeps a client."""
    s: dict[str, Any] = {}
    s["touchdowns"] = r.master.link.touchdowns
    s["touchdowns_untrusted"] = r.map.rejected
    s["master_rx_dropped"] = r.master.link.rx_dropped
    s["master_rx_dropped_by_reason"] = {k: v for k, v in r.master.link.deframer.dropped.items() if v}
    client = getattr(r.host, "client", None)
    if client is not None:
        s["host_rx_dropped"] = client.rx_dropped
        s["host_rx_dropped_by_reason"] = {k: v for k, v in client.deframer.dropped.items() if v}
        s["touchdowns_lost"] = client.touchdown_gaps
    s["host_commands_applied"] = r.master.link.log
    return s
