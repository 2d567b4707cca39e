"""The leg's electronics assembled (seed §5.1): per joint an L293D bridge, the motor's
electrics, the AS5045 encoder and the current-sense amplifier into the ATD; the foot
switch. LegBoard implements the firmware's peripherals (firmware/leg/peripherals.py).

LegNode is the leg node as the cluster runs it: firmware + board, stepped in lockstep
quanta with the mechanics frozen across each quantum (DESIGN §3):

    drive = node.advance(t_end_ns, leg_state)

runs the timer interrupt at its rate and the circuits exactly (piecewise exponentials)
until t_end_ns, and returns the joint torques to apply over the next quantum: the
quantum's mean k·i, which is what the motors delivered in it.
"""

from __future__ import annotations

import operator

from dataclasses import dataclass, field

import numpy as np

from mrowa.firmware.kinematics import LegGeometry
from mrowa.firmware.leg.config import LegFirmwareConfig
from mrowa.firmware.leg.peripherals import PWMPER
from mrowa.firmware.leg.servo import LegFirmware

from .hbridge import BridgeCircuit, HBridgeParams
from .mechanics import LegDrive, LegMechanicalState
from .motor import MotorParams
from .sensors import CurrentSense, CurrentSenseParams, EncoderParams, FootSwitch, seeded_rng

JOINTS = 3


@dataclass(frozen=True)
class BoardConfig:
    motor: MotorParams = field(default_factory=MotorParams)
    bridge: HBridgeParams = field(default_factory=HBridgeParams)
    current_sense: CurrentSenseParams = field(default_factory=CurrentSenseParams)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    foot_bounce_ns: int = 2_000_000        # microswitch chatter on make and break


class LegBoard:
    """Three joints' electronics. The firmware calls the peripheral methods; the node
    calls set_mechanics() once per quantum and integrate() between interrupts."""

    def __init__(self, config: BoardConfig | None = None, seed: int | str = 0, name: str = "leg"):
        self.config = cfg = config or BoardConfig()
        self.name = name
        self.now_ns = 0
        self.circuit = BridgeCircuit(cfg.bridge, cfg.motor)
        self.k = cfg.motor.k_nm_per_a
        self.vs_per_duty = cfg.bridge.supply_v / PWMPER
        self.dead_ns = cfg.bridge.dead_time_ns
        self.sense = [CurrentSense(cfg.current_sense, seeded_rng(seed, f"{name}/atd{j}"))
                      for j in range(JOINTS)]
        self.foot = FootSwitch(cfg.foot_bounce_ns, seeded_rng(seed, f"{name}/footswitch"))
        self.encoder = cfg.encoder
        # per joint: bridge inputs and circuit state
        self.duty = [0] * JOINTS
        self.forward = [True] * JOINTS
        self.enabled = [False] * JOINTS
        self.dead_until_ns = [0] * JOINTS
        self.current_a = [0.0] * JOINTS
        self.charge = [0.0] * JOINTS          # ∫i dt since reset_charge()
        self.back_emf_v = [0.0] * JOINTS
        self.counts = [self.encoder.counts(0.0)] * JOINTS

    # ---- the node's side ------------------------------------------------------------
    def set_mechanics(self, q_rad, qd_rad_s, foot_contact) -> None:
        counts = self.encoder.counts
        k = self.k
        c, emf = self.counts, self.back_emf_v
        c[0], c[1], c[2] = counts(float(q_rad[0])), counts(float(q_rad[1])), counts(float(q_rad[2]))
        emf[0], emf[1], emf[2] = k * float(qd_rad_s[0]), k * float(qd_rad_s[1]), k * float(qd_rad_s[2])
        self.foot.set(bool(foot_contact), self.now_ns)

    def integrate(self, dt_ns: int) -> None:
        """Run the three circuits for dt_ns from now_ns with the inputs as they are."""
        if dt_ns <= 0:
            return
        circuit = self.circuit
        now = self.now_ns
        current, charge, emf = self.current_a, self.charge, self.back_emf_v
        for j in range(JOINTS):
            i = current[j]
            e = emf[j]
            q = 0.0
            t = dt_ns
            enabled = self.enabled[j]
            dead = self.dead_until_ns[j] - now
            if dead > 0 or not enabled:
                off = t if not enabled else min(dead, t)
                i, dq = circuit.solve(i, 0.0, False, e, off * 1e-9)
                q += dq
                t -= off
            if t > 0:
                u = self.duty[j] * self.vs_per_duty
                if not self.forward[j]:
                    u = -u
                i, dq = circuit.solve(i, u, True, e, t * 1e-9)
                q += dq
            current[j] = i
            charge[j] += q
        self.now_ns = now + dt_ns

    # ---- the firmware's peripherals -------------------------------------------------
    def pwm_write(self, channel: int, duty: int, forward: bool) -> None:
        if not 0 <= duty <= PWMPER:
            raise ValueError(f"PWM channel {channel}: duty {duty} outside 0..{PWMPER}")
        if forward != self.forward[channel]:
            self.forward[channel] = forward
            self.dead_until_ns[channel] = self.now_ns + self.dead_ns
        self.duty[channel] = duty
        self.enabled[channel] = True

    def pwm_disable(self, channel: int) -> None:
        self.enabled[channel] = False
        self.duty[channel] = 0

    def atd_read(self, channel: int) -> int:
        return self.sense[channel].read(self.current_a[channel])

    def encoder_read(self, channel: int) -> int:
        return self.counts[channel]

    def gpio_foot(self) -> bool:
        return self.foot.read(self.now_ns)


