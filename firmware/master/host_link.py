"""The master's end of the host link (docs/host-link.md): the UART bytes from the
Bluetooth module in, commands into the walk planner, telemetry and touchdown events out.

The seam with the central unit (firmware/master/central.py) is three calls:

    link = HostLink(geometry.legs, foot_radius_mm)
    link.on_rx(data)                      # UART bytes that arrived this quantum
    link.tick(t_ns, state, statuses, planner, miso_bad)   # each gait tick, after
                                          # planner.update(t_ns)
    data = link.take_tx()                 # bytes for the UART, once per quantum

Commands take effect at the next gait tick. A malformed frame is dropped and counted
(H5): the command in force stays in force. Drive mode (continuous walking from the
dashboard) needs a valid frame at least every `heartbeat_timeout_ns`, or the master
stops driving: the step under way ends and the robot stands. Walk, turn and pose
commands with a definite end run to their end whatever the link does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from mrowa.firmware import gait
from mrowa.firmware.kinematics import LegGeometry
from mrowa.firmware.master import walk
from mrowa.firmware.master.odometry import LegOdometry
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol import host_frames as HF
from mrowa.firmware.protocol import host_messages as M


@dataclass(frozen=True)
class HostLinkSettings:
    telemetry_every_ns: int = 100_000_000      # 10 Hz: ~100 bytes, <10 % of 115200 baud
    heartbeat_timeout_ns: int = 1_500_000_000  # drive mode only
    drive_steps: int = 2                       # steps per drive chunk (one gait cycle)


@dataclass
class HostLink:
    legs: Sequence[LegGeometry]
    foot_radius_mm: float = 9.0
    settings: HostLinkSettings = field(default_factory=HostLinkSettings)

    def __post_init__(self) -> None:
        self.deframer = HF.Deframer()
        self.odometry = LegOdometry(self.legs, self.foot_radius_mm)
        self.inbox: list[tuple[int, M.HostCommand]] = []
        self.tx = bytearray()
        self.tx_seq = 0
        self.last_seq: int | None = None           # any frame's, PINGs too: for retries
        self.last_command_seq: int | None = None   # the last command's, PINGs not
        self.commands_ok = 0                       # commands taken, PINGs not counted
        self.taken_mask = 0                        # bit k: seq last_command_seq - k taken
        self.heartbeats = 0                        # PINGs taken
        self.repeats = 0
        self.last_rx_ns: int | None = None
        self.drive: M.HostCommand | None = None
        self.drive_timeouts = 0
        self.estop = False
        self.next_telemetry_ns = 0
        self.touchdowns = 0
        self.tx_dropped = 0
        self.log: list[tuple[int, str]] = []      # (t_ns, command) as applied
        self._t_ns = 0

    # -- receive --------------------------------------------------------------------
    @property
    def rx_dropped(self) -> int:
        return self.deframer.frames_dropped

    def on_rx(self, data: bytes) -> None:
        for fr in self.deframer.feed(data):
            try:
                cmd = M.unpack_command(fr.kind, fr.body)
            except HF.FrameDrop as e:
                self.deframer.frames_ok -= 1      # it passed the CRC but is no command
                self.deframer.drop(e.reason)
                continue
            if fr.seq == self.last_seq and cmd.kind != M.PING:
                self.repeats += 1                  # the host's retry of a frame we have
                continue
            self.last_seq = fr.seq
            self.inbox.append((fr.seq, cmd))

    # -- the gait tick --------------------------------------------------------------
    def tick(self, t_ns: int, state: int, statuses: Mapping[int, C.Status],
             planner: walk.WalkPlanner, miso_bad: Mapping[int, int] | None = None,
             attitude: tuple[float, float, float] | None = None) -> None:
        """attitude: the IMU's estimate (roll, pitch, yaw rad) if the master has one; its
        roll, pitch and yaw go into the odometry (H6.1)."""
        self._t_ns = t_ns
        for seq, cmd in self.inbox:
            self._apply(t_ns, seq, cmd, planner)
        self.inbox.clear()
        self._drive(t_ns, planner)
        feet = {}
        for leg, st in statuses.items():
            q = np.radians(np.asarray(st.q_cdeg, dtype=float) / 100.0)
            feet[leg] = (bool(st.flags & C.Flag.FOOT_CONTACT), self.odometry.foot_in_body(leg, q))
        # the legs the gait held on the ground when the statuses were measured: they are
        # two ticks old, and the leg was then on its way to the target for now (sent two
        # ticks ahead), so a leg planned on the ground now stood then, unloading or not.
        # (Dropping an old tripod the tick before its lift, as its switches open under
        # the new tripod's landing, left no anchored foot to place the new ones from.)
        stance = {leg for leg in statuses
                  if planner.segment(leg, t_ns).phase in gait.ON_GROUND}
        tilt = None if attitude is None else (attitude[0], attitude[1])
        heading = None if attitude is None else attitude[2]
        for td in self.odometry.update(t_ns, feet, stance, tilt, heading):
            self._send(M.TOUCHDOWN, M.pack_touchdown(M.TouchdownEvent(
                t_ns // 1_000_000, td.leg, td.pose_ok, td.foot_mm, self.touchdowns)))
            self.touchdowns += 1
        if t_ns >= self.next_telemetry_ns:
            self.next_telemetry_ns = t_ns + self.settings.telemetry_every_ns
            self._send(M.TELEMETRY, M.pack_telemetry(self.telemetry(t_ns, state, statuses,
                                                                    planner, miso_bad or {})))

    def _apply(self, t_ns: int, seq: int, cmd: M.HostCommand, planner: walk.WalkPlanner) -> None:
        self.last_rx_ns = t_ns
        if cmd.kind == M.PING:
            self.heartbeats += 1
            return
        # counted apart from the heartbeats, so the host sees each command it sent taken
        self.commands_ok += 1
        # which of the recent seqs were taken: the host tells a lost command from the
        # ones taken around it, whatever the count (H4)
        back = 0 if self.last_command_seq is None else (seq - self.last_command_seq) & 0xFF
        self.taken_mask = ((self.taken_mask << back) | 1) & 0xFFFF
        self.last_command_seq = seq
        self.log.append((t_ns, cmd.name))
        if self.estop:
            return                                 # latched until the master restarts
        if cmd.kind == M.ESTOP:
            self.estop = True
            self.drive = None
            planner.halt(t_ns)
        elif cmd.kind == M.STOP:
            self.drive = None
            planner.pending.clear()                # what is under way ends, then it stands
        elif cmd.kind == M.DRIVE:
            self.drive = cmd if (cmd.step_mm or cmd.turn_deg) else None
        elif cmd.kind == M.WALK:
            self.drive = None
            self._queue(planner, walk.Command(t_ns, walk.WALK, distance_mm=cmd.distance_mm,
                                              direction_deg=cmd.direction_deg))
        elif cmd.kind == M.TURN:
            self.drive = None
            self._queue(planner, walk.Command(t_ns, walk.TURN, angle_deg=cmd.angle_deg))
        elif cmd.kind == M.POSE:
            self._queue(planner, walk.Command(t_ns, walk.POSE, pose=gait.BodyPose(
                math.radians(cmd.roll_deg), math.radians(cmd.pitch_deg), cmd.height_mm)))

    @staticmethod
    def _queue(planner: walk.WalkPlanner, cmd: walk.Command) -> None:
        """Into the planner's queue in time order (after any due at the same time), so a
        host command is not stuck behind a scenario command planned for later."""
        k = len(planner.pending)
        while k > 0 and planner.pending[k - 1].at_ns > cmd.at_ns:
            k -= 1
        planner.pending.insert(k, cmd)

    def _drive(self, t_ns: int, planner: walk.WalkPlanner) -> None:
        d = self.drive
        if d is None:
            return
        if self.last_rx_ns is None or t_ns - self.last_rx_ns > self.settings.heartbeat_timeout_ns:
            self.drive = None                      # the host went quiet: stop driving
            self.drive_timeouts += 1
            self.log.append((t_ns, "drive-timeout"))
            return
        if not planner.idle:
            return
        n = self.settings.drive_steps
        if d.step_mm:
            self._queue(planner, walk.Command(t_ns, walk.WALK, distance_mm=n * d.step_mm,
                                              direction_deg=d.direction_deg))
        else:
            self._queue(planner, walk.Command(t_ns, walk.TURN, angle_deg=n * d.turn_deg))

    # -- transmit -------------------------------------------------------------------
    def _send(self, kind: int, body: bytes) -> None:
        self.tx += HF.encode(kind, self.tx_seq, body)
        self.tx_seq = (self.tx_seq + 1) & 0xFF

    def take_tx(self) -> bytes:
        out, self.tx = bytes(self.tx), bytearray()
        return out

    def telemetry(self, t_ns: int, state: int, statuses: Mapping[int, C.Status],
                  planner: walk.WalkPlanner, miso_bad: Mapping[int, int]) -> M.Telemetry:
        x, y, z, roll, pitch, yaw = self.odometry.pose()
        legs = []
        for leg in range(1, 7):
            st = statuses.get(leg)
            _p, phase = planner.target(leg, t_ns)
            if st is None:
                legs.append(M.LegTelemetry(0, phase, (0, 0, 0), 0, 0, miso_bad.get(leg, 0)))
            else:
                legs.append(M.LegTelemetry(int(st.flags), phase, tuple(st.q_cdeg),  # type: ignore[arg-type]
                                           st.crc_errors, st.rejects, miso_bad.get(leg, 0)))
        motion = planner.active.kind if planner.active is not None else None
        flags = ((M.F_ESTOP if self.estop else 0) | (M.F_DRIVE if self.drive else 0)
                 | (M.F_POSE_OK if self.odometry.pose_ok else 0)
                 | (M.F_TURNING if motion == walk.TURN else 0)
                 | (M.F_POSING if motion == walk.POSE else 0))
        return M.Telemetry(t_ns // 1_000_000, state, flags, self.last_command_seq or 0,
                           self.commands_ok, self.rx_dropped, self.tx_dropped, self.touchdowns, (x, y, z),
                           (roll, pitch, yaw), tuple(legs), self.taken_mask)
