"""The leg firmware: the servo loop that the timer interrupt runs, and the command
interface the protocol endpoint calls. It touches its chip only through the
peripherals (peripherals.py); one joint's pieces are curve/motion (the Hermite
keypoint queue), pd, safety (limits, overcurrent), pwm; the foot switch is debounced.

One tick, per joint: read the encoder -> position and filtered velocity; read the ATD
-> overcurrent check; advance the trajectory -> seek position and velocity; PD ->
signed drive; remove any outward drive past a limit; write the PWM.
"""

from __future__ import annotations

import math

from mypy_extensions import mypyc_attr

from mrowa.firmware import kinematics
from mrowa.firmware.kinematics import LegGeometry

from . import pwm
from .commands import (MAX_MOVE_TIME_MS, CommandRejected, CommandResult, CutDrives,
                       HoldPosition, JointKeypoint, JointStatus, LegStatus, MoveFoot, MoveJoints,
                       SetJointGains, SetTorque)
from .config import LegFirmwareConfig
from .encoder import COUNTS_PER_RAD, signed_position
from .footswitch import Debounce
from .motion import Keypoint, MotionQueue
from .pd import PD, VEL_SCALE
from .peripherals import JOINTS, LegPeripherals
from .safety import OverCurrent, limit_drive


def _move_time(ms, field="move_time_ms") -> float:
    if isinstance(ms, bool) or not isinstance(ms, (int, float)) or not math.isfinite(ms) \
            or not 0 <= ms <= MAX_MOVE_TIME_MS:
        raise CommandRejected(field, f"must be 0..{MAX_MOVE_TIME_MS} ms, got {ms!r}")
    return float(ms)


def _finite(v, field) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CommandRejected(field, f"must be a finite number, got {v!r}")
    return float(v)


def _joint(j, field="joint") -> int:
    if isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= JOINTS:
        raise CommandRejected(field, f"must be 1..{JOINTS}, got {j!r}")
    return j - 1


# P5.3.2 touchdown: a standing foot is not pressed below where its switch closed faster
# than TOUCHDOWN_SINK_MM_PER_S (a landing's press would lift the body off the other feet:
# docs/notes.md; the sink is the master's body-lift rate, so the standing feet can raise
# the body up a slope), and a foot that meets the ground with its move still going down
# is stopped there within TOUCHDOWN_STOP_MS
TOUCHDOWN_PRELOAD_MM = 0.0
TOUCHDOWN_STOP_MS = 30.0
TOUCHDOWN_SINK_MM_PER_S = 5.0


