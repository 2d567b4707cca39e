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

import numpy as np

from mrowa.firmware import kinematics
from mrowa.firmware.master import walk
from mrowa.firmware.master.attitude import Attitude
from mrowa.firmware.master.error_policy import HALT_LINK, HALT_OVERCURRENT, ErrorPolicy
from mrowa.firmware.master.footholds import Footholds
from mrowa.firmware.master.imu import IMU_CS, ImuDriver
from mrowa.firmware.master.levelling import Levelling, tilt_rotation, to_level
from mrowa.firmware.master.qspi import QspiQueue
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec
from mrowa.firmware.protocol.host_messages import MasterState
from mrowa.firmware.protocol.master import LegLink

LEGS = (1, 2, 3, 4, 5, 6)
G_MM_S2 = 9806.65
ACCEL_WINDOW_NS = 20_000_000         # the half width of the IMU's filter window ...
ACCEL_WINDOW_LAG_NS = 19_000_000     # ... and its centre before the read (imu.ImuSettings)
PLAN_MEMORY_NS = 100_000_000         # the plan is kept this far back (the IMU's window)


# without levelling, the footholds drift to their mean over this many gait ticks (1 s):
# the body settles parallel to the ground its feet stand on, as a walker without an
# attitude reference does (kept as they touched, the body kept whatever tilt it had:
# 5-6.7° up the 10° ramp and 4.4° on the plateau after it; docs/imu.md)
FOLLOW_GROUND_TICKS = 50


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
    # the localisation module (docs/imu.md): read on CS6 every tick when fitted; the
    # body levelled on its attitude; the first command waits at most this long for the
    # IMU's start-up calibration (its readings begin 0.32 s after power-up, and 50 take
    # 1 s: a command at 0 s walks at 1.3 s)
    imu_fitted: bool = True
    levelling: bool = True
    max_calibration_wait_ns: int = 2_000_000_000
    # a leg whose joint tripped its overcurrent protection is re-armed (_rearm), at most
    # this many times within this long; one more trip halts the walk: a joint that
    # keeps tripping is stalled, not loaded hard for a moment
    rearm_max: int = 3
    rearm_window_ns: int = 10_000_000_000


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
        self.state = MasterState.STANDING
        self.failed_leg = 0
        self.halt_cause = 0              # error_policy.HALT_*: why the walk was halted
        self.halt_reason = ""
        self.halt_t_ns: int | None = None
        self.last_status: dict[int, C.Status] = {}
        self._startup_tick = {leg: 0 for leg in LEGS}
        self._rearm_sent: dict[int, object] = {}     # the re-arming command last sent a leg
        self.rearms: dict[int, list[int]] = {leg: [] for leg in LEGS}   # when each was re-armed
        self._clearing: set[int] = set()    # legs sent CLEAR_FAULTS, its answer not yet read
        # the gains each leg has confirmed (by accepting a SET_GAINS), and last sent
        self._gains = {leg: (settings.kp, settings.kd) for leg in LEGS}
        self._gains_sent = dict(self._gains)
        self._waited_ns = 0              # how long the lift about to start has waited
        self.imu = ImuDriver() if settings.imu_fitted else None
        self.attitude = Attitude()
        self.levelling = Levelling(enabled=settings.levelling)
        if settings.levelling:          # the footholds in the level frame (levelling.py)
            self.footholds.to_plan = self._body_to_level
        else:                           # the body parallel to the ground under its feet
            self.footholds.follow_ground_ticks = FOLLOW_GROUND_TICKS
        self._reading_t: int | None = None
        self._tilt_rot = None                # the estimate's tilt as a rotation, cached
        self._calibration_wait_ns = 0
        self._calibration_closed = False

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

    def _rearm(self, leg: int, t_ns: int):
        """A leg reporting OVERCURRENT has a joint whose drive its firmware cut (P8.4);
        left so, the joint hangs dead under the walk, its neighbours take its load and
        trip in turn (the course's stalls on the ramp, docs/cluster.md). TORQUE_ENABLE
        gives the joint its drive back, holding where it is (P8.4, P5.5), then CLEAR_FAULTS
        clears the latched flag, so that a next trip shows (P5.11); each in place of one
        foot target, as the gains are (the leg's segment runs two ticks ahead). A leg that
        would be re-armed more than rearm_max times within rearm_window_ns halts the walk.
        A CLEAR_FAULTS whose answer never came (the frame lost on the bus) leaves the same
        trip latched: it is re-armed again without counting as another."""
        st = self.last_status.get(leg)
        last = self._rearm_sent.pop(leg, None)
        if st is None or not st.flags & C.Flag.OVERCURRENT:
            self._clearing.discard(leg)             # cleared, or never tripped
            return None
        if isinstance(last, C.TorqueEnable):
            cmd = C.ClearFaults()
            self._clearing.add(leg)
        elif isinstance(last, C.ClearFaults):
            return None                 # the answer to it is still on the way (P1.3)
        else:
            # still latched: the joint tripped again after our CLEAR_FAULTS was answered
            # (or it is a first trip), or that frame was lost and this is the same trip
            lost = leg in self._clearing and st.command != C.Cmd.CLEAR_FAULTS
            self._clearing.discard(leg)
            if not lost:
                done = self.rearms[leg]
                recent = [t for t in done if t_ns - t < self.settings.rearm_window_ns]
                if len(recent) >= self.settings.rearm_max:
                    if self.state != MasterState.HALTED:
                        self._halt(leg, f"overcurrent tripped {len(recent) + 1} times within "
                                        f"{self.settings.rearm_window_ns / 1e9:g} s", HALT_OVERCURRENT)
                    return None
                done.append(t_ns)
            cmd = C.TorqueEnable()
        self._rearm_sent[leg] = cmd
        return cmd

    def on_frames(self, frames: list[tuple[int, int, bytes]]) -> list[bool]:
        """The MISO frames the last boundary clocked in (transfer time, chip-select,
        bytes), in order; one verdict each. The IMU's are judged together (imu.py)."""
        imu_frames = [(t, f) for t, cs, f in frames if cs == IMU_CS]
        imu_verdicts = iter(self.imu.judge(imu_frames) if self.imu is not None and imu_frames
                            else [False] * len(imu_frames))
        return [next(imu_verdicts) if cs == IMU_CS else self.on_miso(cs, f)
                for _t, cs, f in frames]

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
        if self.policy.record(leg, ok, reason) and self.state != MasterState.HALTED:
            self._halt(leg, reason)
        return reply.accepted

    def _halt(self, leg: int, reason: str, cause: int = HALT_LINK) -> None:
        self.state = MasterState.HALTED
        self.failed_leg = leg
        self.halt_cause = cause
        self.halt_reason = (f"leg {leg}: {reason} for {self.settings.k_ticks} gait ticks "
                            f"in a row" if cause == HALT_LINK else f"leg {leg}: {reason}")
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

    def _attitude_tick(self, t_ns: int) -> bool:
        """The IMU's newest reading into the attitude estimate (or, standing at the start,
        into its calibration); True while the walk must wait for the calibration."""
        imu = self.imu
        if imu is None or not imu.fitted:
            return False
        r = imu.reading
        fresh = r is not None and r.t_ns != self._reading_t
        if fresh:
            self._reading_t = r.t_ns
        if self.attitude.valid:
            if fresh:
                self.attitude.update(r, self._planned_body_accel_g(r.t_ns))
                self._tilt_rot = None
            return False
        if self._calibration_closed:
            return False
        # not yet calibrated: the robot stands on its start until the first command
        if fresh:
            self.attitude.calibrate(r, self._standing_up())
        due = self.planner.pending and self.planner.pending[0].at_ns <= t_ns
        if not due:
            return False
        if self.attitude.calibrated_enough and self.attitude.finish_calibration():
            return False
        self._calibration_wait_ns += self.settings.gait_tick_ns
        if self._calibration_wait_ns <= self.settings.max_calibration_wait_ns:
            return True
        # the walk goes on without an attitude for the whole run: calibrated later, away
        # from the start, the estimate would take a turned heading for 0 and a slope for
        # level
        self._calibration_closed = True
        return False

    def _planned_body_accel_g(self, t_read_ns: int):
        """The body's acceleration (O_R, g) the walk plan makes around what a reading
        saw: the part's Bartlett window (2 × 16 samples at 819.2/s) averages ±19.5 ms
        about 18 ms before the read, as the plan's second difference over ±20 ms does.
        Subtracted from the accelerometer, it leaves gravity (docs/imu.md)."""
        active = self.planner.active
        a = self.planner.stance_acceleration_mm_s2(
            t_read_ns - ACCEL_WINDOW_LAG_NS, ACCEL_WINDOW_NS,
            one_foot=active is None or active.kind != walk.TURN)
        if a is None:
            return None
        return -a[0] / G_MM_S2, -a[1] / G_MM_S2, -a[2] / G_MM_S2

    def _standing_up(self):
        """The unit normal of the plane through the six standing feet, in O_R, from the
        measured joints (None unless all six report their switch closed)."""
        if len(self.last_status) < 6:
            return None
        pts = []
        for leg, st in sorted(self.last_status.items()):
            if not st.flags & C.Flag.FOOT_CONTACT:
                return None
            g = self.planner.legs[leg - 1]
            pts.append(kinematics.leg_to_robot(g, kinematics.fk(g, np.radians(np.asarray(st.q_cdeg) / 100.0))))
        p = np.array(pts)
        _u, _s, vt = np.linalg.svd(p - p.mean(axis=0))
        n = vt[2] if vt[2][2] > 0 else -vt[2]
        return (float(n[0]), float(n[1]), float(n[2]))

    def _body_to_level(self, leg_geom, p_body):
        if not self.attitude.valid:
            return p_body
        if self._tilt_rot is None:                 # once per reading, not per foot
            roll, pitch, _ = self.attitude.rpy()
            self._tilt_rot = tilt_rotation(roll, pitch)
        return to_level(leg_geom, p_body, self._tilt_rot)

    def attitude_rpy(self) -> tuple[float, float, float] | None:
        """The attitude estimate (roll, pitch, unwrapped yaw, rad), or None without one."""
        if not self.attitude.valid:
            return None
        roll, pitch, _yaw = self.attitude.rpy()
        return roll, pitch, self.attitude.yaw_unwrapped

    def _tick(self, t_ns: int) -> None:
        self.ticks += 1
        waiting = self._attitude_tick(t_ns)
        if not waiting:
            self.planner.update(t_ns)
        if self.state != MasterState.HALTED:
            if self.planner.idle and t_ns >= self.planner.busy_until_ns:
                self.state = MasterState.DONE
            elif self.planner.active is None:
                self.state = MasterState.STANDING
            else:
                self.state = MasterState.WALKING
        # two ticks ahead: a lost frame leaves the leg a segment still under way, and
        # the stream of targets gives each segment its end velocity (P5.3.1)
        ahead_ns = 2 * self.settings.gait_tick_ns
        move_ms = ahead_ns // 1_000_000
        held = self.state != MasterState.HALTED and self._hold_for_touchdown(t_ns + ahead_ns)
        if not held:
            self.footholds.tick()
        posing = self.planner.active is not None and self.planner.active.kind == walk.POSE
        if self.attitude.valid and self.state != MasterState.HALTED and not posing:
            # (a pose command's own move sets the body's new pose; the loop holds meanwhile)
            roll, pitch, _ = self.attitude.rpy()
            want = self.planner.pose
            self.levelling.update(self.settings.gait_tick_ns * 1e-9, roll, pitch,
                                  want.roll_rad, want.pitch_rad)
        if self.imu is not None:
            for frame in self.imu.queue(t_ns):     # the IMU's queue runs first (docs/imu.md)
                self.qspi.push(IMU_CS, frame)
        turning = self.planner.active is not None and self.planner.active.kind == walk.TURN
        gains = ((self.settings.turn_kp, self.settings.turn_kd) if turning
                 else (self.settings.kp, self.settings.kd))
        for leg in LEGS:
            cmd = self._startup(leg)
            if cmd is None and self.state != MasterState.HALTED:
                cmd = self._rearm(leg, t_ns)
            if cmd is None and self._gains[leg] != gains and self.ticks % 3 == leg % 3:
                # one tick without a target is harmless: the leg's segment runs two ahead
                cmd = C.SetGains(*gains)
                self._gains_sent[leg] = gains
            if cmd is None:
                t_target = t_ns + ahead_ns
                seg = self.planner.segment(leg, t_target)
                p, _phase = self.planner.target(leg, t_target)
                if self.state != MasterState.HALTED:
                    p_plan = p
                    p = self.footholds.adjust(leg, p, seg, self.planner.progress(seg, t_target),
                                              t_target, check=False)
                    p = self.footholds.reachable(leg, self.levelling.to_body(
                        self.planner.legs[leg - 1], p), p_plan)
                cmd = C.FootTarget(float(p[0]), float(p[1]), float(p[2]), move_ms)
            self.qspi.push(leg - 1, self.links[leg].request(cmd))
        self.planner.prune(t_ns - PLAN_MEMORY_NS)
