"""The host link's messages (docs/host-link.md H3, H4): commands host -> master and
telemetry master -> host, as frame bodies (host_frames.py carries them). Big-endian,
fixed point, as the SPI protocol: lengths 0.1 mm or 0.01 mm, angles 0.01 deg or µrad.

A body of the wrong length for its type is a FrameDrop("length"); an unknown type a
FrameDrop("type"): the frame is dropped and counted like a CRC failure, never half-used.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

from mrowa.firmware.protocol.host_frames import FrameDrop


class MasterState(enum.IntEnum):
    """What the master is doing (the central unit's state): the telemetry's state byte
    (H4) and DONE_MASTER's (docs/node-link.md) carry these values."""

    STANDING = 0
    WALKING = 1
    HALTED = 2              # the error policy stopped the walk
    DONE = 3                # every command done

# host -> master
WALK, TURN, POSE, STOP, ESTOP, DRIVE, PING = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07
# master -> host
TELEMETRY, TOUCHDOWN = 0x81, 0x82

COMMAND_NAMES = {WALK: "walk", TURN: "turn", POSE: "pose", STOP: "stop", ESTOP: "estop",
                 DRIVE: "drive", PING: "ping"}


@dataclass(frozen=True)
class HostCommand:
    """One command as the host sends it; unused fields stay 0."""

    kind: int
    distance_mm: float = 0.0      # walk
    direction_deg: float = 0.0    # walk, drive: 0 = body +Y, 90 = body -X
    angle_deg: float = 0.0        # turn: body yaw, counter-clockwise
    roll_deg: float = 0.0         # pose
    pitch_deg: float = 0.0
    height_mm: float = 0.0
    step_mm: float = 0.0          # drive: body displacement per step
    turn_deg: float = 0.0         # drive: body turn per step (used when step_mm is 0)

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.kind, f"0x{self.kind:02x}")


_WALK = struct.Struct(">ih")          # distance 0.1 mm, direction 0.01 deg
_TURN = struct.Struct(">i")           # angle 0.01 deg
_POSE = struct.Struct(">hhh")         # roll, pitch 0.01 deg; height 0.1 mm
_DRIVE = struct.Struct(">hhh")        # step 0.1 mm, direction 0.01 deg, turn 0.01 deg
_EMPTY = {STOP, ESTOP, PING}


def _i(v: float, scale: float, lo: int, hi: int, name: str) -> int:
    raw = round(v * scale)
    if not lo <= raw <= hi:
        raise ValueError(f"{name} = {v} outside the host link's range")
    return raw


def pack_command(c: HostCommand) -> bytes:
    if c.kind == WALK:
        return _WALK.pack(_i(c.distance_mm, 10, -2**31, 2**31 - 1, "distance_mm"),
                          _i(c.direction_deg, 100, -18000, 18000, "direction_deg"))
    if c.kind == TURN:
        return _TURN.pack(_i(c.angle_deg, 100, -360000, 360000, "angle_deg"))
    if c.kind == POSE:
        return _POSE.pack(_i(c.roll_deg, 100, -2000, 2000, "roll_deg"),
                          _i(c.pitch_deg, 100, -2000, 2000, "pitch_deg"),
                          _i(c.height_mm, 10, -500, 500, "height_mm"))
    if c.kind == DRIVE:
        return _DRIVE.pack(_i(c.step_mm, 10, -1000, 1000, "step_mm"),
                           _i(c.direction_deg, 100, -18000, 18000, "direction_deg"),
                           _i(c.turn_deg, 100, -3000, 3000, "turn_deg"))
    if c.kind in _EMPTY:
        return b""
    raise ValueError(f"not a host command type: {c.kind}")


def _exact(body: bytes, s: struct.Struct) -> tuple:
    if len(body) != s.size:
        raise FrameDrop("length")
    return s.unpack(body)


def unpack_command(kind: int, body: bytes) -> HostCommand:
    """A command from a frame that passed its CRC; FrameDrop if it is not one. Values
    outside the ranges pack_command allows are refused the same way."""
    if kind == WALK:
        d, phi = _exact(body, _WALK)
        if abs(phi) > 18000:
            raise FrameDrop("range")
        return HostCommand(WALK, distance_mm=d / 10, direction_deg=phi / 100)
    if kind == TURN:
        (a,) = _exact(body, _TURN)
        if abs(a) > 360000:
            raise FrameDrop("range")
        return HostCommand(TURN, angle_deg=a / 100)
    if kind == POSE:
        r, p, h = _exact(body, _POSE)
        if abs(r) > 2000 or abs(p) > 2000 or abs(h) > 500:
            raise FrameDrop("range")
        return HostCommand(POSE, roll_deg=r / 100, pitch_deg=p / 100, height_mm=h / 10)
    if kind == DRIVE:
        s, phi, t = _exact(body, _DRIVE)
        if abs(s) > 1000 or abs(phi) > 18000 or abs(t) > 3000:
            raise FrameDrop("range")
        return HostCommand(DRIVE, step_mm=s / 10, direction_deg=phi / 100, turn_deg=t / 100)
    if kind in _EMPTY:
        if body:
            raise FrameDrop("length")
        return HostCommand(kind)
    raise FrameDrop("type")