def _time_ns(t_end_ns, after: int) -> int:
    """An integer time (numpy integers welcome) later than `after`."""
    try:
        t = operator.index(t_end_ns)
    except TypeError:
        raise ValueError(f"t_end_ns must be an integer (ns), got {t_end_ns!r}") from None
    if t <= after:
        raise ValueError(f"t_end_ns must be after {after}, got {t}")
    return t


class LegNode:
    """One leg controller: firmware on its board, advanced in quanta."""

    def __init__(self, geom: LegGeometry, firmware_config: LegFirmwareConfig | None = None,
                 board_config: BoardConfig | None = None, seed: int | str = 0,
                 name: str | None = None, initial: LegMechanicalState | None = None):
        self.geom = geom
        self.board = LegBoard(board_config, seed, name or f"leg{geom.leg}")
        if initial is not None:
            self.board.set_mechanics(initial.q_rad, initial.qd_rad_s, initial.foot_contact)
        self.firmware = LegFirmware(self.board, geom, firmware_config)
        self.tick_ns = self.firmware.timer_period_ns
        self.t_ns = 0
        self.next_tick_ns = 0
        self._k = self.board.k

    # t_end_ns and foot_contact unannotated: numpy's integers and booleans are welcome
    # (compiled, mrowa/native.py, an annotation would refuse them)
    def advance(self, t_end_ns, state: LegMechanicalState) -> LegDrive:
        """Run firmware and electronics from the present to t_end_ns against the joint
        state `state` (frozen over the quantum); the torques for the next quantum."""
        return LegDrive(np.array(self.advance_nm(t_end_ns, state.q_rad, state.qd_rad_s,
                                                 state.foot_contact)))

    def advance_nm(self, t_end_ns, q_rad, qd_rad_s, foot_contact) -> tuple[float, float, float]:
        """advance() without the objects: the three joint torques (N·m) as floats."""
        t0 = self.t_ns
        t_end_ns = _time_ns(t_end_ns, t0)
        board = self.board
        board.set_mechanics(q_rad, qd_rad_s, foot_contact)
        charge = board.charge
        charge[0] = charge[1] = charge[2] = 0.0
        isr = self.firmware.on_timer
        tick = self.next_tick_ns
        t = t0
        period = self.tick_ns
        while tick < t_end_ns:
            if tick > t:                 # a quantum that starts on a tick: nothing before it
                board.integrate(tick - t)
            t = tick
            isr()
            tick += period
        board.integrate(t_end_ns - t)
        self.next_tick_ns = tick
        self.t_ns = t_end_ns
        scale = self._k / ((t_end_ns - t0) * 1e-9)
        return charge[0] * scale, charge[1] * scale, charge[2] * scale

    # the command interface and status, passed through for the protocol endpoint
    def command(self, cmd):
        return self.firmware.command(cmd)

    def status(self):
        return self.firmware.status()
