"""Cases for the clauses that make docs/protocol.md complete for an outside implementer
(issue 16): the power-on answer, what a joint-limit event is, MOVING, the foot switch's
debounce, the order of the e-stop refusal against the content checks, which rejected
frames feed the watchdog, the units of the gains, what RESET keeps, and the master's
frame period and watchdog setting. Each cites the clause it checks; each would have
caught a place where the code and the spec disagreed, or where the spec was silent.

Leg cases run after those of leg_cases.py (runner.leg_case_list): the first is a fresh
process, so the gains leg_cases.py leaves behind do not matter; the gain cases come last,
as they leave gains of their own that RESET keeps (P5.9).
"""

from __future__ import annotations

import math
import random
import struct

from mrowa.bus.faults import seed_for
from mrowa.cluster.master_node import build as build_master
from mrowa.cluster.options import RunOptions
from mrowa.firmware import kinematics
from mrowa.firmware.protocol import commands as C
from mrowa.scenario import default as default_scenario
from mrowa.tools.conformance.bench import Bench
from mrowa.tools.conformance.leg_cases import Case
from mrowa.tools.conformance.master_cases import MasterBench, MasterCase
from mrowa.tools.conformance.scoreboard import Scoreboard
from mrowa.tools.conformance.stand import CLAMP_DEG

F = C.Flag
R = C.Result
MS = 1_000_000
PUSH_MIN_NM = 0.02          # as leg_cases.py: a commanded motion against the clamp
HOLD_MAX_NM = 0.05          # holding the measured position: about nothing
UP_DEG = tuple(v + 25.0 for v in CLAMP_DEG)     # +25° on each joint: every torque positive

LEG_CASES: list[Case] = []
MASTER_CASES: list[MasterCase] = []


def case(clause: str, title: str, fresh: bool = False, also: tuple[str, ...] = ()):
    def deco(fn):
        LEG_CASES.append(Case(fn.__name__.removeprefix("case_"), clause, title, fn, fresh, also))
        return fn
    return deco


def _up(ms: int = 50) -> C.JointTargets:
    return C.JointTargets(*UP_DEG, ms)


def _pushing(b: Bench, sb: Scoreboard, where: str) -> None:
    sb.torque_towards(where, b.monitor.last_torque(), (1, 1, 1), PUSH_MIN_NM)


def _ranges_deg(b: Bench) -> list[list[float]]:
    return default_scenario().geometry.leg(b.leg).joint_ranges_deg


# ---- power-on (fresh: the first of these cases) ---------------------------------------

@case("P8.6", "the power-on answer: NO_PREVIOUS, seq and command 0, counters zero, no "
              "flag at all (JOINT_LIMIT included), the measured angles", fresh=True,
      also=("P8.4", "P2.2"))
def case_power_on_answer(b: Bench, sb: Scoreboard, seed: int) -> None:
    rng = random.Random(seed_for(seed, "conformance.power_on_answer"))
    q = (rng.uniform(-30, 30), rng.uniform(10, 50), rng.uniform(-120, -60))
    b.stand.set_deg(*q)
    b.idle_ns(20 * MS)
    x = b.send(C.Nop())
    sb.response("the power-on response", x.status, result=R.NO_PREVIOUS, seq=0, command=0,
                crc_errors=0, rejects=0, flags_clear=F(0xFF),
                q_cdeg=tuple(int(round(v * 100)) for v in q), q_tol_cdeg=20)
    b.stand.set_deg(*CLAMP_DEG)
    b.idle_ns(10 * MS)


# ---- P8.4: a joint-limit event -------------------------------------------------------

@case("P8.4", "JOINT_LIMIT: a reference at a range's end latches it with torque on, not "
              "with torque off; 1° inside the range does not; it reads set while there")