# ---- telemetry -------------------------------------------------------------------

F_ESTOP, F_DRIVE, F_POSE_OK = 0x01, 0x02, 0x04
F_TURNING, F_POSING = 0x08, 0x10      # the walk planner's motion under way: a turn, a pose

_TEL_HEAD = struct.Struct(">IBBBHHHHH iii iii")
TAKEN_WINDOW = 16                # the seqs a telemetry's taken_mask tells of, last_seq's back
_TEL_LEG = struct.Struct(">BBhhhBBH")
_TOUCH = struct.Struct(">IBB iii H")


@dataclass(frozen=True)
class LegTelemetry:
    flags: int                    # the leg's status flags (commands.Flag), 0 if unheard
    phase: int                    # gait phase 0..5 of its current target
    q_cdeg: tuple[int, int, int]  # measured joint angles, 0.01 deg
    crc_errors: int               # the leg's own counters, from its status
    rejects: int
    miso_bad: int                 # replies the master rejected (saturating u16)


@dataclass(frozen=True)
class Telemetry:
    t_ms: int
    state: int                    # a MasterState (an int as it arrives: any byte)
    flags: int                    # F_ESTOP | F_DRIVE | F_POSE_OK | F_TURNING | F_POSING
    last_seq: int                 # seq of the last command the master took (not a PING)
    commands_ok: int              # commands taken, PINGs not counted (u16, wraps)
    rx_dropped: int               # host frames the master dropped (u16, saturating)
    tx_dropped: int               # telemetry frames the master could not send
    touchdowns: int               # touchdown events so far (u16, wraps)
    pose_mm: tuple[float, float, float]        # x, y, z, 0.01 mm on the wire
    rpy_rad: tuple[float, float, float]        # roll, pitch, yaw (unwrapped), µrad
    legs: tuple[LegTelemetry, ...]             # six
    taken_mask: int = 0           # bit k: the command of seq last_seq - k was taken (H4)


@dataclass(frozen=True)
class TouchdownEvent:
    t_ms: int
    leg: int
    pose_ok: bool
    foot_mm: tuple[float, float, float]        # foot sphere centre, odometry frame
    index: int                                  # running count (u16): gaps show losses


def _sat16(v: int) -> int:
    return max(0, min(0xFFFF, int(v)))


def pack_telemetry(t: Telemetry) -> bytes:
    head = _TEL_HEAD.pack(t.t_ms & 0xFFFFFFFF, t.state, t.flags, t.last_seq & 0xFF,
                          t.commands_ok & 0xFFFF, t.taken_mask & 0xFFFF,
                          _sat16(t.rx_dropped), _sat16(t.tx_dropped),
                          t.touchdowns & 0xFFFF,
                          *(round(v * 100) for v in t.pose_mm),
                          *(round(v * 1e6) for v in t.rpy_rad))
    return head + b"".join(_TEL_LEG.pack(g.flags & 0xFF, g.phase, *g.q_cdeg,
                                         min(g.crc_errors, 255), min(g.rejects, 255),
                                         _sat16(g.miso_bad)) for g in t.legs)


def unpack_telemetry(body: bytes) -> Telemetry:
    if len(body) != _TEL_HEAD.size + 6 * _TEL_LEG.size:
        raise FrameDrop("length")
    h = _TEL_HEAD.unpack_from(body)
    legs = tuple(LegTelemetry(f, ph, (a, b, c), ce, rj, mb) for f, ph, a, b, c, ce, rj, mb in
                 (_TEL_LEG.unpack_from(body, _TEL_HEAD.size + i * _TEL_LEG.size)
                  for i in range(6)))
    return Telemetry(h[0], h[1], h[2], h[3], h[4], h[6], h[7], h[8],
                     tuple(v / 100 for v in h[9:12]), tuple(v / 1e6 for v in h[12:15]), legs, h[5])


def pack_touchdown(e: TouchdownEvent) -> bytes:
    return _TOUCH.pack(e.t_ms & 0xFFFFFFFF, e.leg, int(e.pose_ok),
                       *(round(v * 100) for v in e.foot_mm), e.index & 0xFFFF)


def unpack_touchdown(body: bytes) -> TouchdownEvent:
    t, leg, ok, x, y, z, idx = _exact(body, _TOUCH)
    if not 1 <= leg <= 6 or ok > 1:
        raise FrameDrop("range")
    return TouchdownEvent(t, leg, bool(ok), (x / 100, y / 100, z / 100), idx)
