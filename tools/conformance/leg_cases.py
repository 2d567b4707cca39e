"""The leg-node cases: each checks one clause of docs/protocol.md through the node link
only (bench.Bench), and records its comparisons on a scoreboard.

Most cases start with `Bench.sync()` (RESET, HOLD, NOP: counters zero, flags clear,
torque off) on a node that is already running; a case marked `fresh` needs the node's
power-on state and gets a newly started process. The malformed-input classes are table
rows (`MALFORMED`) run by one procedure.
"""

from __future__ import annotations

import json
import random
import struct
from dataclasses import dataclass
from importlib import import_module, resources
from typing import Callable

from mrowa.bus.faults import seed_for
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec
from mrowa.firmware.protocol.frames import DATA_BYTES, request_data_id
from mrowa.tools.conformance.bench import FRAME_PERIOD_NS, Bench
from mrowa.tools.conformance.scoreboard import Scoreboard
from mrowa.tools.conformance.stand import CLAMP_DEG

F = C.Flag
R = C.Result
MS = 1_000_000

TARGET_DEG = (25.0, 55.0, -65.0)        # +25° on each joint: torques must be all positive
TARGET_SIGNS = (1, 1, 1)
PUSH_MIN_NM = 0.02                      # a commanded motion against the clamp pushes this hard
HOLD_MAX_NM = 0.05                      # holding the measured position on a clamp: about nothing
MOVE_MS = 50                           # short: the reference leaves the clamp at once


@dataclass(frozen=True)
class Case:
    name: str
    clause: str
    title: str
    run: Callable[[Bench, Scoreboard, int], None]      # (bench, scoreboard, run seed)
    fresh: bool = False                                  # needs power-on state: a new process
    also: tuple[str, ...] = ()                           # further clauses it exercises
    crc: str | None = None                               # run.json's CRC (P3.1): a node of its own


CASES: list[Case] = []


def case(clause: str, title: str, fresh: bool = False, also: tuple[str, ...] = ()):
    def deco(fn):
        CASES.append(Case(fn.__name__.removeprefix("case_"), clause, title, fn, fresh, also))
        return fn
    return deco


# ---- helpers the cases share ---------------------------------------------------------

def _joint_move(ms: int = MOVE_MS) -> C.JointTargets:
    return C.JointTargets(*TARGET_DEG, ms)


def _torque_on_holding(b: Bench) -> None:
    """Torque on, holding the clamp position: the state a rejected motion must not leave."""
    b.send(C.TorqueEnable())
    b.send(C.Hold())
    b.send(C.Nop())


def _pushing(b: Bench, sb: Scoreboard, where: str) -> None:
    sb.torque_towards(where, b.monitor.last_torque(), TARGET_SIGNS, PUSH_MIN_NM)


def _max_torque_since(b: Bench, t_ns: int) -> float:
    return max((abs(v) for s in b.monitor.samples if s.t_ns > t_ns for v in s.torque_nm),
               default=0.0)


# ---- power-on ------------------------------------------------------------------------

@case("P8.6", "power-on: first response NO_PREVIOUS, torque off, counters zero, no "
              "latched flags, watchdog not armed before the first frame, armed by it", fresh=True,
      also=("P8.1", "P6.3"))
