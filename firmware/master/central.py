"""The central unit's firmware (MC332): the gait tick, the QSPI traffic to the six legs,
and the error policy. It touches its chip only through the QSPI queue and the time.

Every gait tick (default 50 Hz) each leg gets its absolute foot target, `lookahead`
ahead on the planned path with a move time of the same length, so the leg's Hermite
generator always has somewhere to go and a lost or rejected frame is simply superseded.
The MISO bytes clocked in with a leg's frame answer its previous frame (pipelined);
they decide whether that leg's link was good this tick.
"""

from __future__ import annotations

from dataclasses import dataclass

from mrowa.firmware.master import walk
from mrowa.firmware.master.error_policy import ErrorPolicy
from mrowa.firmware.master.footholds import Footholds
from mrowa.firmware.master.qspi import QspiQueue
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec
from mrowa.firmware.protocol.master import LegLink

LEGS = (1, 2, 3, 4, 5, 6)
STANDING, WALKING, HALTED, DONE = 0, 1, 2, 3


@dataclass(frozen=True)
class MasterSettings:
    gait_tick_ns: int = 20_000_000
    k_ticks: int = 10
    watchdog_ms: int = 200          # sent to every leg at start: ten ticks without a frame
    # Walking gains, sent to every leg at start (8.8 fixed point on the wire) ...
    kp: float = 32.0
    kd: float = 3.0
    # ... and while turning: the turn's chords make the stance feet disagree by about a
    # millimetre, which stiff loops turn into fighting currents (measured: kp 32 turns
    # 50° of 90° and trips the overcurrent protection; kp 12 turns 87°). Straight walking
    # wants the stiff loop: the master's odometry (and so the host's map) drifts with the
    # soft one (14 mm against 3.8 mm map error on the default course).
    turn_kp: float = 12.0
    turn_kd: float = 3.0
    # a lift waits at most this long for the lowering tripod to stand (gait.LegMove)
    max_touchdown_wait_ns: int = 300_000_000