def case_joint_limit_reference(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.ClearFaults())
    hi = _ranges_deg(b)[0][1]
    inside = C.JointTargets(hi - 1.0, CLAMP_DEG[1], CLAMP_DEG[2], 30)
    at_end = C.JointTargets(hi, CLAMP_DEG[1], CLAMP_DEG[2], 30)
    b.send(C.TorqueEnable())
    b.send(inside)
    b.idle_ns(40 * MS)
    x = b.send(C.Nop())
    sb.response(f"reference at q1 = {hi - 1.0:g}° (1° inside), torque on", b.answer(x),
                result=R.OK, flags_clear=F.JOINT_LIMIT)
    b.send(C.Hold())
    b.send(C.TorqueDisable())
    b.send(at_end)
    b.idle_ns(40 * MS)
    x = b.send(C.Nop())
    sb.response(f"reference at q1 = {hi:g}° (the range's end), torque off", b.answer(x),
                flags_clear=F.JOINT_LIMIT)
    b.send(C.Hold())
    b.send(C.TorqueEnable())
    b.send(at_end)
    b.idle_ns(40 * MS)
    x = b.send(C.ClearFaults())
    sb.response(f"reference at q1 = {hi:g}°, torque on, after CLEAR_FAULTS (still there)",
                b.answer(x), result=R.OK, flags_set=F.JOINT_LIMIT | F.TORQUE_ENABLED)
    b.send(C.Hold())
    b.send(C.TorqueDisable())
    x = b.send(C.Nop())
    sb.response("back from the limit (latched)", b.answer(x), flags_set=F.JOINT_LIMIT)
    x = b.send(C.ClearFaults())
    sb.response("CLEAR_FAULTS away from the limit", b.answer(x), result=R.OK,
                flags_clear=F.JOINT_LIMIT)


# ---- the signs of Eqs. (2)-(5) (docs/geometry.md) --------------------------------------

@case("P5.3", "FOOT_TARGET signs (docs/geometry.md Eqs. (2)–(5)): a foot target 15° up "
              "every joint from the clamp, y > 0, drives every joint positive")
def case_foot_target_signs(b: Bench, sb: Scoreboard, seed: int) -> None:
    geom = default_scenario().geometry.leg(b.leg)
    q = [math.radians(v + 15.0) for v in CLAMP_DEG]
    x, y, z = (round(float(v), 1) for v in kinematics.fk(geom, q))
    b.sync()
    b.send(C.TorqueEnable())
    a = b.send(C.FootTarget(x, y, z, 50))
    b.send(C.Nop())
    sb.response(f"answer to FOOT_TARGET ({x}, {y}, {z}) mm", b.answer(a), result=R.OK)
    _pushing(b, sb, f"towards q = CLAMP + 15° on each joint, y = {y} mm > 0")


# ---- P6.5.1: MOVING ------------------------------------------------------------------

@case("P6.5.1", "MOVING: set from the accepted target until its move time has run, "
                "cleared by TORQUE_DISABLE")
