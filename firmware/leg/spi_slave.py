"""The leg's SPI slave: the protocol endpoint (firmware/protocol/slave.py) wired to the
servo firmware. Frames arrive, the endpoint judges them, accepted commands become the
firmware's commands, and after each frame the response is loaded into the SPI data
register, where it waits to be clocked out by the next transfer (the pipelined rule).
"""

from __future__ import annotations

from mypy_extensions import mypyc_attr

from mrowa.firmware import kinematics
from mrowa.firmware.leg import commands as L
from mrowa.firmware.leg.encoder import ENCODER_COUNTS
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec
from mrowa.firmware.protocol.slave import LegEndpoint

CDEG_PER_COUNT = 36000.0 / ENCODER_COUNTS


def _cdeg(counts: float) -> int:
    return max(-18000, min(18000, int(round(counts * CDEG_PER_COUNT))))


@mypyc_attr(native_class=False)    # patched by tests (mrowa/native.py compiles the module)
class SpiSlave:
    def __init__(self, leg: int, node, codec: Codec, geometry: kinematics.LegGeometry):
        self.node = node                     # plant.board.LegNode: firmware on its board
        self.endpoint = LegEndpoint(leg, codec, on_command=self._on_command, geometry=geometry)
        self.data_register = b""
        self.refused = 0                     # accepted by the endpoint, refused by the firmware
        self._load()

    def _on_command(self, cmd) -> None:
        fw = self.node
        try:
            if isinstance(cmd, C.FootTarget):
                fw.command(L.MoveFoot(cmd.x_mm, cmd.y_mm, cmd.z_mm, cmd.move_ms))
            elif isinstance(cmd, C.JointTargets):
                fw.command(L.MoveJoints.from_deg((cmd.q1_deg, cmd.q2_deg, cmd.q3_deg), cmd.move_ms))
            elif isinstance(cmd, C.TorqueEnable):
                fw.command(L.SetTorque(True))
            elif isinstance(cmd, C.TorqueDisable):
                fw.command(L.SetTorque(False))
            elif isinstance(cmd, C.Reset):
                fw.command(L.SetTorque(False))
                # P5.9: RESET releases the emergency stop; the firmware's own latch (which
                # only a torque-on releases) would otherwise drop a target sent before the
                # next TORQUE_ENABLE (P5.5)
                fw.firmware.estop = False
            elif isinstance(cmd, C.EmergencyStop):
                fw.command(L.CutDrives())
            elif isinstance(cmd, (C.Hold, C.WatchdogTimeout)):
                fw.command(L.HoldPosition())
            elif isinstance(cmd, C.SetGains):
                for j in range(3):
                    if cmd.joints >> j & 1:
                        pd = fw.firmware.pd[j]
                        fw.command(L.SetJointGains(j + 1, int(round(cmd.kp * 256)),
                                              int(round(cmd.kd * 256)), pd.deadband_counts))
            # Nop, ClearFaults, SetWatchdog: the endpoint's own business
        except (L.CommandRejected, kinematics.KinematicsError, ValueError):
            # the endpoint checked reach and ranges already; count anything left
            self.refused += 1

    def _sync_state(self) -> None:
        """Copy what the status reports from the servo firmware's own variables (the
        firmware's status() builds dataclasses: too slow for every quantum)."""
        fw = self.node.firmware
        s = self.endpoint.state
        p = fw.position
        s.q_cdeg = (_cdeg(p[0]), _cdeg(p[1]), _cdeg(p[2]))
        s.moving = any(m.moving for m in fw.motion)
        s.foot_contact = fw.debounce.state
        s.overcurrent = any(o.tripped for o in fw.overcurrent)
        s.joint_limit = any(fw.at_limit)

    def _load(self) -> None:
        self._sync_state()
        self.data_register = self.endpoint.miso_frame()

    def receive(self, frame: bytes, t_ns: int) -> bool:
        """One frame clocked in: judge it, then load the answer for the next transfer."""
        self._sync_state()
        v = self.endpoint.receive(frame, t_ns)
        self._load()
        return v.accepted

    def poll(self, t_ns: int) -> bool:
        """The watchdog and the fault latches, once per quantum. True if the response
        in the data register changed (a watchdog timeout is reported at once)."""
        fw = self.node.firmware
        s = self.endpoint.state
        # only the latching faults matter between frames
        s.overcurrent = any(o.tripped for o in fw.overcurrent)
        s.joint_limit = any(fw.at_limit)
        if self.endpoint.poll(t_ns):
            self._load()
            return True
        return False
