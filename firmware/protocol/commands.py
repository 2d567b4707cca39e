"""The commands a leg understands and the status it reports, in engineering units, and
their payloads on the wire (docs/protocol.md P5, P6). Big-endian, fixed point:
positions in 0.1 mm (int16), angles in 0.01 deg (int16), times in ms (uint16), gains
8.8 fixed point (uint16)."""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

MOVE_MS_MAX = 10_000          # P5.3: longer moves are split by the master
ANGLE_CDEG_MAX = 18_000       # P5.4: |q| <= 180.00 deg
WATCHDOG_MS_MAX = 10_000
FOOT_MM_SCALE = 10            # P5.3: a foot target's coordinates in 0.1 mm
GAIN_RAW_MAX = 0x7FFF         # P5.6: gains below 128.0 (8.8 fixed point)


class Cmd(enum.IntEnum):
    """Command codes, byte 3 of a request (P5.1)."""

    NOP = 0x00                # status request: do nothing, answer
    FOOT_TARGET = 0x01
    JOINT_TARGETS = 0x02
    TORQUE_ENABLE = 0x03
    TORQUE_DISABLE = 0x04
    SET_GAINS = 0x05
    HOLD = 0x06
    RESET = 0x07
    EMERGENCY_STOP = 0x08
    CLEAR_FAULTS = 0x09
    SET_WATCHDOG = 0x0A


class Result(enum.IntEnum):
    """Result codes, byte 5 of a response: what became of the frame answered (P6.3)."""

    OK = 0x00
    OK_SOME_LOST = 0x01       # accepted; 2..16 sequence numbers skipped (frames lost)
    NO_PREVIOUS = 0x02        # first response after power-on: nothing to answer yet
    CRC_ERROR = 0x10          # also a frame meant for another leg (data ID, P2.4)
    LENGTH_ERROR = 0x11       # wrong byte count, length field or nonzero padding
    VERSION_ERROR = 0x12
    REPEATED_SEQ = 0x13
    WRONG_SEQ = 0x14          # sequence jump > 16: rejected, counter resynchronised
    UNKNOWN_COMMAND = 0x15
    OUT_OF_RANGE = 0x16
    UNREACHABLE = 0x17
    ESTOP_LATCHED = 0x20      # understood but refused: emergency stop latched

    @property
    def accepted(self) -> bool:
        """The frame was taken as genuine (P9.2): OK, some lost, or refused by state."""
        return self in (Result.OK, Result.OK_SOME_LOST, Result.ESTOP_LATCHED)


# Results the leg gives when it could not trust the frame's fields (P6.4).
UNTRUSTED_RESULTS = frozenset({Result.CRC_ERROR, Result.LENGTH_ERROR, Result.VERSION_ERROR})


class Flag(enum.IntFlag):
    """Status flags, byte 6 of a response (P6.5)."""

    TORQUE_ENABLED = 0x01
    MOVING = 0x02
    FOOT_CONTACT = 0x04
    OVERCURRENT = 0x08        # latched
    JOINT_LIMIT = 0x10        # latched
    WATCHDOG = 0x20           # latched: a receive timeout happened
    ESTOP = 0x40              # latched; only RESET clears it
    RX_ERROR = 0x80           # latched: a frame was rejected

LATCHED_FAULTS = Flag.OVERCURRENT | Flag.JOINT_LIMIT | Flag.WATCHDOG | Flag.RX_ERROR


class PayloadRange(ValueError):
    """A payload value outside its range (which field, what value)."""

    def __init__(self, field: str, value, allowed: str):
        self.field = field
        super().__init__(f"{field} = {value} outside {allowed}")


# ---- commands (plain dataclasses: what the leg firmware consumes) -------------------

@dataclass(frozen=True)
class Nop:
    code = Cmd.NOP


@dataclass(frozen=True)
class FootTarget:
    """Move the foot to (x, y, z) in the leg frame O_i over move_ms (P5.3)."""

    x_mm: float
    y_mm: float
    z_mm: float
    move_ms: int
    code = Cmd.FOOT_TARGET


