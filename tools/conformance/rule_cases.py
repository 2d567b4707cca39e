"""Coverage by rule: each numeric rule of docs/protocol.md probed at, below and above its
boundaries, each stateful rule across the sequences that change the state, and the
trajectory rules P5.3.1 (streaming) and P5.3.2 (touchdown).

The sweeps (every byte count, every sequence jump, every version byte, command code,
data ID, single-bit error, length field and padding byte) check verdicts and counters
only, so they send one frame a quantum (1 ms): P1.5's 10 ms is the master's schedule, and
a leg takes a frame at whatever tick it arrives. A rejected frame that never reaches the
sequence check (byte count, CRC, version) carries the seq the next good frame will use,
so the leg's reference and the master's counter stay together however many there are.

Registered into leg_cases.CASES where leg_cases imports this module (before the cases
that leave gains RESET does not restore).
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass
from typing import Callable

from mrowa.cluster import runsetup
from mrowa.cluster.options import RunOptions
from mrowa.firmware import kinematics
from mrowa.firmware.leg.servo import COUNTS_PER_RAD
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.frames import request_data_id
from mrowa.tools.conformance.bench import Bench
from mrowa.tools.conformance.leg_cases import (CASES, HOLD_MAX_NM, MOVE_MS, MS, PUSH_MIN_NM,
                                               TARGET_DEG, Case,
                                               F, R, _corrupt, _joint_move, _jt_payload,
                                               _pushing, _torque_on_holding, case)
from mrowa.tools.conformance.scoreboard import Scoreboard
from mrowa.tools.conformance.stand import CLAMP_DEG

QUICK_NS = 1 * MS                     # verdict sweeps: a frame a quantum
PAYLOAD_FIELD = 11                    # request bytes 4…14 (P2.1)
HARNESS_GAINS = (32.0, 3.0)           # kp, kd the gain cases leave on every joint
ANGLE_MAX_CDEG = 18000                # P5.4: |q| ≤ 180.00°
MOVE_MS_MAX = 10_000                  # P5.3, P5.4
WATCHDOG_MS_MAX = 10_000              # P5.8
GAIN_RAW_MAX = 0x7FFF                 # P5.6
REACH_MARGIN_DEG = 0.5                # a foot target this far inside/outside a joint's range
# the other joints' angles while one is at an end of its range: in IK's workspace (the foot
# in front of the coxa axis, docs/geometry.md) for every end
REACH_BASE_DEG = ((0.0, 30.0, -90.0), (0.0, 30.0, -60.0), (0.0, 30.0, -90.0))


# ---- what the harness knows of the leg: its geometry (docs/geometry.md) -----------------

@functools.lru_cache(maxsize=None)
def geometry(leg: int) -> kinematics.LegGeometry:
    """The leg's geometry in the run the harness writes (run.json: the default scenario)."""
    return runsetup.build(RunOptions()).scenario.geometry.leg(leg)


def ranges_cdeg(leg: int) -> list[tuple[int, int]]:
    """Each joint's range in 0.01°, rounded inward (the wire's unit, P2.2)."""
    return [(math.ceil(round(math.degrees(lo) * 100, 6)), math.floor(round(math.degrees(hi) * 100, 6)))
            for lo, hi in geometry(leg).joint_ranges_rad]


def foot_mm(leg: int, q_deg) -> tuple[float, float, float]:
    """Eq. (2): the foot in O_i for joint angles in degrees, on the wire's 0.1 mm grid."""
    p = kinematics.fk(geometry(leg), [math.radians(v) for v in q_deg])
    return tuple(round(float(v), 1) for v in p)


def reach_rows(leg: int) -> list[tuple[str, tuple[float, float, float], bool]]:
    """FOOT_TARGETs just inside and just outside each end of each joint's range (the
    other joints at REACH_BASE_DEG): (label, target mm, reachable)."""
    rows = []
    for j, (lo, hi) in enumerate(geometry(leg).joint_ranges_rad):
        for end, bound in (("low", math.degrees(lo)), ("high", math.degrees(hi))):
            inward = 1.0 if end == "low" else -1.0
            for inside in (True, False):
                q = list(REACH_BASE_DEG[j])
                q[j] = bound + inward * REACH_MARGIN_DEG * (1 if inside else -1)
                rows.append((f"q{j + 1} {'inside' if inside else 'outside'} its {end} end "
                             f"({q[j]:+.1f}°)", foot_mm(leg, q), inside))
    return rows


def _start(b: Bench) -> None:
    """sync(), and the harness's gains on every joint (an earlier case may have left
    others: RESET does not restore gains, P5.9)."""
    b.sync()
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    b.send(C.Nop())