class CentralUnit:
    def __init__(self, planner: walk.WalkPlanner, codec: Codec, settings: MasterSettings):
        self.planner = planner
        self.settings = settings
        self.links = {leg: LegLink(leg, codec) for leg in LEGS}
        self.policy = ErrorPolicy(settings.k_ticks)
        self.qspi = QspiQueue()
        self.footholds = Footholds(list(planner.legs))
        self.next_tick_ns = 0
        self.ticks = 0
        self.state = STANDING
        self.failed_leg = 0
        self.halt_reason = ""
        self.halt_t_ns: int | None = None
        self.last_status: dict[int, C.Status] = {}
        self._startup_tick = {leg: 0 for leg in LEGS}
        # the gains each leg has confirmed (by accepting a SET_GAINS), and last sent
        self._gains = {leg: (settings.kp, settings.kd) for leg in LEGS}
        self._gains_sent = dict(self._gains)
        self._waited_ns = 0              # how long the lift about to start has waited

    def _startup(self, leg: int):
        """Until a leg reports its torque on, it gets the start-up commands instead of
        foot targets, over and over: the watchdog setting, the walking gains, then
        torque enable. A lost or rejected start-up frame is simply sent again."""
        st = self.last_status.get(leg)
        if st is not None and st.flags & C.Flag.TORQUE_ENABLED:
            return None
        k = self._startup_tick[leg] % 3
        self._startup_tick[leg] += 1
        if k == 0:
            return C.SetWatchdog(self.settings.watchdog_ms)
        if k == 1:
            return C.SetGains(self.settings.kp, self.settings.kd)
        return C.TorqueEnable()

    def on_miso(self, cs: int, frame: bytes) -> bool:
        """One MISO frame clocked in with our frame to chip-select `cs`. Returns whether
        the master accepted it (the ledger's verdict for the MISO direction)."""
        leg = cs + 1
        if leg not in self.links:
            return False
        reply = self.links[leg].reply(frame)
        if not reply.accepted:
            ok, reason = False, f"no valid answer ({reply.error})"
        elif not reply.answers_previous:
            ok, reason = False, "answered an older frame" if reply.missed else "no answer yet"
            if reply.status is not None and reply.status.result is C.Result.NO_PREVIOUS:
                ok = True
        elif not reply.status.result.accepted:
            ok, reason = False, f"rejected our frame ({reply.status.result.name})"
        else:
            ok, reason = True, ""
        if reply.accepted and reply.status is not None:
            self.last_status[leg] = reply.status
            if ok and reply.status.command == C.Cmd.SET_GAINS:
                self._gains[leg] = self._gains_sent[leg]
            if ok:
                self.footholds.on_status(leg, reply.status)
        if self.policy.record(leg, ok, reason) and self.state != HALTED:
            self._halt(leg, reason)
        return reply.accepted

    def _halt(self, leg: int, reason: str) -> None:
        self.state = HALTED
        self.failed_leg = leg
        self.halt_reason = (f"leg {leg}: {reason} for {self.settings.k_ticks} gait ticks "
                            f"in a row")
        self.halt_t_ns = self.next_tick_ns
        self.planner.halt(self.next_tick_ns)

    def _hold_for_touchdown(self, t_target: int) -> bool:
        """The moves that wait for other legs' touchdown (a tripod's lift) and would
        start in this tick's target: while those legs do not stand, hold the whole plan
        one tick, at most max_touchdown_wait_ns in all. Only moves not yet begun are
        held, so the targets already sent stay on the path."""
        tick = self.settings.gait_tick_ns
        waiting = False
        for leg in LEGS:
            seg = self.planner.segment(leg, t_target)
            if seg.after_touchdown and t_target - tick < seg.t0 <= t_target:
                if not all(self.footholds.stands(j) for j in seg.after_touchdown):
                    waiting = True
                    break
        if not waiting or self._waited_ns >= self.settings.max_touchdown_wait_ns:
            self._waited_ns = 0
            return False
        self.planner.delay(seg.t0, tick)
        self._waited_ns += tick
        return True

    def advance(self, t_start_ns: int, t_end_ns: int) -> list[tuple[int, bytes]]:
        """Run the gait ticks that fall in [t_start, t_end); return the transfers the
        QSPI clocks at t_end."""
        while self.next_tick_ns < t_end_ns:
            self._tick(self.next_tick_ns)
            self.next_tick_ns += self.settings.gait_tick_ns
        return self.qspi.take()

    def _tick(self, t_ns: int) -> None:
        self.ticks += 1
        self.planner.update(t_ns)
        if self.state != HALTED:
            self.state = DONE if self.planner.idle and t_ns >= self.planner.busy_until_ns else (
                STANDING if self.planner.active is None else WALKING)
        # two ticks ahead: a lost frame leaves the leg a segment still under way, and
        # the stream of targets gives each segment its end velocity (P5.3.1)
        ahead_ns = 2 * self.settings.gait_tick_ns
        move_ms = ahead_ns // 1_000_000
        held = self.state != HALTED and self._hold_for_touchdown(t_ns + ahead_ns)
        if not held:
            self.footholds.tick()
        turning = self.planner.active is not None and self.planner.active.kind == walk.TURN
        gains = ((self.settings.turn_kp, self.settings.turn_kd) if turning
                 else (self.settings.kp, self.settings.kd))
        for leg in LEGS:
            cmd = self._startup(leg)
            if cmd is None and self._gains[leg] != gains and self.ticks % 3 == leg % 3:
                # one tick without a target is harmless: the leg's segment runs two ahead
                cmd = C.SetGains(*gains)
                self._gains_sent[leg] = gains
            if cmd is None:
                t_target = t_ns + ahead_ns
                seg = self.planner.segment(leg, t_target)
                p, _phase = self.planner.target(leg, t_target)
                if self.state != HALTED:
                    p = self.footholds.adjust(leg, p, seg, self.planner.progress(seg, t_target),
                                              t_target)
                cmd = C.FootTarget(float(p[0]), float(p[1]), float(p[2]), move_ms)
            self.qspi.push(leg - 1, self.links[leg].request(cmd))
        self.planner.prune(t_ns)