@dataclass(frozen=True)
class JointTargets:
    """Move the joints to q1..q3 (deg) over move_ms (P5.4)."""

    q1_deg: float
    q2_deg: float
    q3_deg: float
    move_ms: int
    code = Cmd.JOINT_TARGETS


@dataclass(frozen=True)
class TorqueEnable:
    code = Cmd.TORQUE_ENABLE


@dataclass(frozen=True)
class TorqueDisable:
    code = Cmd.TORQUE_DISABLE


@dataclass(frozen=True)
class SetGains:
    """PD gains (8.8 fixed point, as OpenServo) for the joints in `joints` (bit 0 = q1)."""

    kp: float
    kd: float
    joints: int = 0b111
    code = Cmd.SET_GAINS


@dataclass(frozen=True)
class Hold:
    code = Cmd.HOLD


@dataclass(frozen=True)
class Reset:
    code = Cmd.RESET


@dataclass(frozen=True)
class EmergencyStop:
    code = Cmd.EMERGENCY_STOP


@dataclass(frozen=True)
class ClearFaults:
    code = Cmd.CLEAR_FAULTS


@dataclass(frozen=True)
class SetWatchdog:
    """Receive timeout in ms; 0 switches the watchdog off (test stands only, P8.3)."""

    timeout_ms: int
    code = Cmd.SET_WATCHDOG


@dataclass(frozen=True)
class WatchdogTimeout:
    """Not a wire command: the endpoint tells the leg firmware the receive watchdog
    expired at t_ns; the leg holds its measured position (P8.2)."""

    t_ns: int


Command = (Nop | FootTarget | JointTargets | TorqueEnable | TorqueDisable | SetGains | Hold
           | Reset | EmergencyStop | ClearFaults | SetWatchdog)

_EMPTY = {Cmd.NOP: Nop, Cmd.TORQUE_ENABLE: TorqueEnable, Cmd.TORQUE_DISABLE: TorqueDisable,
          Cmd.HOLD: Hold, Cmd.RESET: Reset, Cmd.EMERGENCY_STOP: EmergencyStop,
          Cmd.CLEAR_FAULTS: ClearFaults}

_TARGET = struct.Struct(">hhhH")        # three int16 + uint16 move time
_GAINS = struct.Struct(">HHB")
_WATCHDOG = struct.Struct(">H")

# P5.1: payload length of every command (the request's length field must equal it).
PAYLOAD_LEN = {**{c: 0 for c in _EMPTY}, Cmd.FOOT_TARGET: _TARGET.size,
               Cmd.JOINT_TARGETS: _TARGET.size, Cmd.SET_GAINS: _GAINS.size,
               Cmd.SET_WATCHDOG: _WATCHDOG.size}


def foot_mm_as_sent(p_mm):
    """A foot position as a FOOT_TARGET carries it (P5.3: rounded to 0.1 mm): what the
    leg checks against its reach, so what the master must check too."""
    if hasattr(p_mm, "tolist"):     # numpy's float64 rounds several times slower than a float
        p_mm = p_mm.tolist()
    return [round(v * FOOT_MM_SCALE) / FOOT_MM_SCALE for v in p_mm]


def _fixed(value: float, scale: int, field: str, lo: int, hi: int) -> int:
    raw = round(value * scale)
    if not lo <= raw <= hi:
        raise PayloadRange(field, value, f"[{lo / scale}, {hi / scale}]")
    return raw


def _check_move(move_ms: int) -> None:
    if not 1 <= move_ms <= MOVE_MS_MAX:
        raise PayloadRange("move_ms", move_ms, f"[1, {MOVE_MS_MAX}] ms")


def _check_angle(name: str, raw: int) -> None:
    if not -ANGLE_CDEG_MAX <= raw <= ANGLE_CDEG_MAX:
        raise PayloadRange(name, raw / 100, "[-180, 180] deg")