def _wait(b: Bench, ms: int) -> None:
    """Time passes with a NOP every frame period (the watchdog fed)."""
    for _ in range(ms // 10):
        b.send(C.Nop())


def _expect(sb: Scoreboard, where: str, st: C.Status | None, **kw) -> None:
    sb.response(where, st, **kw)


def _quick(b: Bench, frame: bytes):
    return b.frame(frame, period_ns=QUICK_NS)


def _due(b: Bench, cmd: C.Command) -> bytes:
    """A request carrying the seq the next good frame takes (the counter not advanced)."""
    return b.codec.encode_request(b.leg, b.seq, cmd)


def _fetch(b: Bench) -> None:
    """One more NOP, so the last frame's answer has been clocked out."""
    _quick(b, b.request(C.Nop()))


# ---- every byte count ---------------------------------------------------------------

@case("P4.2", "every byte count 0…N+1: LENGTH_ERROR except N; seq and command echoed "
              "only from a frame long enough to hold them (P2.3); never applied",
      also=("P2.3", "P4.1", "P6.4"))
def case_frame_lengths(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    n = b.codec.frame_len
    rejects = 0
    rows = []
    for length in range(n + 2):
        if length == n:
            continue
        full = _due(b, _joint_move())
        frame = full[:length] if length < n else full + b"\x00"
        x = _quick(b, frame)
        y = _quick(b, b.request(C.Nop()))
        _quick(b, b.request(C.Nop()))           # a full transfer clocks out y's answer
        rejects += 1
        rows.append((length, frame, x, y, rejects))
    _fetch(b)
    for length, frame, x, y, k in rows:
        _expect(sb, f"answer to {length} bytes", b.answer(x), result=R.LENGTH_ERROR,
                seq=frame[2] if length > 2 else 0, command=frame[3] if length > 3 else 0,
                rejects=k, crc_errors=0, flags_set=F.RX_ERROR | F.TORQUE_ENABLED,
                flags_clear=F.MOVING)
        _expect(sb, f"the good frame after {length} bytes (in order)", b.answer(y),
                result=R.OK, seq=y.mosi[2], flags_clear=F.MOVING)
    sb.torque_below("after every byte count", b.monitor.last_torque(), HOLD_MAX_NM)
    x = b.send(_joint_move())
    b.send(C.Nop())
    _expect(sb, f"the full {n} bytes", b.answer(x), result=R.OK, flags_set=F.MOVING)
    _pushing(b, sb, "the full frame applied")


# ---- every sequence jump ---------------------------------------------------------------

def seq_class(delta: int) -> C.Result:
    """P7.3, P7.4: the result of a frame whose seq is `delta` past the last accepted."""
    if delta == 0:
        return R.REPEATED_SEQ
    if delta == 1:
        return R.OK
    return R.OK_SOME_LOST if delta <= 16 else R.WRONG_SEQ


@case("P7.3", "every sequence jump Δ = 0…255 from every kind of reference: 0 "
              "REPEATED_SEQ (reference kept), 1 OK, 2…16 OK_SOME_LOST (applied), 17…255 "
              "WRONG_SEQ (the leg resynchronises to it); the next frame after each in order",
      also=("P7.4", "P4.5"))
def case_seq_deltas(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    torque = False
    rejects = 0
    rows = []
    for delta in range(256):
        ref = b.seq
        _quick(b, b.request(C.Nop()))                       # accepted at ref
        s = (ref + delta) & 0xFF
        # a torque toggle: its flag in the answer shows whether it was applied
        cmd = C.TorqueDisable() if torque else C.TorqueEnable()
        x = _quick(b, b.codec.encode_request(b.leg, s, cmd))
        want = seq_class(delta)
        if want.accepted:
            torque = not torque
        else:
            rejects += 1
        b.seq = (ref + 1 if delta == 0 else s + 1) & 0xFF   # in order with the new reference
        y = _quick(b, b.request(C.Nop()))
        rows.append((delta, s, cmd, x, y, want, torque, rejects))
    _fetch(b)
    for delta, s, cmd, x, y, want, on, k in rows:
        flags = {"flags_set": F.TORQUE_ENABLED} if on else {"flags_clear": F.TORQUE_ENABLED}
        _expect(sb, f"Δ = {delta} (seq {s})", b.answer(x), result=want, seq=s,
                command=int(cmd.code), rejects=k, **flags)
        _expect(sb, f"the next in order after Δ = {delta}", b.answer(y), result=R.OK,
                seq=y.mosi[2])


# ---- every version byte, command code, data ID, single-bit error ------------------------

def _none_applied(b: Bench, sb: Scoreboard, good) -> None:
    """After a sweep of rejected frames: the good frame sent after them is taken in
    order, and none of the rejected ones moved the leg."""
    _expect(sb, "the good frame after them (in order)", b.answer(good), result=R.OK)
    sb.torque_below("none applied", b.monitor.last_torque(), HOLD_MAX_NM)


@case("P4.4", "every version byte but 0x01, with a good CRC: VERSION_ERROR, counted "
              "(to 255), the sequence untouched", also=("P2.1",))
def case_version_bytes(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    rows = []
    for k, version in enumerate(v for v in range(256) if v != 1):
        rows.append((version, _quick(b, b.raw(2, _jt_payload(), version=version, seq=b.seq)),
                     min(k + 1, 255)))
    y = _quick(b, b.request(C.Nop()))
    _fetch(b)
    for version, x, k in rows:
        _expect(sb, f"version {version:#04x}", b.answer(x), result=R.VERSION_ERROR,
                rejects=k, crc_errors=0, flags_clear=F.MOVING)
    _none_applied(b, sb, y)


@case("P4.6", "every undefined command code 0x0B…0xFF: UNKNOWN_COMMAND, counted (to "
              "255), seq and command echoed, in sequence (P7.5)", also=("P5.1", "P6.4", "P7.5"))
def case_command_codes(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    rows = [(code, _quick(b, b.raw(code, _jt_payload()))) for code in range(0x0B, 0x100)]
    y = _quick(b, b.request(C.Nop()))
    _fetch(b)
    for k, (code, x) in enumerate(rows, 1):
        _expect(sb, f"command {code:#04x}", b.answer(x), result=R.UNKNOWN_COMMAND,
                seq=x.mosi[2], command=code, rejects=min(k, 255), flags_clear=F.MOVING)
    _none_applied(b, sb, y)


@case("P2.4", "a frame sealed with every data ID but the leg's own request ID (every "
              "other leg's, every response ID): CRC_ERROR, counted in crc_errors (to 255)",
      also=("P4.3",))
def case_data_ids(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    own = request_data_id(b.leg)
    rows = []
    for k, did in enumerate(d for d in range(256) if d != own):
        data = _due(b, _joint_move())[:15]
        rows.append((did, _quick(b, b.codec.seal(did, data)), min(k + 1, 255)))
    y = _quick(b, b.request(C.Nop()))
    _fetch(b)
    for did, x, k in rows:
        _expect(sb, f"data ID {did:#04x}", b.answer(x), result=R.CRC_ERROR, crc_errors=k,
                rejects=0, flags_clear=F.MOVING)
    _none_applied(b, sb, y)


@case("P4.3", "every single-bit error of the frame, CRC field included: CRC_ERROR, "
              "counted in crc_errors, never applied", also=("P4.1",))
def case_crc_every_bit(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    rows = []
    for bit in range(8 * b.codec.frame_len):
        rows.append((bit, _quick(b, _corrupt(_due(b, _joint_move()), bit))))
    y = _quick(b, b.request(C.Nop()))
    _fetch(b)
    for k, (bit, x) in enumerate(rows, 1):
        _expect(sb, f"bit {bit} flipped", b.answer(x), result=R.CRC_ERROR,
                crc_errors=min(k, 255), rejects=0, flags_clear=F.MOVING)
    _none_applied(b, sb, y)


# ---- every length field and padding byte ----------------------------------------------

def _valid(code: C.Cmd, leg: int) -> C.Command:
    """A valid command of each code, harmless on the clamp (for the padding rows)."""
    return {
        C.Cmd.FOOT_TARGET: C.FootTarget(*foot_mm(leg, CLAMP_DEG), MOVE_MS),
        C.Cmd.JOINT_TARGETS: _joint_move(),
        C.Cmd.SET_GAINS: C.SetGains(*HARNESS_GAINS, 0b111),
        C.Cmd.SET_WATCHDOG: C.SetWatchdog(50),
    }.get(code) or C.unpack(code, b"")


@case("P4.6", "every command with its length field one below, one above, 11, 12 and "
              "255: LENGTH_ERROR, in sequence, not applied", also=("P5.1", "P7.5"))
def case_length_fields(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    rows = []
    for code in C.Cmd:
        n = C.PAYLOAD_LEN[code]
        payload = C.pack(_valid(code, b.leg))
        for length in sorted({n - 1, n + 1, PAYLOAD_FIELD, PAYLOAD_FIELD + 1, 255} - {n, -1}):
            rows.append((code, length, _quick(b, b.raw(int(code), payload, length=length))))
    y = _quick(b, b.request(C.Nop()))
    _fetch(b)
    for k, (code, length, x) in enumerate(rows, 1):
        _expect(sb, f"{code.name} with length field {length}", b.answer(x),
                result=R.LENGTH_ERROR, rejects=min(k, 255),
                flags_set=F.TORQUE_ENABLED, flags_clear=F.MOVING | F.ESTOP)
    _none_applied(b, sb, y)


@case("P4.6", "every command with each padding byte after its payload nonzero: "
              "LENGTH_ERROR, not applied (an EMERGENCY_STOP or TORQUE_DISABLE neither)",
      also=("P5.1",))
def case_padding_bytes(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    rows = []
    for code in C.Cmd:
        n = C.PAYLOAD_LEN[code]
        payload = C.pack(_valid(code, b.leg))
        for pos in range(n, PAYLOAD_FIELD):
            field = bytearray(payload.ljust(PAYLOAD_FIELD, b"\0"))
            field[pos] = 0x01 if pos % 2 else 0x80
            rows.append((code, pos, _quick(b, b.raw(int(code), bytes(field), length=n))))
    y = _quick(b, b.request(C.Nop()))
    _fetch(b)
    for k, (code, pos, x) in enumerate(rows, 1):
        _expect(sb, f"{code.name} with byte {4 + pos} nonzero", b.answer(x),
                result=R.LENGTH_ERROR, rejects=min(k, 255),
                flags_set=F.TORQUE_ENABLED, flags_clear=F.MOVING | F.ESTOP)
    _none_applied(b, sb, y)


# ---- value ranges at their boundaries ------------------------------------------------

@dataclass(frozen=True)
class Bound:
    label: str
    build: Callable[[Bench], bytes]
    result: C.Result
    motion: bool = False              # an accepted motion: MOVING, then HOLD
    push: bool = False                # …short enough to push the clamp by the next frame


def _jt(q_cdeg, move=MOVE_MS):
    return lambda b: b.raw(2, _jt_payload(q_cdeg, move))


def _ft(p_mm, move=MOVE_MS):
    return lambda b: b.raw(1, struct.pack(">hhhH", *(int(round(v * 10)) for v in p_mm), move))


def _clamp_cdeg():
    return [int(round(v * 100)) for v in CLAMP_DEG]


def _move_rows(leg: int) -> list[Bound]:
    jt = [_clamp_cdeg()[0] + 500, _clamp_cdeg()[1] + 500, _clamp_cdeg()[2] + 500]
    ft = foot_mm(leg, (CLAMP_DEG[0] + 5, CLAMP_DEG[1] + 5, CLAMP_DEG[2] + 5))
    rows = []
    for name, mk in (("JOINT_TARGETS", lambda m: _jt(jt, m)), ("FOOT_TARGET", lambda m: _ft(ft, m))):
        for move, ok in ((0, False), (1, True), (MOVE_MS_MAX, True), (MOVE_MS_MAX + 1, False),
                         (0xFFFF, False)):
            rows.append(Bound(f"{name} move_ms {move}", mk(move),
                              R.OK if ok else R.OUT_OF_RANGE, motion=ok, push=ok and move <= MOVE_MS))
    return rows


def _joint_rows(leg: int) -> list[Bound]:
    rows = []
    for j, (lo, hi) in enumerate(ranges_cdeg(leg)):
        for v, ok in ((lo - 1, False), (lo, True), (hi, True), (hi + 1, False)):
            q = _clamp_cdeg()
            q[j] = v
            rows.append(Bound(f"JOINT_TARGETS q{j + 1} = {v / 100:.2f}°", _jt(q),
                              R.OK if ok else R.OUT_OF_RANGE, motion=ok, push=ok))
        for v in (-ANGLE_MAX_CDEG - 1, ANGLE_MAX_CDEG + 1, -0x8000, 0x7FFF):
            q = _clamp_cdeg()
            q[j] = v
            rows.append(Bound(f"JOINT_TARGETS q{j + 1} = {v / 100:.2f}°", _jt(q), R.OUT_OF_RANGE))
    return rows


def _reach_bounds(leg: int) -> list[Bound]:
    return [Bound(f"FOOT_TARGET {label} {p}", _ft(p), R.OK if ok else R.UNREACHABLE, motion=ok,
                  push=ok)
            for label, p, ok in reach_rows(leg)]


def _watchdog_rows(leg: int) -> list[Bound]:
    return [Bound(f"SET_WATCHDOG {ms}", (lambda m: lambda b: b.raw(0x0A, struct.pack(">H", m)))(ms),
                  R.OK if ms <= WATCHDOG_MS_MAX else R.OUT_OF_RANGE)
            for ms in (0, 1, WATCHDOG_MS_MAX, WATCHDOG_MS_MAX + 1, 0xFFFF)]


def _bounds_case(rows_for: Callable[[int], list[Bound]]):
    def run(b: Bench, sb: Scoreboard, seed: int) -> None:
        _start(b)
        _torque_on_holding(b)
        rejects = 0
        for row in rows_for(b.leg):
            x = b.frame(row.build(b))
            y = b.send(C.Nop())
            rejects += not row.result.accepted
            if row.result.accepted:
                moving = {"flags_set": F.MOVING} if row.motion else {}
            else:
                moving = {"flags_clear": F.MOVING}
            _expect(sb, row.label, b.answer(x), result=row.result, seq=x.mosi[2],
                    command=x.mosi[3], rejects=rejects, **moving)
            if not row.result.accepted:
                sb.torque_below(f"{row.label}: not applied", b.monitor.last_torque(), HOLD_MAX_NM)
            elif row.push:
                sb.true(f"{row.label}: joint torques",
                        max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
                        f"expected some joint to push ≥ {PUSH_MIN_NM} N·m, got "
                        f"{b.monitor.last_torque()}")
            _expect(sb, f"after {row.label}", b.answer(y), result=R.OK)
            b.send(C.Hold())
            b.send(C.SetWatchdog(50))
    return run


for _name, _clause, _title, _rows in (
        ("move_ms_bounds", "P4.7", "move_ms 0, 1, 10 000, 10 001, 65 535 through JOINT_TARGETS "
         "and FOOT_TARGET: [1, 10 000] accepted and applied, the rest OUT_OF_RANGE", _move_rows),
        ("joint_range_bounds", "P4.7", "JOINT_TARGETS with each joint 0.01° outside, at, and at "
         "the other end of its range, and past ±180.00°: OUT_OF_RANGE outside, accepted inside",
         _joint_rows),
        ("reach_bounds", "P4.7", "FOOT_TARGETs 0.5° inside and outside each end of each "
         "joint's range (Eq. (2) of the clamp's angles): accepted inside, UNREACHABLE outside",
         _reach_bounds),
        ("watchdog_bounds", "P5.8", "SET_WATCHDOG 0, 1, 10 000 accepted; 10 001, 65 535 "
         "OUT_OF_RANGE", _watchdog_rows)):
    CASES.append(Case(_name, _clause, _title, _bounds_case(_rows),
                      also=("P5.3", "P5.4") if _clause == "P4.7" else ("P4.7",)))


# ---- the watchdog: when it fires, what feeds it ---------------------------------------

def _quantum_torque(b: Bench, start_ns: int):
    """The joint torques the node returned for the quantum starting at start_ns."""
    for smp in b.monitor.samples:
        if smp.t_ns - b.quantum_ns == start_ns:
            return smp.torque_nm
    return None


WATCHDOG_GAINS = (8.0, 3.0)    # a push gentle enough to stall for a second without tripping
WATCHDOG_PUSH_DEG = 1.0


@case("P8.2", "the watchdog fires T ms after the last good frame (T = 3, 20, the default "
              "50 and 1000 ms): the leg pushing a target 1° away (kp 8) pushes as hard in "
              "the quantum from T − 1 ms as two before, and holds in the one from T + 1 ms",
      also=("P8.1", "P5.8"))
def case_watchdog_timing(b: Bench, sb: Scoreboard, seed: int) -> None:
    for timeout in (3, 20, 50, 1000):
        _start(b)
        b.send(C.TorqueEnable())
        b.send(C.SetGains(*WATCHDOG_GAINS, 0b111))
        if timeout != 50:
            b.send(C.SetWatchdog(timeout))
        b.frame(b.request(C.JointTargets(*[v + WATCHDOG_PUSH_DEG for v in CLAMP_DEG], 20)),
                period_ns=QUICK_NS)
        for _ in range(40):                      # fed every quantum while the push settles
            _quick(b, b.request(C.Nop()))
        x = b.transfer(b.request(C.Nop()))
        b.idle_ns((timeout + 3) * MS - b.quantum_ns)
        early = _quantum_torque(b, x.t_ns + (timeout - 3) * MS)
        before = _quantum_torque(b, x.t_ns + (timeout - 1) * MS)
        after = _quantum_torque(b, x.t_ns + (timeout + 1) * MS)
        if early is None or before is None or after is None:
            sb.fail(f"watchdog {timeout} ms: no torque reported for the quanta around the timeout")
            continue
        sb.torque_towards(f"watchdog {timeout} ms: {timeout - 3} ms after the last frame",
                          early, (1, 1, 1), PUSH_MIN_NM)
        for j in range(3):
            sb.true(f"watchdog {timeout} ms: torque q{j + 1} {timeout - 1} ms after the last "
                    f"frame (not yet timed out)", before[j] >= 0.5 * early[j],
                    f"expected ≥ half of {early[j]:.3g} N·m, got {before[j]:.3g}")
        sb.torque_below(f"watchdog {timeout} ms: {timeout + 1} ms after the last frame (holding)",
                        after, HOLD_MAX_NM)
    _start(b)


@case("P8.2", "the watchdog holds the position measured when it fires, once: the clamp "
              "then moved 1° away (kp 8), the leg pushes back towards where it timed out, "
              "20 ms and 200 ms later, until a good frame", also=("P5.7",))
def case_watchdog_holds_once(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    b.send(C.TorqueEnable())
    b.send(C.SetGains(*WATCHDOG_GAINS, 0b111))
    b.send(C.Hold())
    b.idle_ns(70 * MS)                                # timed out at 50 ms: holding the clamp
    sb.torque_below("timed out at the clamp", b.monitor.last_torque(), HOLD_MAX_NM)
    b.stand.set_deg(*[v + WATCHDOG_PUSH_DEG for v in CLAMP_DEG])
    for after_ms in (20, 180):
        b.idle_ns(after_ms * MS)
        sb.torque_towards(f"pushed 1° away, silent: {after_ms} ms on, back towards where it "
                          f"timed out", b.monitor.last_torque(), (-1, -1, -1), PUSH_MIN_NM)
    x = b.send(C.Hold())                              # a good frame: hold here now (P5.7)
    b.send(C.Nop())
    _expect(sb, "HOLD after the timeout", b.answer(x), result=R.OK, flags_set=F.WATCHDOG)
    sb.torque_below("HOLD where the clamp is now", b.monitor.last_torque(), HOLD_MAX_NM)
    b.stand.set_deg(*CLAMP_DEG)
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    b.send(C.Hold())


@dataclass(frozen=True)
class Feed:
    name: str
    feeds: bool
    frame: Callable[[Bench], bytes]


def _wrong_seq(b: Bench) -> bytes:
    b.seq = (b.seq + 16) & 0xFF                 # Δ = 17 from the last (a WRONG_SEQ resyncs)
    return b.request(C.Nop())


def _skip_one(b: Bench) -> bytes:
    b.seq = (b.seq + 1) & 0xFF                  # Δ = 2
    return b.request(C.Nop())


FEEDS = [
    Feed("NOP in order", True, lambda b: b.request(C.Nop())),
    Feed("OK_SOME_LOST", True, _skip_one),
    Feed("UNKNOWN_COMMAND", True, lambda b: b.raw(0x0B)),
    Feed("OUT_OF_RANGE", True, lambda b: b.raw(2, _jt_payload(move=0))),
    Feed("LENGTH_ERROR (length field)", True, lambda b: b.raw(2, _jt_payload(), length=7)),
    Feed("CRC_ERROR", False, lambda b: _corrupt(b.request(C.Nop()), 40)),
    Feed("LENGTH_ERROR (byte count)", False, lambda b: b.request(C.Nop())[:10]),
    Feed("VERSION_ERROR", False, lambda b: b.raw(0, version=2)),
    Feed("REPEATED_SEQ", False, lambda b: b.request(C.Nop(), seq=(b.seq - 1) & 0xFF)),
    Feed("WRONG_SEQ", False, _wrong_seq),
]


@case("P7.5", "what feeds the watchdog: every frame that passes the sequence check (OK, "
              "OK_SOME_LOST, a content reject), and nothing else (CRC, byte count, version, "
              "REPEATED_SEQ, WRONG_SEQ): 70 ms of each with a 30 ms timeout",
      also=("P8.1", "P8.2"))
def case_watchdog_fed_by(b: Bench, sb: Scoreboard, seed: int) -> None:
    for row in FEEDS:
        _start(b)
        b.send(C.TorqueEnable())
        b.send(C.SetWatchdog(30))
        b.send(_joint_move(1000))
        for _ in range(7):
            b.frame(row.frame(b))
        if row.feeds:
            _pushing(b, sb, f"70 ms of {row.name}: still moving")
        else:
            sb.torque_below(f"70 ms of {row.name}: timed out, holding", b.monitor.last_torque(),
                            HOLD_MAX_NM)
        x = b.send(C.Nop())
        want = {"flags_clear": F.WATCHDOG} if row.feeds else {"flags_set": F.WATCHDOG}
        _expect(sb, f"after 70 ms of {row.name}", b.answer(x), **want)


# ---- stateful rules after each state-changing sequence ---------------------------------

@dataclass(frozen=True)
class State:
    name: str
    clause: str
    title: str
    prelude: Callable[[Bench], None]
    torque: bool                   # torque on after the prelude
    estop: bool = False
    crc_errors: int = 0
    rejects: int = 0
    rx_error: bool = False
    lost: bool = False             # the prelude's last frame took a seq the leg never accepted


def _bad(frame_of):
    def prelude(b: Bench) -> None:
        _torque_on_holding(b)
        b.frame(frame_of(b))
    return prelude


def _after_watchdog(b: Bench) -> None:
    _torque_on_holding(b)
    b.send(_joint_move(1000))
    b.idle_ns(70 * MS)


def _after_reject_cleared(b: Bench) -> None:
    _torque_on_holding(b)
    b.frame(b.raw(0x0B))
    b.send(C.ClearFaults())


STATES = [
    State("after_reset", "P5.9", "after RESET (torque was on): torque off, the rules in force",
          lambda b: (_torque_on_holding(b), b.send(C.Reset())), False),
    State("after_torque_on", "P5.5", "torque on", lambda b: _torque_on_holding(b), True),
    State("after_torque_off", "P5.5", "torque on, then off: targets accepted, no drive",
          lambda b: (_torque_on_holding(b), b.send(C.TorqueDisable())), False),
    State("after_crc_error", "P4.3", "after a CRC error",
          _bad(lambda b: _corrupt(b.request(_joint_move()), 50)), True, crc_errors=1,
          rx_error=True, lost=True),
    State("after_byte_count_error", "P4.2", "after a frame cut short",
          _bad(lambda b: b.request(_joint_move())[:12]), True, rejects=1, rx_error=True, lost=True),
    State("after_version_error", "P4.4", "after a VERSION_ERROR",
          _bad(lambda b: b.raw(2, _jt_payload(), version=0)), True, rejects=1, rx_error=True,
          lost=True),
    State("after_repeated_seq", "P7.3", "after a REPEATED_SEQ",
          _bad(lambda b: b.request(_joint_move(), seq=(b.seq - 1) & 0xFF)), True, rejects=1,
          rx_error=True),
    State("after_wrong_seq", "P7.4", "after a WRONG_SEQ (resynchronised)",
          _bad(lambda b: (setattr(b, "seq", (b.seq + 40) & 0xFF), b.request(_joint_move()))[1]),
          True, rejects=1, rx_error=True),
    State("after_unknown_command", "P4.6", "after an UNKNOWN_COMMAND", _bad(lambda b: b.raw(0x0C)),
          True, rejects=1, rx_error=True),
    State("after_length_field_error", "P4.6", "after a wrong length field",
          _bad(lambda b: b.raw(2, _jt_payload(), length=9)), True, rejects=1, rx_error=True),
    State("after_out_of_range", "P4.7", "after an OUT_OF_RANGE",
          _bad(lambda b: b.raw(2, _jt_payload(move=0))), True, rejects=1, rx_error=True),
    State("after_unreachable", "P4.7", "after an UNREACHABLE",
          _bad(lambda b: b.raw(1, struct.pack(">hhhH", 30000, 0, 0, 500))), True, rejects=1,
          rx_error=True),
    State("after_clear_faults", "P5.11", "after a reject and CLEAR_FAULTS: RX_ERROR clear, "
          "the count kept", _after_reject_cleared, True, rejects=1),
    State("after_watchdog_trip", "P8.2", "after a watchdog timeout (holding, torque on)",
          _after_watchdog, True),
    State("after_estop", "P8.5", "while the emergency stop is latched (a reject before it: "
          "RX_ERROR stays latched beside ESTOP)",
          lambda b: (_torque_on_holding(b), b.frame(b.raw(0x0B)), b.send(C.EmergencyStop())),
          False, estop=True, rejects=1, rx_error=True),
    State("after_estop_reset", "P5.9", "after EMERGENCY_STOP then RESET: released, torque off",
          lambda b: (_torque_on_holding(b), b.send(C.EmergencyStop()), b.send(C.Reset())), False),
]


def _state_case(s: State):
    def run(b: Bench, sb: Scoreboard, seed: int) -> None:
        _start(b)
        s.prelude(b)
        # the foot lands and lifts in every state (P5.3.2's touchdown rule runs in each)
        b.stand.foot_contact = True
        b.idle_ns(20 * MS)
        b.stand.foot_contact = False
        b.idle_ns(20 * MS)
        crc, rej = s.crc_errors, s.rejects
        fixed = F.TORQUE_ENABLED if s.torque else F(0)
        fixed |= F.ESTOP if s.estop else F(0)
        fixed |= F.RX_ERROR if s.rx_error else F(0)
        watched = F.TORQUE_ENABLED | F.ESTOP | F.RX_ERROR

        def check(where, x, result, **kw):
            _expect(sb, f"{s.name}: {where}", b.answer(x), result=result, crc_errors=crc,
                    rejects=rej, flags_set=fixed | kw.pop("also_set", F(0)),
                    flags_clear=watched & ~fixed | kw.pop("also_clear", F(0)), **kw)

        # 1: the next frame in order (one seq lost if the prelude's last frame never counted)
        x = b.send(C.Nop())
        check("a NOP", x, R.OK_SOME_LOST if s.lost else R.OK, seq=x.mosi[2])
        # 2: the same seq again: REPEATED_SEQ, counted, not applied (P7.3)
        x = b.frame(b.request(_joint_move(), seq=b.monitor.transfers[-1].mosi[2]))
        rej += 1
        fixed |= F.RX_ERROR
        check("the same seq again", x, R.REPEATED_SEQ, also_clear=F.MOVING)
        sb.torque_below(f"{s.name}: the repeated frame not applied", b.monitor.last_torque(),
                        HOLD_MAX_NM)
        # 3: a motion in order (the reference was kept): obeyed as the state says
        x = b.send(_joint_move())
        b.send(C.Nop())
        if s.estop:
            check("JOINT_TARGETS", x, R.ESTOP_LATCHED, also_clear=F.MOVING)
            sb.torque_zero(f"{s.name}: JOINT_TARGETS refused", b.monitor.last_torque())
        else:
            check("JOINT_TARGETS", x, R.OK, also_set=F.MOVING if s.torque else F(0))
            if s.torque:
                _pushing(b, sb, f"{s.name}: JOINT_TARGETS obeyed")
            else:
                sb.torque_zero(f"{s.name}: torque off", b.monitor.last_torque())
        # 4: a CRC error: counted in crc_errors, nothing else changes
        x = b.frame(_corrupt(_due(b, C.Hold()), 77))
        crc += 1
        check("a CRC error", x, R.CRC_ERROR)
        # 5: a jump of 3: OK_SOME_LOST, applied (HOLD)
        b.seq = (b.seq + 2) & 0xFF
        x = b.send(C.Hold())
        b.send(C.Nop())
        check("HOLD after a jump of 3", x, R.ESTOP_LATCHED if s.estop else R.OK_SOME_LOST,
              also_clear=F(0) if s.estop else F.MOVING)
        if s.torque:
            sb.torque_below(f"{s.name}: holding", b.monitor.last_torque(), HOLD_MAX_NM)
        else:
            sb.torque_zero(f"{s.name}: no drive", b.monitor.last_torque())
        # 6: torque off and not stopped: a target sent now is followed once enabled (P5.5)
        if not s.torque and not s.estop:
            b.send(_joint_move())
            x = b.send(C.TorqueEnable())
            b.send(C.Nop())
            fixed |= F.TORQUE_ENABLED
            check("TORQUE_ENABLE after a target sent with torque off", x, R.OK,
                  also_set=F.TORQUE_ENABLED)
            _pushing(b, sb, f"{s.name}: the target sent with torque off followed once enabled")
    return run


for _s in STATES:
    CASES.append(Case(_s.name, _s.clause, _s.title, _state_case(_s), also=("P7.3", "P2.1", "P6.5")))


# ---- P5.3: a target replaces the one in progress, whichever the command family ---------

@case("P5.3", "a new target replaces the one in progress: JOINT_TARGETS, FOOT_TARGET, "
              "JOINT_TARGETS, FOOT_TARGET, FOOT_TARGET in turn, each accepted while the "
              "one before is moving and pushing the clamped joints its own way", also=("P5.4", "P5.3.1"))
def case_targets_replace(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    _torque_on_holding(b)
    back = C.FootTarget(*foot_mm(b.leg, [v - 10.0 for v in CLAMP_DEG]), MOVE_MS)
    back2 = C.FootTarget(*foot_mm(b.leg, [v - 12.0 for v in CLAMP_DEG]), MOVE_MS)
    for k, (cmd, sign) in enumerate(((_joint_move(), 1), (back, -1), (_joint_move(), 1),
                                     (back, -1), (back2, -1)), 1):
        x = b.send(cmd)
        b.send(C.Nop())
        _expect(sb, f"target {k} ({type(cmd).__name__})", b.answer(x), result=R.OK,
                flags_set=F.MOVING)
        _wait(b, 50)                     # the move done: the clamp against its target
        sb.torque_towards(f"target {k} ({type(cmd).__name__}) replaced the one before",
                          b.monitor.last_torque(), (sign,) * 3, PUSH_MIN_NM)
    b.send(C.Hold())


# ---- P5.3.2 touchdown ----------------------------------------------------------------

def _set_foot(b: Bench, down: bool) -> None:
    b.stand.foot_contact = down
    _wait(b, 20)                        # past any debounce


@case("P5.3.2", "touchdown: with the switch closed a FOOT_TARGET below the floor (where "
                "it closed) is taken at the floor; one above is followed; the floor ends "
                "when the switch opens", also=("P5.3", "P6.5"))
def case_touchdown_floor(b: Bench, sb: Scoreboard, seed: int) -> None:
    x0, y0, z0 = foot_mm(b.leg, CLAMP_DEG)
    below = C.FootTarget(x0, y0, z0 - 20.0, MOVE_MS)
    _start(b)
    _torque_on_holding(b)
    b.send(below)                                   # switch open: pushed down
    _wait(b, 50)
    sb.true("switch open, target 20 mm below: joint torques",
            max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
            f"expected some joint to push ≥ {PUSH_MIN_NM} N·m, got {b.monitor.last_torque()}")
    b.send(C.Hold())
    _set_foot(b, True)
    b.send(C.Hold())
    for k in (1, 2):
        x = b.send(below)
        _wait(b, 50)
        _expect(sb, f"switch closed: target {k} 20 mm below the floor", b.answer(x), result=R.OK,
                flags_set=F.FOOT_CONTACT | F.TORQUE_ENABLED)
        sb.torque_below(f"switch closed: target {k} taken at the floor", b.monitor.last_torque(),
                        HOLD_MAX_NM)
    b.send(C.FootTarget(x0, y0, z0 + 20.0, MOVE_MS))
    _wait(b, 30)
    sb.true("switch closed, target 20 mm above: joint torques",
            max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
            f"expected some joint to push ≥ {PUSH_MIN_NM} N·m, got {b.monitor.last_torque()}")
    b.send(below)                                   # the floor outlives a target above it
    _wait(b, 50)
    sb.torque_below("switch still closed, the target below again: at the floor",
                    b.monitor.last_torque(), HOLD_MAX_NM)
    b.send(C.Hold())
    _set_foot(b, False)
    b.send(C.Hold())
    b.send(below)
    _wait(b, 50)
    sb.true("switch open again, target below: joint torques",
            max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
            f"expected the floor gone: some joint pushing ≥ {PUSH_MIN_NM} N·m, got "
            f"{b.monitor.last_torque()}")
    b.send(C.Hold())


@case("P5.3.2", "touchdown: the switch closing while the foot target being followed lies "
                "below cuts the move short (at the touchdown height within 30 ms); a move "
                "up, or a JOINT_TARGETS move, goes on",
      also=("P5.3",))
def case_touchdown_cuts_move(b: Bench, sb: Scoreboard, seed: int) -> None:
    x0, y0, z0 = foot_mm(b.leg, CLAMP_DEG)
    _start(b)
    _torque_on_holding(b)
    b.send(C.FootTarget(x0, y0, z0 - 20.0, 400))
    _wait(b, 30)
    sb.true("moving down, switch open: joint torques",
            max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
            f"expected some joint to push ≥ {PUSH_MIN_NM} N·m, got {b.monitor.last_torque()}")
    b.stand.foot_contact = True
    for _ in range(6):
        b.send(C.Nop())                               # 60 ms: debounce + 30 ms
    sb.torque_below("60 ms after the switch closed (stopped at touchdown)",
                    b.monitor.last_torque(), HOLD_MAX_NM)
    b.send(C.Hold())
    _set_foot(b, False)
    # a move upwards is not cut when the switch closes: only a target below the touchdown
    b.send(C.FootTarget(x0, y0, z0 + 20.0, 400))
    _wait(b, 30)
    b.stand.foot_contact = True
    _wait(b, 60)
    sb.true("moving up when the switch closes: joint torques",
            max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
            f"expected the move up to go on (some joint ≥ {PUSH_MIN_NM} N·m), got "
            f"{b.monitor.last_torque()}")
    b.send(C.Hold())
    _set_foot(b, False)
    # nor is a joint move: the rule is the foot target's
    b.send(_joint_move(400))
    _wait(b, 30)
    b.stand.foot_contact = True
    _wait(b, 60)
    _pushing(b, sb, "a JOINT_TARGETS move when the switch closes: goes on")
    b.send(C.Hold())
    _set_foot(b, False)


SINK_GAINS = (4.0, 3.0)       # a P term soft enough that 5 mm and 20 mm push differently


def _steady_torque(b: Bench, target: C.FootTarget, wait_ms: int = 80):
    b.send(target)
    _wait(b, wait_ms)
    tau = b.monitor.last_torque()
    b.send(C.Hold())
    return tau


@case("P5.3.2", "touchdown: standing, a target 40 mm down (over 2 s) a second after the last "
                "sinks the floor by 5 mm (5 mm/s over the second), no more, no less: the leg "
                "pushes as it does towards a free target 5 mm down, not 0, 10 or 20 mm",
      also=("P5.3", "P5.6"))
def case_touchdown_sink(b: Bench, sb: Scoreboard, seed: int) -> None:
    x0, y0, z0 = foot_mm(b.leg, CLAMP_DEG)
    _start(b)
    _torque_on_holding(b)
    b.send(C.SetGains(*SINK_GAINS, 0b111))
    ref = {dz: _steady_torque(b, C.FootTarget(x0, y0, z0 - dz, MOVE_MS)) for dz in (5.0, 10.0, 20.0)}
    ref[0.0] = (0.0, 0.0, 0.0)
    _set_foot(b, True)
    b.send(C.Hold())
    b.send(C.FootTarget(x0, y0, z0, MOVE_MS))           # at the floor
    _wait(b, 1000)
    tau = _steady_torque(b, C.FootTarget(x0, y0, z0 - 40.0, 2000), 2100)
    dist = {dz: math.dist(tau, r) for dz, r in ref.items()}
    sb.true("a second after the last target, 40 mm down: the floor sank 5 mm",
            min(dist, key=dist.get) == 5.0,
            f"expected the torques of a target 5 mm down {_fmt(ref[5.0])}, not those of 0 mm "
            f"{_fmt(ref[0.0])}, 10 mm {_fmt(ref[10.0])} or 20 mm {_fmt(ref[20.0])}; got {_fmt(tau)}")
    _set_foot(b, False)
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))


def _fmt(tau) -> str:
    return "(" + ", ".join(f"{t:+.3g}" for t in tau) + ") N·m"


@case("P5.3.2", "touchdown from power-on: the foot already down for 0.3 s, the first "
                "FOOT_TARGET, 20 mm below over 400 ms, is taken at the floor, not below it "
                "(no target before it: none went down, the floor does not sink)",
      fresh=True, also=("P8.6",))
def case_touchdown_first_target(b: Bench, sb: Scoreboard, seed: int) -> None:
    x0, y0, z0 = foot_mm(b.leg, CLAMP_DEG)
    b.stand.foot_contact = True
    b.idle_ns(300 * MS)           # the watchdog is not armed before the first frame (P8.1)
    b.send(C.TorqueEnable())
    # a sink of 5 mm/s over the 0.3 s since the touchdown would allow 1.5 mm: a leg that
    # counted a first target as having gone down sinks
    x = b.send(C.FootTarget(x0, y0, z0 - 20.0, 400))
    _wait(b, 450)
    _expect(sb, "the first FOOT_TARGET", b.answer(x), result=R.OK, flags_set=F.FOOT_CONTACT)
    sb.torque_below("taken at the floor", b.monitor.last_torque(), HOLD_MAX_NM)
    b.send(C.Hold())
    _set_foot(b, False)


# ---- P5.3.1 streaming (gains: D only, so the torque on the clamp is the seek velocity) ---

STREAM_ROWS = [          # (ms between the two targets, the second's move_ms, a stream)
    (10, 40, True), (45, 40, False), (30, 31, True), (30, 30, False), (1, 40, True),
]
STREAM_KD = 10.0
STREAM_STEP_DEG = 2.0


@case("P5.3.1", "streaming: a FOOT_TARGET less than its move_ms after the previous ends "
                "its segment at the chord velocity (kp 0: the clamp's torque is the seek "
                "velocity, high to the segment's end), otherwise at rest; the segment stops "
                "at its end", also=("P5.3", "P5.6"))
def case_streaming(b: Bench, sb: Scoreboard, seed: int) -> None:
    q = CLAMP_DEG
    a = foot_mm(b.leg, [v + STREAM_STEP_DEG for v in q])
    c = foot_mm(b.leg, [v + 2 * STREAM_STEP_DEG for v in q])
    for gap_ms, move_ms, stream in STREAM_ROWS:
        _start(b)
        _torque_on_holding(b)
        b.send(C.SetGains(0.0, STREAM_KD, 0b111))
        b.frame(b.request(C.FootTarget(*a, 40)), period_ns=gap_ms * MS)
        x = b.frame(b.request(C.FootTarget(*c, move_ms)), period_ns=(move_ms + 5) * MS)
        seg = [s.torque_nm for s in b.monitor.samples if x.t_ns < s.t_ns <= x.t_ns + move_ms * MS]
        row = f"second target {gap_ms} ms after the first, move_ms {move_ms}"
        for j in range(3):
            tau = [t[j] for t in seg]
            peak = max(tau)
            end = sum(tau[-3:-1]) / 2
            if peak < PUSH_MIN_NM:
                sb.fail(f"{row}: torque q{j + 1}: expected a push ≥ {PUSH_MIN_NM} N·m, peak {peak:.4g}")
                continue
            if stream:
                sb.true(f"{row} (a stream): torque q{j + 1} at the segment's end", end >= 0.5 * peak,
                        f"expected ≥ half its peak {peak:.3g} N·m (ends at the chord velocity), got {end:.3g}")
            else:
                sb.true(f"{row} (not a stream): torque q{j + 1} at the segment's end", end <= 0.2 * peak,
                        f"expected ≤ a fifth of its peak {peak:.3g} N·m (ends at rest), got {end:.3g}")
        sb.torque_below(f"{row}: 5 ms after the segment's end", b.monitor.last_torque(), HOLD_MAX_NM)
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    b.send(C.Hold())


def _at_range_end(leg: int, j: int, high: bool) -> tuple[float, float, float]:
    """A FOOT_TARGET (0.1 mm grid) whose IK puts joint j inside its range but past the
    last whole encoder count (P8.4's rounding inward): at the range's end, reachable."""
    g = geometry(leg)
    lo, hi = g.joint_ranges_rad[j]
    last = (math.floor(hi * COUNTS_PER_RAD) if high else math.ceil(lo * COUNTS_PER_RAD)) / COUNTS_PER_RAD
    q = list(STREAM_END_BASE_DEG)
    q[j] = math.degrees((hi if high else lo) + (last - (hi if high else lo)) / 2)
    x, y, z = foot_mm(leg, q)
    for d in sorted(((dx, dy) for dx in range(-3, 4) for dy in range(-3, 4)),
                    key=lambda d: abs(d[0]) + abs(d[1])):
        p = (round(x + d[0] / 10, 1), round(y + d[1] / 10, 1), z)
        try:
            qj = kinematics.ik(g, p)[j]
        except kinematics.KinematicsError:
            continue
        if (qj > last) if high else (qj < last):
            return p
    raise ValueError(f"leg {leg}: no grid point past q{j + 1}'s last count")


STREAM_END_BASE_DEG = (0.0, 30.0, -90.0)     # q2, q3 while q1 streams to an end of its range
# (label, the range's high end?, the second target at the end? else 0.5° inside it)
STREAM_END_ROWS = [("to q1's high end", True, True), ("to 0.5° inside q1's high end", True, False),
                   ("to q1's low end", False, True), ("to 0.5° inside q1's low end", False, False)]


@case("P5.3.1", "streaming to a range's end: a stream whose target puts a joint at an end "
                "of its range (past its last whole count, P8.4) ends that joint's segment "
                "at rest; one 0.5° inside ends at the chord velocity (kp 0: the clamp's "
                "torque is the seek velocity)", also=("P5.3", "P8.4"))
def case_streaming_to_range_end(b: Bench, sb: Scoreboard, seed: int) -> None:
    lo, hi = (math.degrees(v) for v in geometry(b.leg).joint_ranges_rad[0])
    for label, high, at_end in STREAM_END_ROWS:
        bound, sign = (hi, 1) if high else (lo, -1)
        base = list(STREAM_END_BASE_DEG)
        _start(b)
        b.stand.set_deg(bound - sign * 2 * STREAM_STEP_DEG, base[1], base[2])
        _torque_on_holding(b)
        b.send(C.SetGains(0.0, STREAM_KD, 0b111))
        a = foot_mm(b.leg, [bound - sign * STREAM_STEP_DEG] + base[1:])
        c = (_at_range_end(b.leg, 0, high) if at_end else
             foot_mm(b.leg, [bound - sign * REACH_MARGIN_DEG] + base[1:]))
        b.frame(b.request(C.FootTarget(*a, 40)), period_ns=10 * MS)
        x = b.frame(b.request(C.FootTarget(*c, 40)), period_ns=45 * MS)
        tau = [s.torque_nm[0] * sign for s in b.monitor.samples if x.t_ns < s.t_ns <= x.t_ns + 40 * MS]
        peak, end = max(tau), sum(tau[-3:-1]) / 2
        if peak < PUSH_MIN_NM:
            sb.fail(f"{label}: torque q1: expected a push ≥ {PUSH_MIN_NM} N·m, peak {peak:.4g}")
        elif at_end:
            sb.true(f"{label}: torque q1 at the segment's end", end <= 0.2 * peak,
                    f"expected ≤ a fifth of its peak {peak:.3g} N·m (ends at rest at the "
                    f"range's end), got {end:.3g}")
        else:
            sb.true(f"{label}: torque q1 at the segment's end", end >= 0.5 * peak,
                    f"expected ≥ half its peak {peak:.3g} N·m (a stream: the chord "
                    f"velocity), got {end:.3g}")
    b.stand.set_deg(*CLAMP_DEG)
    _start(b)


# (label, the streamed target's height above the touchdown in mm, a stream from the cut?)
CUT_STREAM_ROWS = [("5 mm above the touchdown", 5.0, True), ("at the touchdown height", 0.0, False)]


@case("P5.3.1", "a stream goes on from a touchdown's cut: the switch closes 10 ms into a "
                "FOOT_TARGET 20 mm down (the move cut at the touchdown height), and 30 ms "
                "after that target the next one, as a stream, ends at the chord velocity "
                "from where the cut stopped the foot: up, for a target 5 mm above; at rest "
                "(holding), for one at the touchdown height", also=("P5.3.2",))
def case_stream_after_touchdown_cut(b: Bench, sb: Scoreboard, seed: int) -> None:
    x0, y0, z0 = foot_mm(b.leg, CLAMP_DEG)
    for label, up_mm, stream in CUT_STREAM_ROWS:
        _start(b)
        _torque_on_holding(b)
        b.send(C.SetGains(0.0, STREAM_KD, 0b111))
        b.frame(b.request(C.FootTarget(x0, y0, z0 - 20.0, 100)), period_ns=10 * MS)
        b.stand.foot_contact = True                    # debounced 5 ms on: the cut
        b.idle_ns(20 * MS)
        x = b.frame(b.request(C.FootTarget(x0, y0, z0 + up_mm, 40)), period_ns=45 * MS)
        seg = [max(abs(t) for t in s.torque_nm) for s in b.monitor.samples
               if x.t_ns < s.t_ns <= x.t_ns + 40 * MS]
        peak, end = max(seg), sum(seg[-3:-1]) / 2
        row = f"the target {label}, 30 ms after the cut one"
        if stream:
            sb.true(f"{row} (a stream from the cut): torque at the segment's end",
                    end >= PUSH_MIN_NM and end >= 0.5 * peak,
                    f"expected ≥ {PUSH_MIN_NM} N·m and ≥ half its peak {peak:.3g} N·m (the chord "
                    f"velocity from where the cut stopped), got {end:.3g}")
        else:
            sb.true(f"{row} (no way to go from the cut): torque at the segment's end",
                    end <= HOLD_MAX_NM, f"expected ≤ {HOLD_MAX_NM} N·m (at rest where the cut "
                    f"stopped), got {end:.3g}")
        b.send(C.Hold())
        _set_foot(b, False)
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))


RELAND_UP_MM = 5.0


@case("P5.3.2", "after a touchdown's cut the foot target followed is the cut one: the "
                "switch opens, the clamp rises 5 mm (the leg pushes back down towards it), "
                "and the switch closes again there, with no new target: the leg stops at the "
                "new touchdown (holding within 60 ms), it does not press on", also=("P5.3",))
def case_touchdown_again_after_cut(b: Bench, sb: Scoreboard, seed: int) -> None:
    x0, y0, z0 = foot_mm(b.leg, CLAMP_DEG)
    g = geometry(b.leg)
    up = [math.degrees(v) for v in kinematics.ik(g, (x0, y0, z0 + RELAND_UP_MM))]
    _start(b)
    _torque_on_holding(b)
    b.send(C.SetGains(*SINK_GAINS, 0b111))
    b.frame(b.request(C.FootTarget(x0, y0, z0 - 20.0, 100)), period_ns=10 * MS)
    b.stand.foot_contact = True                        # the cut: at z0, the clamp's height
    _wait(b, 60)
    sb.torque_below("cut at the first touchdown", b.monitor.last_torque(), HOLD_MAX_NM)
    _set_foot(b, False)
    b.stand.set_deg(*up)
    _wait(b, 30)
    sb.true(f"the clamp {RELAND_UP_MM:g} mm up, the switch open: joint torques",
            max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
            f"expected some joint to push ≥ {PUSH_MIN_NM} N·m back down towards the cut "
            f"target, got {b.monitor.last_torque()}")
    b.stand.foot_contact = True
    _wait(b, 60)
    sb.torque_below(f"the switch closed again {RELAND_UP_MM:g} mm up: stopped there",
                    b.monitor.last_torque(), HOLD_MAX_NM)
    b.send(C.Hold())
    _set_foot(b, False)
    b.stand.set_deg(*CLAMP_DEG)
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    b.send(C.Hold())


@case("P5.3.2", "a touchdown with the target followed exactly at its height is no cut: "
                "standing, a FOOT_TARGET 20 mm down (400 ms, 5 mm sideways) is taken at the "
                "floor; the switch opens and closes again where it was, 50 ms in: the move "
                "goes on (MOVING 150 ms in), it is not replaced by the 30 ms stop",
      also=("P6.5.1",))
def case_touchdown_at_target_height(b: Bench, sb: Scoreboard, seed: int) -> None:
    x0, y0, z0 = foot_mm(b.leg, CLAMP_DEG)
    _start(b)
    _torque_on_holding(b)
    _set_foot(b, True)
    x = b.send(C.FootTarget(x0 + 5.0, y0, z0 - 20.0, 400))   # taken at the floor's height
    _wait(b, 30)
    b.stand.foot_contact = False
    _wait(b, 20)
    b.stand.foot_contact = True                          # the same height: the same floor
    _wait(b, 90)
    y = b.send(C.Nop())
    _expect(sb, "the target taken at the floor", b.answer(x), result=R.OK,
            flags_set=F.MOVING | F.FOOT_CONTACT)
    _expect(sb, "150 ms into the 400 ms move, after a touchdown at its height", b.answer(y),
            result=R.OK, flags_set=F.MOVING | F.FOOT_CONTACT)
    _wait(b, 300)
    y = b.send(C.Nop())
    _expect(sb, "the move's 400 ms run", b.answer(y), result=R.OK, flags_clear=F.MOVING)
    b.send(C.Hold())
    _set_foot(b, False)


@case("P5.3.1", "two FOOT_TARGETs clocked in the same control tick (0 ms apart by the "
                "leg's clock): both accepted, the second replaces the first and is no "
                "stream: its segment ends at rest (kp 0: the clamp's torque is the seek "
                "velocity)", also=("P5.3", "P1.5"))
def case_two_targets_one_tick(b: Bench, sb: Scoreboard, seed: int) -> None:
    q = CLAMP_DEG
    a = foot_mm(b.leg, [v + STREAM_STEP_DEG for v in q])
    c = foot_mm(b.leg, [v + 2 * STREAM_STEP_DEG for v in q])
    _start(b)
    _torque_on_holding(b)
    b.send(C.SetGains(0.0, STREAM_KD, 0b111))
    b.clock(b.request(C.FootTarget(*a, 40)))
    x = b.clock(b.request(C.FootTarget(*c, 40)), after_last=True)      # the same quantum
    b.idle_ns(45 * MS)
    y = b.send(C.Nop())
    _expect(sb, "the second target of the tick", b.answer(x), result=R.OK, seq=x.mosi[2])
    _expect(sb, "the next frame", b.answer(y), result=R.OK, seq=y.mosi[2])
    seg = [s.torque_nm for s in b.monitor.samples if x.t_ns < s.t_ns <= x.t_ns + 40 * MS]
    for j in range(3):
        tau = [t[j] for t in seg]
        peak, end = max(tau), sum(tau[-3:-1]) / 2
        if peak < PUSH_MIN_NM:
            sb.fail(f"torque q{j + 1}: expected a push ≥ {PUSH_MIN_NM} N·m, peak {peak:.4g}")
        else:
            sb.true(f"torque q{j + 1} at the segment's end (no stream)", end <= 0.2 * peak,
                    f"expected ≤ a fifth of its peak {peak:.3g} N·m (ends at rest), got {end:.3g}")
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    b.send(C.Hold())


# ---- P8.4: an overcurrent event latches its flag ---------------------------------------

@case("P8.4", "an overcurrent event (the clamp stalled, pushing, until the firmware trips) "
              "latches OVERCURRENT beside the other flags; it stays through HOLD and "
              "TORQUE_ENABLE until CLEAR_FAULTS", also=("P6.5", "P5.11"))
def case_overcurrent_latched(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    b.send(C.TorqueEnable())
    b.frame(b.raw(0x0B))                              # RX_ERROR latched first
    b.send(_joint_move())
    st = None
    for _ in range(150):                              # up to 1.5 s of stall
        x = b.send(C.Nop())
        st = b.answer(x)
        if st is not None and F.OVERCURRENT in st.flags:
            break
    _expect(sb, "pushing the clamp", st, flags_set=F.OVERCURRENT | F.RX_ERROR | F.TORQUE_ENABLED)
    b.send(C.Hold())
    x = b.send(C.TorqueEnable())
    b.send(C.Nop())
    _expect(sb, "after HOLD and TORQUE_ENABLE", b.answer(x), result=R.OK,
            flags_set=F.OVERCURRENT | F.RX_ERROR | F.TORQUE_ENABLED)
    x = b.send(C.ClearFaults())
    _expect(sb, "answer to CLEAR_FAULTS", b.answer(x), result=R.OK,
            flags_clear=F.OVERCURRENT | F.RX_ERROR, flags_set=F.TORQUE_ENABLED)


# ---- P8.4: a joint-limit event beside the other latched flags ---------------------------

LIMIT_PAST_DEG = 2.0          # the clamp this far past the high end of q1's range


@case("P8.4", "a joint-limit event (the clamp set 2° past q1's high end, torque off) "
              "beside RX_ERROR, WATCHDOG and ESTOP latched before it: every flag reads set "
              "while the joint is there and after it is back, the stop still refuses a "
              "motion; CLEAR_FAULTS away from the limit clears all but ESTOP",
      also=("P6.5", "P8.5", "P5.11"))
def case_joint_limit_beside_latches(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    b.send(C.TorqueEnable())
    b.frame(b.raw(0x0B))                              # RX_ERROR
    b.idle_ns(60 * MS)                                # WATCHDOG (the default 50 ms)
    b.send(C.EmergencyStop())                         # ESTOP, torque off
    latched = F.RX_ERROR | F.WATCHDOG | F.ESTOP
    x = b.send(C.Nop())
    _expect(sb, "before the limit", b.answer(x), result=R.OK, flags_set=latched,
            flags_clear=F.JOINT_LIMIT | F.TORQUE_ENABLED)
    hi = math.degrees(geometry(b.leg).joint_ranges_rad[0][1])
    b.stand.set_deg(hi + LIMIT_PAST_DEG, CLAMP_DEG[1], CLAMP_DEG[2])
    b.idle_ns(10 * MS)
    x = b.send(C.Nop())
    _expect(sb, f"q1 at {hi + LIMIT_PAST_DEG:.1f}° (past its end)", b.answer(x), result=R.OK,
            flags_set=latched | F.JOINT_LIMIT, flags_clear=F.TORQUE_ENABLED)
    x = b.send(_joint_move())
    b.send(C.Nop())
    _expect(sb, "JOINT_TARGETS at the limit, the stop latched", b.answer(x),
            result=R.ESTOP_LATCHED, flags_set=latched | F.JOINT_LIMIT, flags_clear=F.MOVING)
    sb.torque_zero("at the limit, the stop latched", b.monitor.last_torque())
    b.stand.set_deg(*CLAMP_DEG)
    b.idle_ns(10 * MS)
    x = b.send(C.Nop())
    _expect(sb, "back inside the range", b.answer(x), result=R.OK,
            flags_set=latched | F.JOINT_LIMIT)
    x = b.send(C.ClearFaults())
    _expect(sb, "CLEAR_FAULTS back inside", b.answer(x), result=R.OK, flags_set=F.ESTOP,
            flags_clear=F.JOINT_LIMIT | F.RX_ERROR | F.WATCHDOG)
    b.send(C.Reset())


@case("P8.4", "a joint-limit event between two frames latches at its tick: the clamp "
              "2° past q1's high end for 3 ms of the 10 between two NOPs, back inside before "
              "the second: its answer has JOINT_LIMIT set", also=("P6.5",))
def case_joint_limit_between_frames(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    b.send(C.ClearFaults())
    hi = math.degrees(geometry(b.leg).joint_ranges_rad[0][1])
    x = b.send(C.Nop())
    _expect(sb, "before the excursion", b.answer(x), result=R.OK, flags_clear=F.JOINT_LIMIT)
    b.idle_ns(3 * MS)
    b.stand.set_deg(hi + LIMIT_PAST_DEG, CLAMP_DEG[1], CLAMP_DEG[2])
    b.idle_ns(3 * MS)
    b.stand.set_deg(*CLAMP_DEG)
    b.idle_ns(3 * MS)
    y = b.send(C.Nop())
    _expect(sb, "the first frame after a 3 ms excursion past q1's end", b.answer(y),
            result=R.OK, flags_set=F.JOINT_LIMIT)
    x = b.send(C.ClearFaults())
    _expect(sb, "CLEAR_FAULTS inside the range", b.answer(x), result=R.OK,
            flags_clear=F.JOINT_LIMIT)


# ---- P5.5 with a target a fraction of a degree away ------------------------------------

@case("P5.5", "a target 0.14° away, move_ms 1, sent with torque off is followed once "
              "enabled (kp 127.99: a two-count error pushes)", also=("P5.6",))
def case_target_while_disabled_near(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    b.send(C.SetGains(127.99, 0.0, 0b111))
    b.send(C.JointTargets(*[v + 0.14 for v in CLAMP_DEG], 1))
    b.send(C.TorqueEnable())
    _wait(b, 60)
    _pushing(b, sb, "0.14° target followed once enabled")
    b.send(C.Hold())
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))


# (label, the target in degrees, move_ms, q2's sign): values a leg might confuse with the
# position it enables at (the clamp's q2, +30°, is 341 encoder counts of 2π/4096)
DISABLED_TARGET_ROWS = [
    ("q2 mirrored to -30° (the clamp's +30° negated)", (CLAMP_DEG[0], -CLAMP_DEG[1], CLAMP_DEG[2]), 1000, -1),
    ("move_ms 341 (the clamp's q2 in encoder counts)", TARGET_DEG, 341, 1),
]


@case("P5.5", "targets sent with torque off are followed once enabled whatever their "
              "values: q2 to -30° from the clamp's +30°, and move_ms 341: q2 pushes its "
              "target's way within 100 ms of TORQUE_ENABLE", also=("P5.3", "P5.4"))
def case_targets_while_disabled(b: Bench, sb: Scoreboard, seed: int) -> None:
    for label, q, move, sign in DISABLED_TARGET_ROWS:
        _start(b)
        b.send(C.JointTargets(*q, move))
        x = b.send(C.TorqueEnable())
        t0 = x.t_ns
        _wait(b, 100)
        push = max(s.torque_nm[1] * sign for s in b.monitor.samples if s.t_ns > t0)
        sb.true(f"{label}: torque q2 within 100 ms of TORQUE_ENABLE", push >= PUSH_MIN_NM,
                f"expected ≥ {PUSH_MIN_NM} N·m {'+' if sign > 0 else '-'} (the target "
                f"followed, P5.5), got at most {push:+.4g}")
        b.send(C.Hold())


# ---- P5.6.1: the gains to their last bit -----------------------------------------------

LAST_BIT_KP_ERROR_DEG = 12.3          # 140 counts of 2π/4096: kp·e 139.45 or 140 steps
LAST_BIT_KD_MOVE = (15.0, 27)         # q1 15° in 27 ms: the seek peaks near 150/16 count/ms
LAST_BIT_MARGIN = 0.0025              # a step in 140 is 0.7 % of the drive


def _gain_run(b: Bench, kp_raw: int, kd_raw: int, dq_deg: float, move_ms: int, span_ms: int):
    """q1's torques over span_ms after a JOINT_TARGETS dq_deg on q1 with these raw gains."""
    b.frame(b.raw(0x05, struct.pack(">HHB", kp_raw, kd_raw, 0b111)))
    x = b.frame(b.request(C.JointTargets(CLAMP_DEG[0] + dq_deg, CLAMP_DEG[1], CLAMP_DEG[2],
                                         move_ms)), period_ns=span_ms * MS)
    tau = [s.torque_nm[0] for s in b.monitor.samples if x.t_ns < s.t_ns <= x.t_ns + span_ms * MS]
    b.send(C.Hold())
    b.send(C.Nop())
    return tau


@case("P5.6.1", "the gains count to their last bit: kp raw 255 (255/256) drives one step "
                "less than raw 256 at a 140-count error (kd 0: q1's steady torque lower), "
                "kd raw 255 less than 256 at the peak of a move's seek velocity (kp 0)",
      also=("P5.6",))
def case_gain_last_bit(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    b.send(C.TorqueEnable())
    dq, ms = LAST_BIT_KD_MOVE
    rows = (("kp", lambda r: _gain_run(b, r, 0, LAST_BIT_KP_ERROR_DEG, 1, 7)[-1]),
            ("kd", lambda r: max(_gain_run(b, 0, r, dq, ms, ms))))
    for name, measure in rows:
        lower, one = measure(255), measure(256)
        sb.true(f"{name} raw 255 against raw 256: q1's torque",
                one > 0 and lower <= one * (1 - LAST_BIT_MARGIN),
                f"expected {name} 255/256 to drive a step less than {name} 1 (≤ {1 - LAST_BIT_MARGIN:g} × "
                f"{one:.4g} N·m), got {lower:.4g} N·m")
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    b.send(C.Hold())


# ---- SET_GAINS: each mask bit alone, the gains' bounds (RESET does not restore gains) ----

@case("P5.6", "SET_GAINS: each joint-mask bit alone sets that joint's gains only; mask 0, "
              "8…255 and kp or kd raw 0x8000 OUT_OF_RANGE, 0x7FFF accepted (gains left at "
              "kp 32, kd 3)", also=("P4.7",))
def case_gains_mask_bits(b: Bench, sb: Scoreboard, seed: int) -> None:
    _start(b)
    b.send(C.TorqueEnable())
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    for j in range(3):
        x = b.send(C.SetGains(0.0, 0.0, 1 << j))
        b.send(_joint_move())
        b.send(C.Nop())
        _expect(sb, f"mask bit {j} alone", b.answer(x), result=R.OK, command=5)
        tau = b.monitor.last_torque()
        sb.true(f"mask {1 << j}: torque q{j + 1} (gains 0)", abs(tau[j]) <= HOLD_MAX_NM,
                f"expected |τ| ≤ {HOLD_MAX_NM} N·m, got {tau[j]:+.4g}")
        for k in range(3):
            if k != j:
                sb.true(f"mask {1 << j}: torque q{k + 1} (gains kept)", tau[k] >= PUSH_MIN_NM,
                        f"expected ≥ {PUSH_MIN_NM} N·m towards the target, got {tau[k]:+.4g}")
        b.send(C.Hold())
        b.send(C.SetGains(*HARNESS_GAINS, 1 << j))
        b.send(_joint_move())
        b.send(C.Nop())
        _pushing(b, sb, f"mask {1 << j}: gains back on q{j + 1}")
        b.send(C.Hold())
    rows = [("mask 0", 256, 0, 0, False), ("mask 8", 256, 0, 8, False),
            ("mask 255", 256, 0, 255, False), ("kp raw 0x8000", 0x8000, 0, 7, False),
            ("kd raw 0x8000", 256, 0x8000, 7, False), ("kp raw 0xFFFF", 0xFFFF, 0, 7, False),
            ("kp raw 0x7FFF", GAIN_RAW_MAX, 0, 1, True), ("kd raw 0x7FFF", 256, GAIN_RAW_MAX, 1, True),
            ("mask 7", 256, 0, 7, True)]
    rejects = 0
    for label, kp, kd, mask, ok in rows:
        x = b.frame(b.raw(0x05, struct.pack(">HHB", kp, kd, mask)))
        rejects += not ok
        _expect(sb, f"SET_GAINS {label}", b.answer(x), result=R.OK if ok else R.OUT_OF_RANGE,
                rejects=rejects)
    b.send(C.SetGains(*HARNESS_GAINS, 0b111))
    b.send(C.Hold())
