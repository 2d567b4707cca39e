"""The leg's protocol endpoint: the receiver rules of docs/protocol.md P4, P7, P8.

It validates each request in order, keeps the sequence reference, the counters and the
flags, hands accepted commands to the leg firmware (a callback) and builds the response
that the next transfer clocks out on MISO (P1.3: a leg answers the previous frame).
The leg firmware reports its measured state through `state`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from mypy_extensions import mypyc_attr

from mrowa.firmware import kinematics
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import LEGS, Codec, FrameError, OutOfRange, Unreachable

MAX_SEQ_DELTA = 16            # P7.3: up to 15 lost frames are tolerated
DEFAULT_WATCHDOG_MS = 50      # P8.1: at power-on and after RESET (the master sets 200 ms)

# Commands still obeyed while the emergency stop is latched (P8.5).
_ALLOWED_IN_ESTOP = (C.Nop, C.TorqueDisable, C.EmergencyStop, C.Reset, C.ClearFaults)


@dataclass
class LegMeasurements:
    """What the leg firmware measures, for the status it reports (P6.5)."""

    q_cdeg: tuple[int, int, int] = (0, 0, 0)
    moving: bool = False
    foot_contact: bool = False
    overcurrent: bool = False       # latched into the flags when seen
    joint_limit: bool = False       # latched into the flags when seen


@dataclass(frozen=True)
class Verdict:
    """What the endpoint did with one received frame."""

    result: C.Result
    command: C.Command | None = None
    error: str = ""

    @property
    def accepted(self) -> bool:
        return self.result.accepted


def _ignore(cmd) -> None:
    """The endpoint's on_command when it is given none."""


@dataclass
class _Answer:
    seq: int = 0
    command: int = 0
    result: C.Result = C.Result.NO_PREVIOUS


