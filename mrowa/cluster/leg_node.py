"""A leg process: the HCS12 leg firmware on its board (plant/board.py) with its SPI
slave, on the node link. `python -m mrowa.cluster.leg_node --config run.json
--socket PATH --leg N` (or --config-fd / --link-fd: descriptors the launcher passes down)"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from mrowa.bus import nodelink
from mrowa.cluster import noderuntime, runsetup
from mrowa.cluster.options import RunOptions
from mrowa.firmware.leg.encoder import COUNTS_PER_RAD
from mrowa.firmware.leg.spi_slave import SpiSlave
from mrowa.plant.board import LegNode
from mrowa.plant.joints import LegJoints
from mrowa.plant.mechanics import LegMechanicalState


class LegProcess:
    """Node-link adapter: ADVANCE_LEG in, DONE_LEG out (tight coupling), or
    ADVANCE_LEG_WINDOW in, DONE_LEG_WINDOW out (windowed: the leg integrates its own
    joints, plant/joints.py)."""

    def __init__(self, leg: int, opts: RunOptions):
        setup = runsetup.build(opts)
        self.leg = leg
        geom = setup.scenario.geometry.leg(leg)
        self.node = LegNode(geom, seed=setup.seed, name=f"leg{leg}")
        self.slave = SpiSlave(leg, self.node, setup.codec, geom)
        self.frame_len = setup.frame_len
        self._sent_miso = None
        self._flags = 0
        self._state = LegMechanicalState(np.zeros(3), np.zeros(3), False)
        self._t_ns = 0
        self._quantum_ns = setup.scenario.cluster.quantum_ns
        self.joints = LegJoints.from_model(setup.scenario.model)
        self._powered = False

    def _power_on(self, q_rad, qd_rad_s, foot_contact: bool) -> None:
        """The leg boots where the world's first ADVANCE has its joints (protocol
        P8.6): the firmware reads its encoders there and the power-on response carries
        those angles. Built before any ADVANCE, the board reads 0°, outside the tibia's
        range: every leg latched JOINT_LIMIT at its first tick and answered 0° at power-on."""
        self._powered = True
        self.node.board.set_mechanics(q_rad, qd_rad_s, foot_contact)
        self.node.firmware.boot()
        self.slave._load()

    def on_welcome(self, quantum_ns: int, t0_ns: int) -> None:
        self._t_ns = t0_ns
        self._quantum_ns = quantum_ns

    def on_advance(self, msg: bytes) -> bytes:
        if nodelink.message_type(msg) == nodelink.ADVANCE_LEG_WINDOW:
            return self.on_window(msg)
        t_end, q, qd, contact, frames = nodelink.unpack_advance_leg_fast(msg)
        if not self._powered:
            self._power_on(q, qd, contact)
        verdicts = [self.slave.receive(frame, t_ns) for t_ns, frame in frames] if frames else ()
        self.slave.poll(self._t_ns)
        st = self._state
        st.q_rad = q
        st.qd_rad_s = qd
        st.foot_contact = contact
        drive = self.node.advance(t_end, st)
        self._t_ns = t_end
        fw = self.node.firmware
        miso = self.slave.data_register
        # the data register changes only when a frame was handled: send it (and the
        # flags it carries, for telemetry) only then
        if miso is not self._sent_miso:
            self._flags = int(self.slave.endpoint.flags())
            out = miso
            self._sent_miso = miso
        else:
            out = b""
        seek = fw.seek
        return nodelink.pack_done_leg_fast(
            drive.torque_nm, seek[0] / COUNTS_PER_RAD, seek[1] / COUNTS_PER_RAD,
            seek[2] / COUNTS_PER_RAD, self._flags, verdicts, out)

    def on_window(self, msg: bytes) -> bytes:
        return nodelink.pack_done_leg_window(self.window(nodelink.unpack_advance_leg_window(msg)))

    def window(self, a: nodelink.AdvanceLegWindow) -> nodelink.DoneLegWindow:
        """One window, quantum by quantum as on_advance runs one: the frames taken at
        their tick, the watchdog polled, the firmware and board run against the leg's
        own joints and foot switch, then the joints move with the quantum's torques
        against the load (plant/joints.py). The in-process twin calls it with the
        message's contents as they would unpack (mrowa/cluster/inprocess.py)."""
        t, quantum = self._t_ns, self._quantum_ns
        if (a.t_end_ns - t) % quantum or a.t_end_ns <= t:
            raise nodelink.LinkError(f"ADVANCE_LEG_WINDOW: window [{t}, {a.t_end_ns}) ns is not "
                                     f"a whole number of {quantum} ns quanta")
        frames = a.frames
        for k, (take, _t, _f) in enumerate(frames):
            if not (t <= take < a.t_end_ns and (take - t) % quantum == 0) or \
                    (k and take < frames[k - 1][0]):
                raise nodelink.LinkError(f"ADVANCE_LEG_WINDOW: frame {k} taken at {take} ns, "
                                         f"not a tick of the window in order")
        if not self._powered:
            self._power_on(a.q_rad, a.qd_rad_s, a.foot_contact)
        joints = self.joints
        try:
            joints.start(t, a.q_rad, a.qd_rad_s, a.load_inertia_kg_m2, a.load_nm, a.load_rate_nm_s,
                         a.foot_contact, a.clearance_m, a.clearance_per_rad, a.clearance_rate_m_s)
        except ValueError as e:
            raise nodelink.LinkError(f"ADVANCE_LEG_WINDOW: {e}") from None
        slave, node = self.slave, self.node
        q, qd = joints.q, joints.qd
        verdicts, torques, registers = [], [], []
        advance, poll, contact_now, step = node.advance_nm, slave.poll, joints.contact, joints.step
        # the switch a tick sees, as the world's touch sensor has it: from the timestep
        # before (docs/world.md); the window's first tick sees the world's own
        contact = a.foot_contact
        t_end, n_frames = a.t_end_ns, len(frames)
        i = 0
        while t < t_end:
            while i < n_frames and frames[i][0] == t:
                verdicts.append(slave.receive(frames[i][2], frames[i][1]))
                i += 1
            poll(t)
            miso = slave.data_register
            if miso is not self._sent_miso:
                registers.append((t, miso))
                self._sent_miso = miso
            torque = advance(t + quantum, q, qd, contact)
            contact = contact_now()           # the next tick's, from the joints now
            torques.append(torque)
            step(torque, t, quantum)
            t += quantum
        self._t_ns = t
        seek = node.firmware.seek
        return nodelink.DoneLegWindow(
            torques, (seek[0] / COUNTS_PER_RAD, seek[1] / COUNTS_PER_RAD, seek[2] / COUNTS_PER_RAD),
            verdicts, registers)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mrowa.cluster.leg_node")
    noderuntime.add_link_arguments(p)
    p.add_argument("--leg", type=int, required=True, choices=range(1, 7))
    args = p.parse_args(argv)
    proc = LegProcess(args.leg, noderuntime.options(args))
    hello = nodelink.Hello(nodelink.KIND_LEG, args.leg, proc.frame_len, os.getpid())
    return noderuntime.serve(noderuntime.link(args), hello, proc.on_welcome, proc.on_advance)


if __name__ == "__main__":
    sys.exit(main())