def pack(cmd: Command) -> bytes:
    """The payload bytes of a command; PayloadRange if a value cannot be sent."""
    if isinstance(cmd, FootTarget):
        _check_move(cmd.move_ms)
        return _TARGET.pack(*(_fixed(v, FOOT_MM_SCALE, n, -32768, 32767) for n, v in
                              (("x_mm", cmd.x_mm), ("y_mm", cmd.y_mm), ("z_mm", cmd.z_mm))),
                            cmd.move_ms)
    if isinstance(cmd, JointTargets):
        _check_move(cmd.move_ms)
        raws = [_fixed(v, 100, n, -ANGLE_CDEG_MAX, ANGLE_CDEG_MAX) for n, v in
                (("q1_deg", cmd.q1_deg), ("q2_deg", cmd.q2_deg), ("q3_deg", cmd.q3_deg))]
        return _TARGET.pack(*raws, cmd.move_ms)
    if isinstance(cmd, SetGains):
        if not 1 <= cmd.joints <= 0b111:
            raise PayloadRange("joints", cmd.joints, "1..7 (bit mask of q1..q3)")
        return _GAINS.pack(_fixed(cmd.kp, 256, "kp", 0, GAIN_RAW_MAX),
                           _fixed(cmd.kd, 256, "kd", 0, GAIN_RAW_MAX), cmd.joints)
    if isinstance(cmd, SetWatchdog):
        if not 0 <= cmd.timeout_ms <= WATCHDOG_MS_MAX:
            raise PayloadRange("timeout_ms", cmd.timeout_ms, f"[0, {WATCHDOG_MS_MAX}] ms")
        return _WATCHDOG.pack(cmd.timeout_ms)
    if type(cmd) in _EMPTY.values():
        return b""
    raise TypeError(f"not a command: {cmd!r}")


def unpack(code: Cmd, payload: bytes) -> Command:
    """A command from its payload (exactly PAYLOAD_LEN[code] bytes); PayloadRange if a
    value is outside its range (P5.3-P5.7)."""
    if code in _EMPTY:
        return _EMPTY[code]()
    if code is Cmd.FOOT_TARGET:
        x, y, z, move = _TARGET.unpack(payload)
        _check_move(move)
        return FootTarget(x / FOOT_MM_SCALE, y / FOOT_MM_SCALE, z / FOOT_MM_SCALE, move)
    if code is Cmd.JOINT_TARGETS:
        a, b, c, move = _TARGET.unpack(payload)
        for n, raw in (("q1_deg", a), ("q2_deg", b), ("q3_deg", c)):
            _check_angle(n, raw)
        _check_move(move)
        return JointTargets(a / 100, b / 100, c / 100, move)
    if code is Cmd.SET_GAINS:
        kp, kd, joints = _GAINS.unpack(payload)
        for n, raw in (("kp", kp), ("kd", kd)):
            if raw > GAIN_RAW_MAX:
                raise PayloadRange(n, raw / 256, f"[0, {GAIN_RAW_MAX / 256}]")
        if not 1 <= joints <= 0b111:
            raise PayloadRange("joints", joints, "1..7 (bit mask of q1..q3)")
        return SetGains(kp / 256, kd / 256, joints)
    if code is Cmd.SET_WATCHDOG:
        (ms,) = _WATCHDOG.unpack(payload)
        if ms > WATCHDOG_MS_MAX:
            raise PayloadRange("timeout_ms", ms, f"[0, {WATCHDOG_MS_MAX}] ms")
        return SetWatchdog(ms)
    raise ValueError(f"no payload layout for {code!r}")


# ---- the response ------------------------------------------------------------------

@dataclass(frozen=True)
class Status:
    """A decoded response (P6.1): what became of the frame answered, and the leg's state
    when this response was loaded."""

    seq: int                  # sequence number of the frame answered (as received)
    leg: int                  # leg-ID echo, 1..6
    command: int              # command byte of the frame answered (raw: may be unknown)
    result: Result
    flags: Flag
    crc_errors: int           # saturating at 255 on the wire
    rejects: int              # other rejected frames, saturating at 255
    q_cdeg: tuple[int, int, int]   # measured joint angles, 0.01 deg

    @property
    def q_deg(self) -> tuple[float, float, float]:
        return tuple(v / 100 for v in self.q_cdeg)  # type: ignore[return-value]


STATUS_PAYLOAD = struct.Struct(">BBBBBhhh")     # cmd, result, flags, crc_err, rejects, q1..q3