# compiled (mrowa/native.py), but a Python class: the conformance mutants and the tests
# patch its methods and its instances' (a native class has no __dict__ to patch)
@mypyc_attr(native_class=False)
class LegFirmware:
    def __init__(self, periph: LegPeripherals, geom: LegGeometry,
                 config: LegFirmwareConfig | None = None):
        self.periph = periph
        self.geom = geom
        self.config = cfg = config or LegFirmwareConfig()
        self.tick_ms = cfg.tick_ms
        self.ticks = 0
        self.zero = list(cfg.encoder_zero_counts)
        # limits in counts, inside the range so the limit is never overstepped by rounding
        self.min_counts = [math.ceil(lo * COUNTS_PER_RAD) for lo, _ in geom.joint_ranges_rad]
        self.max_counts = [math.floor(hi * COUNTS_PER_RAD) for _, hi in geom.joint_ranges_rad]
        self.pd = [PD(*g) for g in cfg.gains]
        scale = cfg.current_scale
        self.scale = scale
        self.overcurrent = [OverCurrent(scale.zero_counts, scale.counts_away(cfg.overcurrent_peak_a),
                                        cfg.overcurrent_peak_ticks, scale.counts_away(cfg.overcurrent_mean_a),
                                        cfg.overcurrent_filter_shift) for _ in range(JOINTS)]
        self.window = cfg.velocity_window_ticks
        self._window_shift = self.window.bit_length() - 1
        self._vel_from_counts_per_ms = VEL_SCALE * self.tick_ms   # counts/ms -> VEL_SCALE/tick
        self.debounce = Debounce(cfg.debounce_ticks)
        self.torque_on = [False] * JOINTS
        self.estop = False
        self.atd = [scale.zero_counts] * JOINTS
        self.drive = [0] * JOINTS
        self.boot()
        # (time ms, q rad) of the last foot target: P5.3.1
        self._last_foot: tuple[float, tuple[float, float, float]] | None = None
        # P5.3.2's floor: foot z (O_i) where the switch closed, sunk since
        self._touch_z_mm: float | None = None
        self._floor_ms = 0.0            # when that floor last moved (or was last asked to)
        self._asked_z_mm: float | None = None     # the z the last foot target asked for
        # the foot target being followed (O_i, as taken)
        self._foot_target_mm: tuple[float, float, float] | None = None
        # (counts, ms) commanded with torque off
        self._target_while_off: list[tuple[float, float] | None] = [None] * JOINTS
        self._current_zero = scale.zero_counts
        self._current_limit_counts = scale.counts_away(cfg.current_limit_a)
        self._rows_of: list[MotionQueue] | None = None   # the motion list _rows was gathered from
        self._rows: tuple[tuple[int, int, list[int], MotionQueue, int, int, OverCurrent, PD], ...] = ()
        for j in range(JOINTS):
            pwm.release(periph, j)

    def boot(self) -> None:
        """Start-up, before the timer interrupt runs: read every encoder and hold there
        (the seek, the velocity window and the trajectory start from the measured angle,
        so nothing is at a limit that the joints are not at: protocol P8.4, P8.6)."""
        self.position = [signed_position(self.periph.encoder_read(j), self.zero[j])
                         for j in range(JOINTS)]
        self.velocity = [0] * JOINTS                       # VEL_SCALE-ths of a count per tick
        self.seek = [float(p) for p in self.position]
        self.seek_velocity = [0.0] * JOINTS                # counts/ms
        self._history = [[p] * self.window for p in self.position]   # ring of past positions
        self._hist_i = 0
        self.motion = [MotionQueue(float(p)) for p in self.position]
        self.at_limit = [False] * JOINTS

    @property
    def timer_period_ns(self) -> int:
        return self.config.tick_ns

    # ---- the timer interrupt ------------------------------------------------------
    def _servo_rows(self) -> tuple:
        """Per joint, what the servo loop touches: the objects themselves, gathered once
        (again after boot(), which makes new rings and queues) so a tick does not look
        each one up through its list."""
        self._rows_of = self.motion
        self._rows = tuple(
            (j, self.zero[j], self._history[j], self.motion[j], self.min_counts[j],
             self.max_counts[j], self.overcurrent[j], self.pd[j])
            for j in range(JOINTS))
        return self._rows

    def on_timer(self) -> None:
        periph = self.periph
        encoder_read, atd_read = periph.encoder_read, periph.atd_read
        self.ticks += 1
        dt = self.tick_ms
        slot = self._hist_i                  # the oldest sample in every joint's ring
        self._hist_i = (slot + 1) % self.window
        shift = self._window_shift
        vscale = self._vel_from_counts_per_ms
        zero_c, limit_c = self._current_zero, self._current_limit_counts
        position, velocity, atds, seeks, seek_velocity, drive, at_limit, torque_on = (
            self.position, self.velocity, self.atd, self.seek, self.seek_velocity, self.drive,
            self.at_limit, self.torque_on)
        rows = self._rows if self._rows_of is self.motion else self._servo_rows()
        for j, zero, hist, motion, lo, hi_c, overcurrent, pd in rows:
            pos = signed_position(encoder_read(j), zero)
            vel = ((pos - hist[slot]) * VEL_SCALE) >> shift    # mean velocity over the window
            hist[slot] = pos
            position[j] = pos
            velocity[j] = vel
            atd = atd_read(j)
            atds[j] = atd
            seek_p, seek_v = motion.next(dt)
            # keypoint tangents can carry a curve past a limit between keypoints: clamp
            if seek_p > hi_c:
                seek_p, seek_v = float(hi_c), 0.0
            elif seek_p < lo:
                seek_p, seek_v = float(lo), 0.0
            seeks[j] = seek_p
            seek_velocity[j] = seek_v
            if overcurrent.sample(atd) and torque_on[j]:
                self._cut(j)
            # at a limit (protocol P8.4): there or past it, or, driven, held against it
            # by a seek at the limit (a free joint's seek pushes nothing)
            if not torque_on[j]:
                at_limit[j] = pos <= lo or pos >= hi_c
                drive[j] = 0
                continue
            at_limit[j] = pos <= lo or pos >= hi_c or seek_p <= lo or seek_p >= hi_c
            out = pd.output(round(seek_p) - pos, int(seek_v * vscale) - vel)
            out = limit_drive(out, pos, lo, hi_c)
            # current limit (foldback): each ATD count above the limit takes one PWM
            # step off the drive's magnitude (2.4 mA ≈ 0.03 V of 7.2 V), so a landing or
            # a hard acceleration stays under the peak trip; the sustained trip still
            # catches a stall
            over = (atd - zero_c if atd >= zero_c else zero_c - atd) - limit_c
            if over > 0 and out:
                out = max(0, out - over) if out > 0 else min(0, out + over)
            drive[j] = out
            pwm.apply(periph, j, out)
        was_down = self.debounce.state
        if self.debounce.sample(periph.gpio_foot()) != was_down:
            # P5.3.2 touchdown: remember where the foot met the ground (FK once per
            # touchdown, not per tick); lift-off forgets it
            if was_down:
                self._touch_z_mm = None
            else:
                self._touch_z_mm = float(kinematics.fk(self.geom, [p / COUNTS_PER_RAD for p in self.position])[2])
                self._floor_ms = self.ticks * self.tick_ms
                self._stop_at_touchdown()

    def _stop_at_touchdown(self) -> None:
        """P5.3.2: a foot that meets the ground while its move still goes further down
        (an early touchdown: a step, a slope) stops there. The move is replaced by one from
        where the joints are to the target's x, y at the touchdown height, over
        TOUCHDOWN_STOP_MS; run on, it would press the foot into the ground for up to a
        gait tick and tip the body off its other feet."""
        target, touch = self._foot_target_mm, self._touch_z_mm
        if target is None or touch is None:
            return
        floor = touch - TOUCHDOWN_PRELOAD_MM
        if target[2] >= floor or not all(self.torque_on):
            return
        p = (target[0], target[1], floor)
        try:
            q = kinematics.ik(self.geom, p)
        except kinematics.KinematicsError:
            return                       # the move in flight stays: nothing half-done
        self._foot_target_mm = p
        if self._last_foot is not None:  # the stream (P5.3.1) goes on from where it stopped
            self._last_foot = (self._last_foot[0], q)
        for j in range(JOINTS):
            self.motion[j].reset(self._clamp(j, float(self.position[j]))[0])
        self._move_all(q, TOUCHDOWN_STOP_MS)

    def _cut(self, j: int) -> None:
        self.torque_on[j] = False
        self.drive[j] = 0
        pwm.release(self.periph, j)
        self.motion[j].reset(float(self.position[j]))

    # ---- commands -----------------------------------------------------------------
    def command(self, cmd) -> CommandResult:
        if isinstance(cmd, MoveFoot):
            return self.foot_target(cmd.x_mm, cmd.y_mm, cmd.z_mm, cmd.move_time_ms)
        if isinstance(cmd, MoveJoints):
            return self.joint_targets(cmd.q_rad, cmd.move_time_ms)
        if isinstance(cmd, JointKeypoint):
            return self.queue_keypoint(cmd)
        if isinstance(cmd, SetTorque):
            return self.torque(cmd.on, cmd.joints)
        if isinstance(cmd, SetJointGains):
            return self.set_gains(cmd.joint, cmd.kp_q8, cmd.kd_q8, cmd.deadband_counts)
        if isinstance(cmd, HoldPosition):
            return self.hold()
        if isinstance(cmd, CutDrives):
            return self.emergency_stop()
        raise CommandRejected("command", f"unknown command {type(cmd).__name__}")

    def _check_motion_allowed(self) -> None:
        if self.estop:
            raise CommandRejected("command", "emergency stop latched: enable torque first")

    # a command's arguments unannotated: each method checks its own, as CommandRejected
    # (compiled, mrowa/native.py, an annotation would refuse a wrong type first)
    def foot_target(self, x_mm, y_mm, z_mm, move_time_ms) -> CommandResult:
        """IK, then three Hermite moves of the same duration. An unreachable target
        raises kinematics.KinematicsError and changes nothing."""
        p = (_finite(x_mm, "x_mm"), _finite(y_mm, "y_mm"), _finite(z_mm, "z_mm"))
        ms = _move_time(move_time_ms)
        self._check_motion_allowed()
        touch = self._touch_z_mm
        now_ms = self.ticks * self.tick_ms
        asked_z = p[2]
        floor: float | None
        if touch is not None and p[2] < touch - TOUCHDOWN_PRELOAD_MM:
            # P5.3.2: standing on the ground, the floor follows the targets down as far
            # as they went down since the last one, no faster than the sink rate over
            # that time (or this move's, the shorter): a foot that landed early (a step,
            # a slope) stays where it landed, and the standing feet follow the body's
            # lift; a target that stays below the floor does not press the foot on
            dt_ms = min(now_ms - self._floor_ms, ms)
            down = 0.0 if self._asked_z_mm is None else max(0.0, self._asked_z_mm - p[2])
            floor = max(p[2], touch - min(down, TOUCHDOWN_SINK_MM_PER_S * 1e-3 * dt_ms))
            p = (p[0], p[1], max(p[2], floor - TOUCHDOWN_PRELOAD_MM))
        else:
            floor = touch
        q = kinematics.ik(self.geom, p)       # raises before anything is touched
        self._touch_z_mm = floor
        self._floor_ms = now_ms
        self._asked_z_mm = asked_z
        self._foot_target_mm = p
        # P5.3.1: a target that follows the last one within its move time continues a
        # stream; the segment then ends at the stream's chord velocity, not at rest
        end_v: tuple[float, ...] = (0.0, 0.0, 0.0)
        last = self._last_foot
        if last is not None and 0.0 < now_ms - last[0] < ms:
            dt = now_ms - last[0]
            end_v = tuple((q[j] - last[1][j]) * COUNTS_PER_RAD / dt for j in range(JOINTS))
        self._last_foot = (now_ms, q)
        return self._move_all(q, ms, end_v)

    def joint_targets(self, q_rad, move_time_ms) -> CommandResult:
        if len(q_rad) != JOINTS:
            raise CommandRejected("q_rad", f"needs {JOINTS} angles, got {len(q_rad)}")
        q = tuple(_finite(v, f"q_rad[{i}]") for i, v in enumerate(q_rad))
        ms = _move_time(move_time_ms)
        self._check_motion_allowed()
        self._last_foot = None          # a stream ends here (P5.3.1)
        self._foot_target_mm = None
        return self._move_all(q, ms)

    def _clamp(self, j: int, counts: float) -> tuple[float, bool]:
        if counts > self.max_counts[j]:
            return float(self.max_counts[j]), True
        if counts < self.min_counts[j]:
            return float(self.min_counts[j]), True
        return counts, False

    def _move_all(self, q_rad, ms: float, end_velocity=(0.0, 0.0, 0.0)) -> CommandResult:
        clamped = []
        targets = []
        for j in range(JOINTS):
            c, cl = self._clamp(j, q_rad[j] * COUNTS_PER_RAD)
            targets.append(c)
            clamped.append(cl)
        for j in range(JOINTS):
            if not self.torque_on[j]:
                self._target_while_off[j] = (targets[j], ms)    # P5.5: followed on enable
            if ms > 0:
                self.motion[j].move_to(targets[j], ms, 0.0 if clamped[j] else end_velocity[j])
            else:
                self.motion[j].reset(targets[j])
        return CommandResult(True, tuple(clamped))  # type: ignore[arg-type]

    def queue_keypoint(self, kp: JointKeypoint) -> CommandResult:
        j = _joint(kp.joint)
        ms = _move_time(kp.duration_ms, "duration_ms")
        if ms <= 0:
            raise CommandRejected("duration_ms", "a keypoint needs a duration > 0 ms")
        self._check_motion_allowed()
        c, cl = self._clamp(j, _finite(kp.q_rad, "q_rad") * COUNTS_PER_RAD)
        per_ms = COUNTS_PER_RAD / 1000.0
        ok = self.motion[j].append(Keypoint(ms, c, _finite(kp.in_velocity_rad_s, "in_velocity_rad_s") * per_ms,
                                            _finite(kp.out_velocity_rad_s, "out_velocity_rad_s") * per_ms))
        flags = [False] * JOINTS
        flags[j] = cl
        return CommandResult(ok, tuple(flags), queued=ok)  # type: ignore[arg-type]

    def torque(self, on, joints=(True, True, True)) -> CommandResult:
        if not isinstance(on, bool):
            raise CommandRejected("on", f"must be true or false, got {on!r}")
        if len(joints) != JOINTS:
            raise CommandRejected("joints", f"needs {JOINTS} flags")
        self._last_foot = None          # a stream ends here (P5.3.1)
        self._foot_target_mm = None
        for j in range(JOINTS):
            if not joints[j]:
                continue
            if on:
                self.overcurrent[j].clear()
                # hold where the joint is, but never a seek outside its range; a target
                # that came while the torque was off is followed from here (P5.5)
                here = self._clamp(j, float(self.position[j]))[0]
                pending = self._target_while_off[j] if not self.torque_on[j] else None
                self.motion[j].reset(here)
                if pending is not None and pending[1] > 0 and abs(pending[0] - here) >= 1.0:
                    self.motion[j].move_to(pending[0], pending[1])
                self._target_while_off[j] = None
                self.torque_on[j] = True
            else:
                self._cut(j)
        if on:
            self.estop = False
        return CommandResult()

    def set_gains(self, joint, kp_q8, kd_q8, deadband_counts) -> CommandResult:
        j = _joint(joint)
        try:
            self.pd[j].set_gains(kp_q8, kd_q8, deadband_counts)
        except ValueError as e:
            raise CommandRejected("gains", str(e)) from None
        return CommandResult()

    def hold(self) -> CommandResult:
        self._last_foot = None          # a stream ends here (P5.3.1)
        self._foot_target_mm = None
        for j in range(JOINTS):
            self.motion[j].reset(self._clamp(j, float(self.position[j]))[0])
        return CommandResult()

    def emergency_stop(self) -> CommandResult:
        self._last_foot = None          # a stream ends here (P5.3.1)
        self._foot_target_mm = None
        for j in range(JOINTS):
            self._cut(j)
        self.estop = True
        return CommandResult()

    # ---- status ---------------------------------------------------------------------
    def status(self) -> LegStatus:
        joints = tuple(JointStatus(
            q_rad=self.position[j] / COUNTS_PER_RAD,
            seek_rad=self.seek[j] / COUNTS_PER_RAD,
            current_a=self.scale.amps(self.atd[j]),
            drive=self.drive[j],
            moving=self.motion[j].moving,
            at_limit=self.at_limit[j],
            overcurrent=self.overcurrent[j].tripped,
            torque_on=self.torque_on[j]) for j in range(JOINTS))
        return LegStatus(self.ticks, joints, self.debounce.state, self.estop)  # type: ignore[arg-type]