def case_power_on(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.idle_ns(80 * MS)                   # longer than the default timeout: must not fire
    sb.torque_zero("before any frame", b.monitor.last_torque())
    x = b.send(C.Nop())
    sb.response("response clocked with the first frame", x.status, result=R.NO_PREVIOUS,
                crc_errors=0, rejects=0, flags_clear=F(0xFF))    # every joint inside its range
    sb.response("answer to the first frame", b.answer(x), result=R.OK,
                flags_clear=F.TORQUE_ENABLED | F.WATCHDOG | F.JOINT_LIMIT | F.OVERCURRENT)
    b.idle_ns(70 * MS)                   # armed by that first frame now (P8.1)
    x = b.send(C.Nop())
    b.send(C.Nop())
    sb.response("70 ms of silence after the first frames", b.answer(x), flags_set=F.WATCHDOG)


@case("P7.2", "power-on: the first frame is taken in sequence whatever its seq", fresh=True)
def case_first_frame_syncs(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.idle_ns(2 * MS)
    first = random.Random(seed_for(seed, "conformance.first_seq")).randrange(17, 240)
    b.seq = first
    x = b.send(C.Nop())
    y = b.send(C.Nop())
    sb.response(f"answer to the first frame (seq {first})", b.answer(x), result=R.OK,
                seq=first, rejects=0)
    sb.response(f"answer to seq {first + 1}", b.answer(y), result=R.OK, seq=first + 1)


@case("P10", "the worked examples sent in order from power-on get the answers in "
             "tools/conformance/vectors.json", fresh=True, also=("P5.1",))
def case_worked_examples(b: Bench, sb: Scoreboard, seed: int) -> None:
    v = load_vectors()
    b.stand.set_deg(0.0, 30.0, -60.0)       # where the JOINT_TARGETS example points
    b.idle_ns(2 * MS)
    xs = [b.frame(_for_leg(b, bytes.fromhex(s["mosi"]), v["leg"])) for s in v["steps"]]
    check_fields(sb, "power-on response", xs[0].status, v["power_on_response"])
    for s, x in zip(v["steps"], xs):
        check_fields(sb, f"answer to {s['vector']}", b.answer(x), s["answer"])


def _for_leg(b: Bench, frame: bytes, vector_leg: int) -> bytes:
    """A vector written for `vector_leg`, re-sealed with the data ID of the leg under test
    (unchanged when they are the same); a vector for another leg stays another leg's."""
    for leg in range(1, 7):
        if b.codec.seal(request_data_id(leg), frame[:DATA_BYTES]) == frame:
            to = b.leg if leg == vector_leg else b.other_leg
            return b.codec.seal(request_data_id(to), frame[:DATA_BYTES])
    return frame


# ---- pipelining and echoes -----------------------------------------------------------

@case("P1.3", "pipelined responses: the response in transfer k answers transfer k-1 "
              "(seq and command echoed as received)", also=("P2.3", "P6.1", "P6.2"))
def case_pipelined(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    cmds = [C.Nop(), C.Hold(), C.ClearFaults(), C.TorqueDisable(), C.Nop()]
    xs = [b.send(c) for c in cmds]
    b.send(C.Nop())
    for k in range(1, len(xs) + 1):
        prev = xs[k - 1]
        st = b.monitor.transfers[prev.index + 1].status
        sb.response(f"transfer {k + 1} of {len(xs) + 1}", st, seq=prev.mosi[2],
                    command=prev.mosi[3], result=R.OK)


@case("P2.2", "measured joint angles are reported in 0.01° (int16)")
def case_measured_angles(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    rng = random.Random(seed_for(seed, "conformance.angles"))
    q = (rng.uniform(-30, 30), rng.uniform(10, 50), rng.uniform(-120, -60))
    b.stand.set_deg(*q)
    b.idle_ns(20 * MS)
    x = b.send(C.Nop())
    sb.response("status after the joints moved", b.answer(x),
                q_cdeg=tuple(int(round(v * 100)) for v in q), q_tol_cdeg=20)
    b.stand.set_deg(*CLAMP_DEG)
    b.idle_ns(10 * MS)


@case("P6.5", "FOOT_CONTACT follows the (debounced) foot switch")
def case_foot_contact(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.stand.foot_contact = True
    b.idle_ns(40 * MS)
    x = b.send(C.Nop())
    sb.response("foot on the ground", b.answer(x), flags_set=F.FOOT_CONTACT)
    b.stand.foot_contact = False
    b.idle_ns(40 * MS)
    x = b.send(C.Nop())
    sb.response("foot in the air", b.answer(x), flags_clear=F.FOOT_CONTACT)


# ---- commands ------------------------------------------------------------------------

@case("P5.2", "NOP: answered OK, changes nothing")
def case_nop(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    x = b.send(C.Nop())
    sb.response("answer to NOP", b.answer(x), result=R.OK, command=0, crc_errors=0,
                rejects=0, flags_clear=F.TORQUE_ENABLED | F.MOVING | F.RX_ERROR)
    sb.torque_zero("after NOP", b.monitor.last_torque())


@case("P5.5", "TORQUE_ENABLE drives the joints, TORQUE_DISABLE leaves them free")
def case_torque_enable_disable(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    x = b.send(C.TorqueEnable())
    sb.response("answer to TORQUE_ENABLE", b.answer(x), result=R.OK, command=3,
                flags_set=F.TORQUE_ENABLED)
    b.send(_joint_move())
    b.send(C.Nop())
    _pushing(b, sb, "torque on, target away from the clamp")
    x = b.send(C.TorqueDisable())
    t_off = x.t_ns
    sb.response("answer to TORQUE_DISABLE", b.answer(x), result=R.OK, command=4,
                flags_clear=F.TORQUE_ENABLED)
    b.send(C.Nop())
    sb.true("torque disabled: joint torques", _max_torque_since(b, t_off + 2 * MS) == 0.0,
            f"expected 0 N·m from one quantum after TORQUE_DISABLE, max "
            f"{_max_torque_since(b, t_off + 2 * MS):.4g} N·m")


@case("P5.5", "a target sent while torque is off is followed once it is enabled")
def case_target_while_disabled(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    x = b.send(_joint_move())
    sb.response("answer to JOINT_TARGETS (torque off)", b.answer(x), result=R.OK)
    sb.torque_zero("torque off, target pending", b.monitor.last_torque())
    b.send(C.TorqueEnable())
    b.send(C.Nop())
    _pushing(b, sb, "after TORQUE_ENABLE")


@case("P5.4", "JOINT_TARGETS: accepted, MOVING, each joint pushes towards its target")
def case_joint_targets(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    x = b.send(_joint_move())
    sb.response("answer to JOINT_TARGETS", b.answer(x), result=R.OK, command=2,
                flags_set=F.MOVING | F.TORQUE_ENABLED)
    b.send(C.Nop())
    _pushing(b, sb, "moving towards the target")


@case("P5.3", "FOOT_TARGET: accepted, MOVING")
def case_foot_target(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    x = b.send(C.FootTarget(100.0, 0.0, -100.0, MOVE_MS))
    sb.response("answer to FOOT_TARGET", b.answer(x), result=R.OK, command=1,
                flags_set=F.MOVING)
    b.send(C.Nop())
    sb.true("moving to the foot target: joint torques",
            max(abs(t) for t in b.monitor.last_torque()) >= PUSH_MIN_NM,
            f"expected some joint to push ≥ {PUSH_MIN_NM} N·m, got {b.monitor.last_torque()}")


@case("P5.7", "HOLD: stops the motion and holds the measured position")
def case_hold(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    b.send(_joint_move())
    b.send(C.Nop())
    _pushing(b, sb, "before HOLD")
    x = b.send(C.Hold())
    b.send(C.Nop())
    sb.response("after HOLD", b.answer(x), result=R.OK, flags_clear=F.MOVING,
                flags_set=F.TORQUE_ENABLED)
    sb.torque_below("holding the clamp position", b.monitor.last_torque(), HOLD_MAX_NM)


@case("P5.6", "SET_GAINS: accepted and echoed")
def case_set_gains_accepted(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    x = b.send(C.SetGains(2.0, 0.5, 0b001))
    sb.response("answer to SET_GAINS", b.answer(x), result=R.OK, command=5)


@case("P5.9", "RESET: counters and latched flags cleared, torque off, sequence kept, "
              "default watchdog restored")
def case_reset(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    b.frame(b.raw(0x0B))                              # a reject: rejects 1, RX_ERROR
    b.frame(_corrupt(b.request(C.Nop()), 9))          # a CRC error
    b.send(C.SetWatchdog(0))
    b.send(C.EmergencyStop())
    x = b.send(C.Reset())
    y = b.send(C.Nop())
    sb.response("answer to RESET", b.answer(x), result=R.OK, crc_errors=0, rejects=0,
                flags_clear=F.TORQUE_ENABLED | F.ESTOP | F.RX_ERROR | F.WATCHDOG)
    sb.response("the frame after RESET (sequence kept)", b.answer(y), result=R.OK)
    b.idle_ns(70 * MS)                                # the default 50 ms is back
    z = b.send(C.Nop())
    b.send(C.Nop())
    sb.response("70 ms of silence after RESET", b.answer(z), flags_set=F.WATCHDOG)


@case("P5.11", "CLEAR_FAULTS clears RX_ERROR and WATCHDOG")
def case_clear_faults(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.SetWatchdog(20))
    b.frame(b.raw(0x0B))
    b.idle_ns(40 * MS)
    x = b.send(C.Nop())
    b.send(C.Nop())
    sb.response("before CLEAR_FAULTS", b.answer(x), flags_set=F.RX_ERROR | F.WATCHDOG)
    x = b.send(C.ClearFaults())
    sb.response("answer to CLEAR_FAULTS", b.answer(x), result=R.OK,
                flags_clear=F.RX_ERROR | F.WATCHDOG)


@case("P6.5", "RX_ERROR stays latched through good frames until CLEAR_FAULTS")
def case_rx_error_latched(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.frame(b.raw(0x0B))
    xs = [b.send(C.Nop()) for _ in range(3)]
    for i, x in enumerate(xs, 1):
        sb.response(f"good frame {i} after the reject", b.answer(x), result=R.OK,
                    flags_set=F.RX_ERROR)


@case("P8.4", "a joint-limit event latches JOINT_LIMIT until CLEAR_FAULTS")
def case_joint_limit_latched(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.ClearFaults())
    x = b.send(C.Nop())
    sb.response("before the excursion", b.answer(x), flags_clear=F.JOINT_LIMIT)
    b.stand.set_deg(85.0, CLAMP_DEG[1], CLAMP_DEG[2])     # the coxa past its ±80° range
    b.send(C.Nop())
    b.send(C.Nop())
    b.stand.set_deg(*CLAMP_DEG)
    b.send(C.Nop())
    x = b.send(C.Nop())
    sb.response("back inside the range", b.answer(x), flags_set=F.JOINT_LIMIT)
    x = b.send(C.ClearFaults())
    sb.response("answer to CLEAR_FAULTS", b.answer(x), result=R.OK, flags_clear=F.JOINT_LIMIT)


@case("P2.1", "crc_errors and rejects count since reset and saturate at 255")
def case_counters_saturate(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.SetWatchdog(0))               # the CRC errors do not feed it; keep it quiet
    for _ in range(260):
        b.frame(_corrupt(b.request(C.Nop()), 100))
    for _ in range(260):
        b.frame(b.raw(0x0B))
    x = b.send(C.Nop())
    sb.response("after 260 CRC errors and 260 rejects", b.answer(x), crc_errors=255,
                rejects=255)
    x = b.send(C.Reset())
    sb.response("after RESET", b.answer(x), crc_errors=0, rejects=0)


# ---- watchdog ------------------------------------------------------------------------

def _silence_then_status(b: Bench, silence_ns: int) -> C.Status | None:
    """No frames for silence_ns, then two NOPs; the answer to the first is loaded after
    the silence for sure (P6.2)."""
    b.idle_ns(silence_ns)
    x = b.send(C.Nop())
    b.send(C.Nop())
    return b.answer(x)


@case("P8.2", "watchdog: no good frame for 50 ms ⇒ holds its measured position with "
              "torque on, WATCHDOG latched; the next good frame is obeyed")
def case_watchdog(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    last = b.send(_joint_move())
    b.idle_ns(40 * MS - (b.t_ns - last.t_ns))
    _pushing(b, sb, "40 ms after the last frame (not yet timed out)")
    b.idle_ns(30 * MS)
    sb.torque_below("70 ms after the last frame (timed out: holding)",
                    b.monitor.last_torque(), HOLD_MAX_NM)
    st = _silence_then_status(b, 0)
    sb.response("after the timeout", st, flags_set=F.WATCHDOG | F.TORQUE_ENABLED,
                flags_clear=F.MOVING)
    x = b.send(_joint_move())
    b.send(C.Nop())
    sb.response("the next good frame", b.answer(x), result=R.OK, flags_set=F.MOVING)
    _pushing(b, sb, "obeying the next good frame")


@case("P5.8", "SET_WATCHDOG 20 ms: times out after 20 ms, not before")
def case_set_watchdog(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    b.send(C.SetWatchdog(20))
    last = b.send(_joint_move())
    b.idle_ns(15 * MS - (b.t_ns - last.t_ns))
    _pushing(b, sb, "15 ms after the last frame")
    b.idle_ns(15 * MS)
    sb.torque_below("30 ms after the last frame (holding)", b.monitor.last_torque(), HOLD_MAX_NM)
    sb.response("after 30 ms of silence", _silence_then_status(b, 0), flags_set=F.WATCHDOG)


@case("P8.3", "SET_WATCHDOG 0 switches the watchdog off")
def case_watchdog_off(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    b.send(C.SetWatchdog(0))
    b.send(_joint_move())
    b.idle_ns(150 * MS)
    _pushing(b, sb, "150 ms of silence, watchdog off: still moving")
    sb.response("after 150 ms of silence", _silence_then_status(b, 0), flags_clear=F.WATCHDOG)


@case("P7.5", "a frame in sequence whose content is rejected still feeds the watchdog")
def case_reject_feeds_watchdog(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.SetWatchdog(30))
    for _ in range(8):                                 # 80 ms of unknown commands
        b.frame(b.raw(0x0B))
    x = b.send(C.Nop())
    b.send(C.Nop())
    sb.response("after 80 ms of content-rejected frames", b.answer(x), result=R.OK,
                flags_clear=F.WATCHDOG)


# ---- emergency stop ------------------------------------------------------------------

@case("P5.10", "EMERGENCY_STOP: torque off at once, ESTOP latched")
def case_estop(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    b.send(_joint_move())
    _pushing(b, sb, "before the stop")
    x = b.transfer(b.request(C.EmergencyStop()))
    b.step()              # the motors' current decays within the quantum the stop came in
    sb.torque_zero("one quantum after the stop", b.monitor.last_torque())
    b.idle_ns(FRAME_PERIOD_NS - (b.t_ns - x.t_ns))
    sb.response("answer to EMERGENCY_STOP", b.answer(x), result=R.OK, command=8,
                flags_set=F.ESTOP, flags_clear=F.TORQUE_ENABLED)


@case("P8.5", "while ESTOP is latched only NOP, TORQUE_DISABLE, EMERGENCY_STOP, RESET, "
              "CLEAR_FAULTS are obeyed; the rest is answered ESTOP_LATCHED; only RESET "
              "releases it")
def case_estop_latched(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.EmergencyStop())
    refused = [C.TorqueEnable(), _joint_move(), C.FootTarget(100.0, 0.0, -100.0, 500),
               C.Hold(), C.SetGains(1.0, 0.1, 1), C.SetWatchdog(100)]
    obeyed = [C.Nop(), C.TorqueDisable(), C.EmergencyStop(), C.ClearFaults()]
    for cmd in refused + obeyed:
        x = b.send(cmd)
        want = R.ESTOP_LATCHED if cmd in refused else R.OK
        sb.response(f"{type(cmd).__name__} while stopped", b.answer(x), result=want,
                    seq=x.mosi[2], command=x.mosi[3], flags_set=F.ESTOP,
                    flags_clear=F.TORQUE_ENABLED, rejects=0)
        sb.torque_zero(f"{type(cmd).__name__} while stopped", b.monitor.last_torque())
    x = b.send(C.Reset())
    y = b.send(C.TorqueEnable())
    sb.response("answer to RESET", b.answer(x), result=R.OK, flags_clear=F.ESTOP)
    sb.response("TORQUE_ENABLE after RESET", b.answer(y), result=R.OK,
                flags_set=F.TORQUE_ENABLED)


# ---- sequence ------------------------------------------------------------------------

@case("P7.3", "repeated seq: REPEATED_SEQ, counted, reference unchanged, not applied",
      also=("P4.5",))
def case_repeated_seq(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    _torque_on_holding(b)
    x = b.send(C.Nop())
    s = x.mosi[2]
    y = b.frame(b.codec.encode_request(b.leg, s, _joint_move()))      # the same seq again
    z = b.send(C.Nop())                                               # seq s + 1
    sb.response("answer to the repeated frame", b.answer(y), result=R.REPEATED_SEQ,
                rejects=1, crc_errors=0, flags_set=F.RX_ERROR, flags_clear=F.MOVING)
    sb.torque_below("repeated frame not applied", b.monitor.last_torque(), HOLD_MAX_NM)
    sb.response("the next in order", b.answer(z), result=R.OK, seq=s + 1 & 0xFF)


@case("P7.3", "skipped seq (jump 2..16): OK_SOME_LOST, applied, not counted")
def case_skipped_seq(b: Bench, sb: Scoreboard, seed: int) -> None:
    for jump in (3, 16):
        b.sync()
        _torque_on_holding(b)
        b.seq = (b.seq + jump - 1) & 0xFF
        x = b.send(_joint_move())
        b.send(C.Nop())
        sb.response(f"jump of {jump}", b.answer(x), result=R.OK_SOME_LOST, rejects=0,
                    flags_clear=F.RX_ERROR, flags_set=F.MOVING)
        _pushing(b, sb, f"jump of {jump}: applied")


@case("P7.4", "seq jump > 16: WRONG_SEQ, counted, not applied, resynchronised",
      also=("P4.5",))
def case_wrong_seq(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    _torque_on_holding(b)
    b.seq = (b.seq + 16) & 0xFF                       # Δ = 17
    x = b.send(_joint_move())
    y = b.send(C.Nop())
    sb.response("jump of 17", b.answer(x), result=R.WRONG_SEQ, rejects=1,
                flags_set=F.RX_ERROR, flags_clear=F.MOVING)
    sb.torque_below("jump of 17: not applied", b.monitor.last_torque(), HOLD_MAX_NM)
    sb.response("the next after the jump (resynchronised)", b.answer(y), result=R.OK)


@case("P4.1", "recovery: after a rejected frame the next good frame takes effect")
def case_recovery(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    _torque_on_holding(b)
    b.frame(_corrupt(b.request(_joint_move()), 60))
    x = b.send(_joint_move())
    b.send(C.Nop())
    sb.response("the good frame after a CRC error (one seq lost)", b.answer(x),
                result=R.OK_SOME_LOST, flags_set=F.MOVING)
    _pushing(b, sb, "the good frame took effect")


# ---- chip-select faults --------------------------------------------------------------

@case("P1.4", "no chip-select: the leg sees nothing (MISO reads 0xFF), the next frame "
              "finds one seq lost")
def case_no_chip_select(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    _torque_on_holding(b)
    x = b.frame(b.request(_joint_move()), cs_mask=0)
    sb.equal("MISO with no chip-select low", b"\xff" * b.codec.frame_len, x.miso)
    sb.equal("the leg's verdict on a frame it never saw", None, x.verdict)
    y = b.send(C.Nop())
    b.send(C.Nop())                                   # clocks out the answer to y
    sb.response("response after the unselected transfer (answers the frame before)",
                y.status, result=R.OK, seq=x.mosi[2] - 1 & 0xFF)
    sb.response("the next frame", b.answer(y), result=R.OK_SOME_LOST, rejects=0,
                crc_errors=0, flags_clear=F.RX_ERROR | F.MOVING)
    sb.torque_below("unselected frame not applied", b.monitor.last_torque(), HOLD_MAX_NM)


@case("P1.4", "two chip-selects: the other leg's frame reaches this leg and fails its "
              "CRC (data ID); MISO is the AND of both drivers")
def case_two_chip_selects(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    _torque_on_holding(b)
    other = b.other_leg
    frame = b.codec.encode_request(other, 0, _joint_move())
    mask = (1 << b.cs) | (1 << (other - 1))
    before = (b.remote.miso, b.neighbour.miso_frame())
    x = b.frame(frame, cs_mask=mask, cs=other - 1)
    want = bytes(p & q for p, q in zip(*before))
    sb.equal("MISO with two chip-selects low", want, x.miso)
    y = b.send(C.Nop())
    sb.response("answer to the other leg's frame", y.status, result=R.CRC_ERROR,
                crc_errors=1, rejects=0, flags_set=F.RX_ERROR, flags_clear=F.MOVING)
    sb.torque_below("the other leg's frame not applied", b.monitor.last_torque(), HOLD_MAX_NM)


# ---- malformed input: one procedure, a table of rows ----------------------------------

def _corrupt(frame: bytes, bit: int) -> bytes:
    """One bit flipped (bit 0 = the MSB of byte 0)."""
    out = bytearray(frame)
    out[bit // 8] ^= 0x80 >> (bit % 8)
    return bytes(out)


@dataclass(frozen=True)
class Malformed:
    name: str
    clause: str
    title: str
    build: Callable[[Bench, random.Random], bytes]
    result: C.Result
    counter: str                  # "crc_errors" or "rejects"
    in_sequence: bool             # passed the sequence check: the next frame is in order (P7.5)
    trusted: bool                 # seq and command echoed (P6.4)
    command_echo: int | None = None   # an echo the spec fixes even so (P2.3: 0 if too short)


def _jt_payload(q_cdeg=(2500, 5500, -6500), move=MOVE_MS) -> bytes:
    return struct.pack(">hhhH", *q_cdeg, move)


MALFORMED = [
    Malformed("bad_crc", "P4.3", "one bit flipped: CRC_ERROR, counted in crc_errors",
              lambda b, r: _corrupt(b.request(_joint_move()), r.randrange(32, 120)),
              R.CRC_ERROR, "crc_errors", False, False),
    Malformed("bad_crc_field", "P4.3", "a bit of the CRC field flipped: CRC_ERROR",
              lambda b, r: _corrupt(b.request(_joint_move()), r.randrange(120, 8 * b.codec.frame_len)),
              R.CRC_ERROR, "crc_errors", False, False),
    Malformed("misrouted", "P2.4", "a frame for another leg (its data ID): CRC_ERROR",
              lambda b, r: b.codec.encode_request(b.other_leg, b.next_seq(), _joint_move()),
              R.CRC_ERROR, "crc_errors", False, False),
    Malformed("truncated", "P4.2", "CS released before the CRC field: LENGTH_ERROR, not "
              "half-applied", lambda b, r: b.request(_joint_move())[:15],
              R.LENGTH_ERROR, "rejects", False, False),
    Malformed("truncated_header", "P4.2", "3 bytes: LENGTH_ERROR, command echo 0 (P2.3)",
              lambda b, r: b.request(_joint_move())[:3],
              R.LENGTH_ERROR, "rejects", False, False, command_echo=0),
    Malformed("over_long", "P4.2", "one byte too many: LENGTH_ERROR",
              lambda b, r: b.request(_joint_move()) + b"\x00",
              R.LENGTH_ERROR, "rejects", False, False),
    Malformed("bad_version", "P4.4", "version 2 with a good CRC: VERSION_ERROR",
              lambda b, r: b.raw(2, _jt_payload(), version=2),
              R.VERSION_ERROR, "rejects", False, False),
    Malformed("unknown_command", "P4.6", "command 0x0B: UNKNOWN_COMMAND",
              lambda b, r: b.raw(0x0B, _jt_payload()),
              R.UNKNOWN_COMMAND, "rejects", True, True),
    Malformed("unknown_command_high", "P4.6", "command 0xFF: UNKNOWN_COMMAND",
              lambda b, r: b.raw(0xFF), R.UNKNOWN_COMMAND, "rejects", True, True),
    Malformed("wrong_length_field", "P4.6", "JOINT_TARGETS with length 7: LENGTH_ERROR",
              lambda b, r: b.raw(2, _jt_payload(), length=7),
              R.LENGTH_ERROR, "rejects", True, False),
    Malformed("nonzero_padding", "P4.6", "JOINT_TARGETS with a nonzero padding byte: "
              "LENGTH_ERROR", lambda b, r: b.raw(2, _jt_payload() + b"\x00\x00\x01", length=8),
              R.LENGTH_ERROR, "rejects", True, False),
    Malformed("angle_out_of_range", "P4.7", "JOINT_TARGETS q2 = 190°: OUT_OF_RANGE",
              lambda b, r: b.raw(2, _jt_payload((2500, 19000, -6500))),
              R.OUT_OF_RANGE, "rejects", True, True),
    Malformed("move_ms_zero", "P4.7", "JOINT_TARGETS move_ms = 0: OUT_OF_RANGE",
              lambda b, r: b.raw(2, _jt_payload(move=0)), R.OUT_OF_RANGE, "rejects", True, True),
    Malformed("move_ms_too_long", "P4.7", "FOOT_TARGET move_ms = 10 001: OUT_OF_RANGE",
              lambda b, r: b.raw(1, struct.pack(">hhhH", 1000, 0, -1000, 10_001)),
              R.OUT_OF_RANGE, "rejects", True, True),
    Malformed("joint_outside_leg_range", "P4.7", "JOINT_TARGETS q1 = 120° (past the "
              "coxa's range): OUT_OF_RANGE", lambda b, r: b.raw(2, _jt_payload((12000, 5500, -6500))),
              R.OUT_OF_RANGE, "rejects", True, True),
    Malformed("unreachable", "P4.7", "FOOT_TARGET 3 m away: UNREACHABLE",
              lambda b, r: b.raw(1, struct.pack(">hhhH", 30000, 0, 0, 500)),
              R.UNREACHABLE, "rejects", True, True),
    Malformed("watchdog_out_of_range", "P4.7", "SET_WATCHDOG 10 001 ms: OUT_OF_RANGE",
              lambda b, r: b.raw(0x0A, struct.pack(">H", 10_001)),
              R.OUT_OF_RANGE, "rejects", True, True),
    Malformed("gains_mask_zero", "P4.7", "SET_GAINS joint mask 0: OUT_OF_RANGE",
              lambda b, r: b.raw(0x05, struct.pack(">HHB", 256, 0, 0)),
              R.OUT_OF_RANGE, "rejects", True, True),
    Malformed("gain_out_of_range", "P4.7", "SET_GAINS kp raw 0x8000: OUT_OF_RANGE",
              lambda b, r: b.raw(0x05, struct.pack(">HHB", 0x8000, 0, 7)),
              R.OUT_OF_RANGE, "rejects", True, True),
]


def _malformed_case(m: Malformed):
    def run(b: Bench, sb: Scoreboard, seed: int) -> None:
        rng = random.Random(seed_for(seed, f"conformance.{m.name}"))
        b.sync()
        _torque_on_holding(b)
        frame = m.build(b, rng)
        x = b.frame(frame)
        y = b.send(C.Nop())
        b.send(C.Nop())                                # clocks out the answer to y
        other = "rejects" if m.counter == "crc_errors" else "crc_errors"
        kw = {m.counter: 1, other: 0}
        if m.trusted:
            kw.update(seq=frame[2], command=frame[3])
        if m.command_echo is not None:
            kw.update(command=m.command_echo)
        sb.equal(f"verdict on the {m.name} frame", False, x.verdict)
        sb.response(f"answer to the {m.name} frame", b.answer(x), result=m.result,
                    flags_set=F.RX_ERROR | F.TORQUE_ENABLED, flags_clear=F.MOVING, **kw)
        sb.torque_below("previous command (HOLD) still in force", b.monitor.last_torque(),
                        HOLD_MAX_NM)
        nxt = R.OK if m.in_sequence else R.OK_SOME_LOST
        sb.response("the next good frame", b.answer(y), result=nxt, seq=y.mosi[2])
    return run


for _m in MALFORMED:
    CASES.append(Case(_m.name, _m.clause, _m.title, _malformed_case(_m),
                      also=("P6.3", "P6.4", "P7.5" if _m.in_sequence else "P4.1")))


# ---- coverage by rule: boundaries, states, P5.3.1/P5.3.2 (they register themselves) ---

import_module("mrowa.tools.conformance.rule_cases")


# ---- last: leaves gains that RESET does not restore ------------------------------------

@case("P5.6", "SET_GAINS kp = kd = 0 on every joint: no drive towards a target")
def case_set_gains_effect(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    x = b.send(C.SetGains(0.0, 0.0, 0b111))
    b.send(_joint_move())
    b.send(C.Nop())
    sb.response("answer to SET_GAINS", b.answer(x), result=R.OK, command=5)
    sb.torque_below("zero gains, target away from the clamp", b.monitor.last_torque(),
                    HOLD_MAX_NM)


# ---- P3.1: the CRC run.json names, each on a node of its own ---------------------------

# (case name, catalogue name): at the default's width another polynomial and bit order,
# and another width (frame length 19, P3.1). Each row gets a node of its own,
# started with run.json's `crc` (docs/node-link.md N1.2), and a codec of that CRC.
CRC_ROWS = [("crc_16_kermit", "CRC-16/KERMIT"), ("crc_32", "CRC-32/ISO-HDLC")]


def _crc_case(name: str):
    def run(b: Bench, sb: Scoreboard, seed: int) -> None:
        n = b.codec.frame_len
        sb.equal(f"{name}: HELLO's frame length", n, b.node.hello.frame_len)
        x = b.send(C.Nop())
        sb.response(f"{name}: the power-on response (sealed with it)", x.status,
                    result=R.NO_PREVIOUS, crc_errors=0, rejects=0)
        x = b.send(C.TorqueEnable())
        b.send(C.Hold())
        sb.response(f"{name}: TORQUE_ENABLE", b.answer(x), result=R.OK, seq=x.mosi[2],
                    flags_set=F.TORQUE_ENABLED)
        # the default CRC's frame: another CRC field (CRC_ERROR), or another byte count
        default = Codec()
        other = default.encode_request(b.leg, b.seq, _joint_move())
        x = b.frame(other)
        want = R.CRC_ERROR if default.frame_len == n else R.LENGTH_ERROR
        sb.response(f"{name}: a JOINT_TARGETS sealed with {default.crc.spec.name} "
                    f"({default.frame_len} bytes)", b.answer(x), result=want,
                    crc_errors=int(want is R.CRC_ERROR), rejects=int(want is R.LENGTH_ERROR),
                    flags_clear=F.MOVING)
        sb.torque_below(f"{name}: the other CRC's frame not applied", b.monitor.last_torque(),
                        HOLD_MAX_NM)
        x = b.frame(_corrupt(b.codec.encode_request(b.leg, b.seq, _joint_move()), 8 * n - 1))
        sb.response(f"{name}: the last bit of its CRC field flipped", b.answer(x),
                    result=R.CRC_ERROR, flags_clear=F.MOVING)
        x = b.send(_joint_move())
        b.send(C.Nop())
        sb.response(f"{name}: JOINT_TARGETS (its own CRC)", b.answer(x), result=R.OK,
                    flags_set=F.MOVING | F.RX_ERROR)
        _pushing(b, sb, f"{name}: JOINT_TARGETS obeyed")
        b.send(C.Hold())
    return run


# last: their nodes are their own, a case after them would need the default one again
for _name, _crc in CRC_ROWS:
    CASES.append(Case(_name, "P3.1", f"run.json names {_crc}: the node frames with it (HELLO's "
                      "frame length, the power-on response, OK for its frames), a frame of the "
                      "default CRC and a flipped CRC bit are rejected", _crc_case(_crc),
                      also=("P4.2", "P4.3"), crc=_crc))


# ---- the vectors file ----------------------------------------------------------------

def load_vectors() -> dict:
    text = resources.files("mrowa.tools.conformance").joinpath("vectors.json").read_text("utf-8")
    return json.loads(text)


def check_fields(sb: Scoreboard, where: str, st: C.Status | None, want: dict) -> None:
    flags = lambda names: F(sum(int(F[n]) for n in names))   # noqa: E731
    sb.response(where, st, result=R[want["result"]] if "result" in want else None,
                seq=want.get("seq"), command=want.get("command"),
                crc_errors=want.get("crc_errors"), rejects=want.get("rejects"),
                flags_set=flags(want.get("flags_set", ())),
                flags_clear=flags(want.get("flags_clear", ())))


def by_name() -> dict[str, Case]:
    return {c.name: c for c in CASES}