def case_moving_until_the_move_ends(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    x = b.send(_up(40))                                   # t0
    b.idle_ns(20 * MS)
    y = b.send(C.Nop())                                   # t0 + 30 ms: 10 ms to go
    b.idle_ns(10 * MS)
    z = b.send(C.Nop())                                   # t0 + 50 ms: ended 10 ms ago
    sb.response("answer to a 40 ms JOINT_TARGETS", b.answer(x), result=R.OK, flags_set=F.MOVING)
    sb.response("30 ms into the 40 ms move", b.answer(y), flags_set=F.MOVING)
    sb.response("50 ms after the 40 ms move began", b.answer(z), flags_clear=F.MOVING)
    b.send(_up(500))
    x = b.send(C.TorqueDisable())
    sb.response("TORQUE_DISABLE 10 ms into a 500 ms move", b.answer(x), result=R.OK,
                flags_clear=F.MOVING | F.TORQUE_ENABLED)


# ---- P6.5.2: the foot switch's debounce ----------------------------------------------

@case("P6.5.2", "FOOT_CONTACT: a closure of 4 ms never shows, one of 9 ms does; an "
                "opening of 3 ms leaves it set, one of 14 ms clears it")
def case_foot_switch_debounce(b: Bench, sb: Scoreboard, seed: int) -> None:
    # each answer is the register loaded just after its frame, clocked out by the next
    # transfer whenever that comes (P1.3, P6.2): the answers are read at the end, so
    # fetching one sends nothing in between
    b.sync()
    b.idle_ns(20 * MS)
    b.stand.foot_contact = True
    b.idle_ns(3 * MS)
    x3 = b.send(C.Nop(), period_ns=1 * MS)     # after 3 closed ticks; its own is the 4th
    b.stand.foot_contact = False
    x4 = b.send(C.Nop(), period_ns=1 * MS)     # after the 4 closed ticks
    b.idle_ns(20 * MS)
    b.stand.foot_contact = True
    b.idle_ns(9 * MS)
    x9 = b.send(C.Nop(), period_ns=1 * MS)     # after 9 closed ticks; its own is the 10th
    b.stand.foot_contact = False
    b.idle_ns(3 * MS)
    o3 = b.send(C.Nop(), period_ns=1 * MS)     # after 3 open ticks
    b.idle_ns(10 * MS)
    o14 = b.send(C.Nop())                      # after 14 open ticks
    sb.response("switch closed for 3 ms", b.answer(x3), flags_clear=F.FOOT_CONTACT)
    sb.response("switch closed for 4 ms, then open", b.answer(x4), flags_clear=F.FOOT_CONTACT)
    sb.response("switch closed for 9 ms", b.answer(x9), flags_set=F.FOOT_CONTACT)
    sb.response("switch open again for 3 ms", b.answer(o3), flags_set=F.FOOT_CONTACT)
    sb.response("switch open for 14 ms", b.answer(o14), flags_clear=F.FOOT_CONTACT)


# ---- P4.10: the e-stop refusal comes after the content checks ---------------------------

def _jt_payload(q_cdeg, move_ms: int = 50) -> bytes:
    return struct.pack(">hhhH", *q_cdeg, move_ms)


@case("P4.10", "while ESTOP is latched a frame that fails a check of P4.2–P4.7 gets that "
               "check's result and is counted; only a valid one gets ESTOP_LATCHED",
      also=("P8.5",))
def case_estop_after_content_checks(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.EmergencyStop())
    out_of_range = b.frame(b.raw(2, _jt_payload((12000, 5500, -6500))))      # q1 = 120°
    unknown = b.frame(b.raw(0x0B))
    valid = b.send(_up())
    b.send(C.Nop())                      # (the 3-byte transfer clocks out only 3 bytes)
    too_short = b.frame(b.request(_up())[:3])
    sb.response("JOINT_TARGETS q1 = 120° while stopped", b.answer(out_of_range),
                result=R.OUT_OF_RANGE, rejects=1, flags_set=F.ESTOP | F.RX_ERROR)
    sb.response("command 0x0B while stopped", b.answer(unknown), result=R.UNKNOWN_COMMAND,
                rejects=2, flags_set=F.ESTOP)
    sb.response("a valid JOINT_TARGETS while stopped", b.answer(valid),
                result=R.ESTOP_LATCHED, rejects=2, flags_set=F.ESTOP)
    sb.response("a 3-byte frame while stopped", b.answer(too_short), result=R.LENGTH_ERROR,
                rejects=3, flags_set=F.ESTOP)


# ---- P7.6: what feeds the watchdog -----------------------------------------------------

@case("P7.6", "WRONG_SEQ frames do not feed the watchdog (80 ms of them: WATCHDOG with "
              "a 30 ms timeout)", also=("P7.4",))
def case_wrong_seq_starves_the_watchdog(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.SetWatchdog(30))
    xs = []
    for _ in range(8):
        b.seq = (b.seq + 16) & 0xFF                      # Δ = 17 from the last one taken
        xs.append(b.send(C.Nop()))
    y = b.send(C.Nop())                                  # in sequence after the last
    b.send(C.Nop())
    sb.response("answer to a jump of 17", b.answer(xs[-1]), result=R.WRONG_SEQ)
    sb.response("after 80 ms of WRONG_SEQ frames", b.answer(y), result=R.OK,
                flags_set=F.WATCHDOG)


@case("P7.6", "REPEATED_SEQ frames do not feed the watchdog (80 ms of one frame "
              "replayed: WATCHDOG with a 30 ms timeout)", also=("P7.3",))
def case_repeated_seq_starves_the_watchdog(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.SetWatchdog(30))
    x = b.send(C.Nop())
    s = x.mosi[2]
    reps = [b.frame(b.codec.encode_request(b.leg, s, C.Nop())) for _ in range(8)]
    y = b.send(C.Nop())                                  # seq s + 1
    b.send(C.Nop())
    sb.response("answer to the replayed frame", b.answer(reps[-1]), result=R.REPEATED_SEQ)
    sb.response("after 80 ms of replays", b.answer(y), result=R.OK, flags_set=F.WATCHDOG)


# ---- last: the gains (RESET keeps them) -----------------------------------------------

@case("P5.6.1", "kp in duty per encoder count: kp = 1/256 does not move a 25° error, "
                "kp = 1 drives it at full duty")
def case_gain_units_kp(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    b.send(C.SetGains(1 / 256, 0.0, 0b111))
    b.send(_up(20))
    b.idle_ns(30 * MS)
    sb.torque_below("kp = 1/256, 25° of error (1.1 duty steps)", b.monitor.last_torque(),
                    HOLD_MAX_NM)
    b.send(C.SetGains(1.0, 0.0, 0b111))
    b.send(C.Nop())
    _pushing(b, sb, "kp = 1, 25° of error (284 counts: full duty)")


@case("P5.6.1", "kd in duty per 1/16 count per ms of velocity error: with kp = 0, kd = "
                "1/256 gives no drive mid-move, kd = 8 drives towards the target")
def case_gain_units_kd(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.TorqueEnable())
    for kd, push in ((1 / 256, False), (8.0, True)):
        b.send(C.SetGains(0.0, kd, 0b111))
        b.send(C.Hold())
        b.send(_up(200))
        for _ in range(9):                               # to mid-move, the reference's top
            b.send(C.Nop())                              # speed (NOPs: the watchdog is fed)
        where = f"kp = 0, kd = {kd:g}, halfway through a 25° move in 200 ms"
        if push:
            _pushing(b, sb, where)
        else:
            sb.torque_below(where, b.monitor.last_torque(), HOLD_MAX_NM)


@case("P5.9", "RESET keeps the gains SET_GAINS set (kp = kd = 0: no drive after RESET)",
      also=("P5.6",))
def case_reset_keeps_gains(b: Bench, sb: Scoreboard, seed: int) -> None:
    b.sync()
    b.send(C.SetGains(0.0, 0.0, 0b111))
    x = b.send(C.Reset())
    b.send(C.TorqueEnable())
    b.send(_up())
    b.send(C.Nop())
    sb.response("answer to RESET", b.answer(x), result=R.OK)
    sb.torque_below("after RESET, zero gains kept, target away from the clamp",
                    b.monitor.last_torque(), HOLD_MAX_NM)
    b.send(C.SetGains(32.0, 3.0, 0b111))                 # the built-in leg's own again


# ---- the master's side ---------------------------------------------------------------

def case_master_frame_period(seed: int, sb: Scoreboard) -> int:
    """P1.5: one request to every leg each gait tick, the ticks a gait tick apart."""
    b = MasterBench(seed)
    b.run_ticks(60)
    period = b.unit.settings.gait_tick_ns
    sb.equal("the master's gait tick (the frame period), ns", 20_000_000, period)
    for leg in range(1, 7):
        ticks = [s.tick for s in b.sent if s.leg == leg]
        sb.equal(f"requests to leg {leg} per gait tick over 60 ticks", list(range(1, 61)), ticks)
        # the IMU's frames lead each tick's queue, so a leg's place in it moves a little
        times = [s.t_ns for s in b.sent if s.leg == leg]
        gaps = [t1 - t0 for t0, t1 in zip(times, times[1:])]
        sb.true(f"time between two requests to leg {leg}",
                all(abs(g - period) < 1_000_000 for g in gaps),
                f"expected {period / 1e6:g} ms ± 1 ms, got {min(gaps) / 1e6:g}…{max(gaps) / 1e6:g} ms")
    return b.t_ns


def case_master_sets_watchdog(seed: int, sb: Scoreboard) -> int:
    """P8.1: the master's first request to every leg sets its watchdog to ten gait ticks."""
    b = MasterBench(seed)
    b.run_ticks(5)
    ms = 10 * build_master(RunOptions(seed=seed)).settings.gait_tick_ns // 1_000_000
    sb.equal("ten gait ticks, ms", 200, ms)
    for leg in range(1, 7):
        first = next((s.command for s in b.sent if s.leg == leg), None)
        sb.equal(f"the master's first request to leg {leg}", C.SetWatchdog(ms), first)
        accepted = [c for c in b.accepted[leg] if isinstance(c, C.SetWatchdog)]
        sb.equal(f"leg {leg}'s watchdog after start-up, ms", ms,
                 b.endpoints[leg].watchdog_ms if accepted else None)
    return b.t_ns


MASTER_CASES += [
    MasterCase("master_frame_period", "P1.5",
               "one request to every leg each gait tick (20 ms), the ticks 20 ms apart",
               case_master_frame_period),
    MasterCase("master_sets_watchdog", "P8.1",
               "the master's first request to each leg: SET_WATCHDOG 200 ms (ten gait ticks)",
               case_master_sets_watchdog),
]
