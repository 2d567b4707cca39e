"""The whole cluster in one process: the world's lockstep loop with the master and the
legs called directly through the same node-link messages (a leg's window as their
contents), no sockets. A twin of the
multi-process run (same digest, bit for bit), for tests and debugging."""

from __future__ import annotations

from mrowa.bus import nodelink
from mrowa.cluster.leg_node import LegProcess
from mrowa.cluster.master_node import MasterNode, build
from mrowa.cluster.options import RunOptions
from mrowa.cluster.worldloop import WorldLoop


class LocalLink:
    """send(message) runs the node at once; recv() hands back its answer."""

    def __init__(self, on_welcome, on_advance):
        self.on_welcome = on_welcome
        self.on_advance = on_advance
        self.reply = b""

    def send(self, msg: bytes) -> int:
        kind = nodelink.message_type(msg)
        if kind == nodelink.WELCOME:
            self.on_welcome(*nodelink.unpack_welcome(msg))
        elif kind != nodelink.SHUTDOWN:
            self.reply = self.on_advance(msg)
        return len(msg)

    def recv(self, _n: int) -> bytes:
        out, self.reply = self.reply, b""
        return out

    def close(self) -> None:
        pass


class LocalLegLink(LocalLink):
    """A leg's link: a window goes as the message's contents (send_window), the answer
    comes back the same way. Packing them to bytes and back is exact, so the run is the
    same (tests/test_nodelink.py), and the twin spares the ~6 % of its time it took."""

    def __init__(self, leg: LegProcess):
        super().__init__(leg.on_welcome, leg.on_advance)
        self.window = leg.window

    def send_window(self, a: nodelink.AdvanceLegWindow) -> None:
        self.reply = _as_unpacked(self.window(a))


def _as_unpacked(d: nodelink.DoneLegWindow) -> nodelink.DoneLegWindow:
    """A DONE_LEG_WINDOW's contents in the types unpacking gives them."""
    return nodelink.DoneLegWindow(d.torque_nm, tuple(float(x) for x in d.q_ref_rad),
                                  [bool(v) for v in d.verdicts],
                                  [(int(t), bytes(m)) for t, m in d.registers])


def loop(opts: RunOptions, progress=lambda t, total: None, unit=None,
         loop_class: type[WorldLoop] = WorldLoop) -> WorldLoop:
    """The run, set up and not yet run: `.run()` gives the summary, and `.stats` keeps
    what was sampled on the way (the ground truth and joint angles at the gait ticks).
    `unit`: the master's central unit, built from `opts` by the caller (to watch it);
    `loop_class`: the world's loop, or a variant of it (tests/test_worldloop.py)."""
    master = MasterNode(unit if unit is not None else build(opts))
    links = {}
    for leg in range(1, 7):
        p = LegProcess(leg, opts)
        links[leg] = (LocalLegLink(p), 0)
    return loop_class(opts, LocalLink(master.on_welcome, master.on_advance), links, progress)


def run(opts: RunOptions, progress=lambda t, total: None) -> dict:
    return loop(opts, progress).run()