@mypyc_attr(native_class=False)    # patched by tests and the conformance mutants (mrowa/native.py)
class LegEndpoint:
    """One leg's SPI-slave protocol logic.

    `on_command(cmd)` receives every accepted command (and WatchdogTimeout events), in
    order, never a rejected one. `geometry` (optional) lets FOOT_TARGET and
    JOINT_TARGETS be checked against the leg's reach and joint ranges (P4.7)."""

    def __init__(self, leg: int, codec: Codec | None = None,
                 on_command: Callable[[object], None] | None = None,
                 geometry: kinematics.LegGeometry | None = None,
                 watchdog_ms: int = DEFAULT_WATCHDOG_MS):
        if leg not in LEGS:
            raise ValueError(f"leg must be 1..6, got {leg}")
        self.leg = leg
        self.codec = codec or Codec()
        self.on_command = on_command or _ignore
        self.geometry = geometry
        self.default_watchdog_ms = watchdog_ms
        self.state = LegMeasurements()
        self.power_on()

    # ---- lifecycle ----------------------------------------------------------------
    def power_on(self) -> None:
        """P8.6: torque off, counters zero, sequence unsynchronised, nothing to answer."""
        self.crc_errors = 0
        self.rejects = 0
        self.latched = C.Flag(0)
        self.torque = False
        self.expected_seq: int | None = None
        self.watchdog_ms = self.default_watchdog_ms
        self.last_rx_ns: int | None = None      # the watchdog arms at the first good frame
        self.watchdog_fired = False
        self._answer = _Answer()

    def _reset_by_command(self) -> None:
        """P5.9: RESET clears counters, latched flags (the e-stop too), torque off; the
        sequence stays synchronised (the frame carrying RESET was genuine)."""
        self.crc_errors = 0
        self.rejects = 0
        self.latched = C.Flag(0)
        self.torque = False
        self.watchdog_ms = self.default_watchdog_ms

    # ---- MISO side ----------------------------------------------------------------
    def _latch_state(self) -> None:
        """Overcurrent and joint-limit events latch (P6.5, P8.4)."""
        if self.state.overcurrent:
            self.latched |= C.Flag.OVERCURRENT
        if self.state.joint_limit:
            self.latched |= C.Flag.JOINT_LIMIT

    def flags(self) -> C.Flag:
        s = self.state
        f = self.latched
        if s.overcurrent:
            f |= C.Flag.OVERCURRENT
        if s.joint_limit:
            f |= C.Flag.JOINT_LIMIT
        if self.torque:
            f |= C.Flag.TORQUE_ENABLED
        if s.moving:
            f |= C.Flag.MOVING
        if s.foot_contact:
            f |= C.Flag.FOOT_CONTACT
        return f

    def status(self) -> C.Status:
        a = self._answer
        return C.Status(seq=a.seq, leg=self.leg, command=a.command, result=a.result,
                        flags=self.flags(), crc_errors=self.crc_errors, rejects=self.rejects,
                        q_cdeg=self.state.q_cdeg)

    def miso_frame(self) -> bytes:
        """The response loaded into the SPI data register before the next transfer:
        the answer to the previous frame plus the state now (P1.3, P6.2). No side effects."""
        return self.codec.encode_response(self.leg, self.status())

    # ---- MOSI side ----------------------------------------------------------------
    def receive(self, frame: bytes, t_ns: int) -> Verdict:
        """One frame as clocked in while CS was low; returns the verdict (P4.1)."""
        self.poll(t_ns)
        v = self._judge(frame, t_ns)
        self._answer = _Answer(seq=frame[2] if len(frame) > 2 else 0,
                               command=frame[3] if len(frame) > 3 else 0, result=v.result)
        if v.result is C.Result.CRC_ERROR:
            self.crc_errors += 1
        elif not v.accepted:
            self.rejects += 1
        if not v.accepted:
            self.latched |= C.Flag.RX_ERROR
        return v

    def _judge(self, frame: bytes, t_ns: int) -> Verdict:
        codec = self.codec
        try:
            raw = codec.open_request(self.leg, frame)             # P4.2-P4.4
        except FrameError as e:
            return Verdict(e.result, error=str(e))
        seq_result = self._sequence(raw.seq)                       # P7
        if seq_result is not None and not seq_result.accepted:
            return Verdict(seq_result, error=f"sequence {raw.seq}: {seq_result.name}")
        # authentic and in sequence: the watchdog is fed even if the content is refused
        self.last_rx_ns = t_ns
        self.watchdog_fired = False
        try:
            cmd = codec.decode_command(raw)                        # P4.6-P4.7
            self._check_reach(cmd)
        except FrameError as e:
            return Verdict(e.result, error=str(e))
        if self.latched & C.Flag.ESTOP and not isinstance(cmd, _ALLOWED_IN_ESTOP):
            return Verdict(C.Result.ESTOP_LATCHED, None, "emergency stop latched")
        self._apply(cmd)
        self.on_command(cmd)
        return Verdict(seq_result or C.Result.OK, cmd)

    def _sequence(self, seq: int) -> C.Result | None:
        """P7.2-P7.4. Returns None for the in-order case."""
        if self.expected_seq is None:                              # first frame: sync
            self.expected_seq = (seq + 1) & 0xFF
            return None
        delta = (seq - self.expected_seq + 1) & 0xFF              # 1 = in order
        if delta == 0:
            return C.Result.REPEATED_SEQ
        if delta > MAX_SEQ_DELTA:
            self.expected_seq = (seq + 1) & 0xFF                   # resynchronise
            return C.Result.WRONG_SEQ
        self.expected_seq = (seq + 1) & 0xFF
        return None if delta == 1 else C.Result.OK_SOME_LOST

    def _check_reach(self, cmd) -> None:
        if self.geometry is None:
            return
        try:
            if isinstance(cmd, C.FootTarget):
                kinematics.ik(self.geometry, (cmd.x_mm, cmd.y_mm, cmd.z_mm))
            elif isinstance(cmd, C.JointTargets):
                kinematics.check_ranges(self.geometry, [math.radians(v) for v in
                                                        (cmd.q1_deg, cmd.q2_deg, cmd.q3_deg)])
        except kinematics.JointRangeError as e:
            if isinstance(cmd, C.JointTargets):
                raise OutOfRange(f"request: JOINT_TARGETS: {e.limit}") from None
            raise Unreachable(f"request: FOOT_TARGET: {e}") from None
        except kinematics.KinematicsError as e:
            raise Unreachable(f"request: FOOT_TARGET: {e}") from None

    def _apply(self, cmd) -> None:
        if isinstance(cmd, C.TorqueEnable):
            self.torque = True
        elif isinstance(cmd, C.TorqueDisable):
            self.torque = False
        elif isinstance(cmd, C.EmergencyStop):
            self.torque = False
            self.latched |= C.Flag.ESTOP
        elif isinstance(cmd, C.Reset):
            self._reset_by_command()
        elif isinstance(cmd, C.ClearFaults):
            self.latched &= C.Flag.ESTOP
        elif isinstance(cmd, C.SetWatchdog):
            self.watchdog_ms = cmd.timeout_ms

    # ---- time ---------------------------------------------------------------------
    def poll(self, t_ns: int) -> bool:
        """Called by the leg firmware every control tick (and on every frame): latches
        the state's fault events, and P8.2: no accepted frame for watchdog_ms ⇒
        WatchdogTimeout to the firmware (hold position), WATCHDOG flag latched.
        Returns True when the watchdog fires."""
        self._latch_state()
        if (self.watchdog_ms and self.last_rx_ns is not None and not self.watchdog_fired
                and t_ns - self.last_rx_ns >= self.watchdog_ms * 1_000_000):
            self.watchdog_fired = True
            self.latched |= C.Flag.WATCHDOG
            self.on_command(C.WatchdogTimeout(t_ns))
            return True
        return False
