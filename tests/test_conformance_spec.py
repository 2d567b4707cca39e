"""The spec cases (tools/conformance/spec_cases.py, issue 16): the built-in node passes
each in both couplings, and each has teeth: the built-in node with the disagreement it
was written for put back (or a plausible misreading of a clause that was silent) fails
it. In-process nodes (the harness's LocalNode), so every case here takes well under a
second; the process path is tests/test_conformance.py's whole-suite run."""

from __future__ import annotations

import pytest

from mrowa.cluster.leg_node import LegProcess
from mrowa.cluster.options import RunOptions
from mrowa.firmware.leg import footswitch, pd, servo
from mrowa.firmware.leg.config import DEFAULT_GAINS
from mrowa.firmware.leg.spi_slave import SpiSlave
from mrowa.firmware.master import central
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import FrameError
from mrowa.firmware.protocol.slave import LegEndpoint, Verdict
from mrowa.tools.conformance import runner, spec_cases
from mrowa.tools.conformance.nodeproc import LocalNode

LEG_NAMES = [c.name for c in spec_cases.LEG_CASES]


def _local(leg, cfg):
    return LocalNode(leg, RunOptions.read(cfg), runner.QUANTUM_NS)


def _run(name: str, coupling: str = "windowed"):
    r = runner.run_all(names=[name], node_factory=_local, master=False, coupling=coupling)
    (case,) = r.cases
    return case


@pytest.mark.parametrize("coupling", runner.COUPLINGS)
def test_the_builtin_node_passes_every_spec_case(coupling):
    r = runner.run_all(names=LEG_NAMES, node_factory=_local, master=False, coupling=coupling)
    assert [c.name for c in r.cases] == LEG_NAMES
    assert {c.name: c.messages for c in r.cases if not c.passed} == {}
    assert all(c.passed for c in runner.run_master(names=[c.name for c in spec_cases.MASTER_CASES]))


def test_spec_cases_are_registered_and_cite_their_clauses():
    from mrowa.tools.conformance.clauses import SPEC_CLAUSES
    ids = dict(runner.all_case_ids())
    for c in spec_cases.LEG_CASES + spec_cases.MASTER_CASES:
        assert ids[c.name] == c.clause and c.clause in SPEC_CLAUSES
    assert runner.leg_case_list()[-len(spec_cases.LEG_CASES):] == spec_cases.LEG_CASES
    assert spec_cases.LEG_CASES[0].fresh      # leg_cases.py's gains do not carry over


# ---- teeth: each case against the built-in node with one rule broken ------------------

def _old_power_on(mp):
    """Before issue 16: the firmware kept the 0° its board read before the first ADVANCE."""
    mp.setattr(LegProcess, "_power_on", lambda self, *a: None)


def _old_joint_limit(mp):
    """Before issue 16: a seek at a limit counted with torque off too."""
    tick = servo.LegFirmware.on_timer

    def on_timer(self):
        tick(self)
        for j in range(3):
            self.at_limit[j] = self.at_limit[j] or not (
                self.min_counts[j] < self.seek[j] < self.max_counts[j])
    mp.setattr(servo.LegFirmware, "on_timer", on_timer)


def _y_mirrored(mp):
    """The sign of y against q1 read the other way (Eq. (3) as atan2(-y, x))."""
    ik = servo.kinematics.ik
    mp.setattr(servo.kinematics, "ik", lambda g, p: ik(g, (p[0], -p[1], p[2])))


def _moving_while_torque_on(mp):
    sync = SpiSlave._sync_state

    def patched(self):
        sync(self)
        self.endpoint.state.moving |= any(self.node.firmware.torque_on)
    mp.setattr(SpiSlave, "_sync_state", patched)


def _no_debounce(mp):
    init = footswitch.Debounce.__init__
    mp.setattr(footswitch.Debounce, "__init__", lambda self, ticks, state=False: init(self, 1, state))


def _estop_first(mp):
    """The e-stop refusal before the content checks (P4.10 the other way round)."""
    judge = LegEndpoint._judge

    def patched(self, frame, t_ns):
        if self.latched & C.Flag.ESTOP:
            try:
                raw = self.codec.open_request(self.leg, frame)
            except FrameError:
                return judge(self, frame, t_ns)
            if raw.code not in (C.Cmd.NOP, C.Cmd.TORQUE_DISABLE, C.Cmd.EMERGENCY_STOP,
                                   C.Cmd.RESET, C.Cmd.CLEAR_FAULTS):
                seq = self._sequence(raw.seq)
                if seq is None or seq.accepted:
                    self.last_rx_ns = t_ns
                    return Verdict(C.Result.ESTOP_LATCHED)
        return judge(self, frame, t_ns)
    mp.setattr(LegEndpoint, "_judge", patched)


def _seq_rejects_feed_watchdog(mp):
    judge = LegEndpoint._judge

    def patched(self, frame, t_ns):
        v = judge(self, frame, t_ns)
        if v.result in (C.Result.WRONG_SEQ, C.Result.REPEATED_SEQ):
            self.last_rx_ns, self.watchdog_fired = t_ns, False
        return v
    mp.setattr(LegEndpoint, "_judge", patched)


def _gains_per_degree(mp):
    """kp and kd read per degree instead of per encoder count (11.4 counts a degree)."""
    set_gains = pd.PD.set_gains
    mp.setattr(pd.PD, "set_gains", lambda self, kp, kd, db: set_gains(
        self, round(kp / 11.38), round(kd / 11.38), db))


def _reset_restores_gains(mp):
    on_command = SpiSlave._on_command

    def patched(self, cmd):
        on_command(self, cmd)
        if isinstance(cmd, C.Reset):
            for loop, g in zip(self.node.firmware.pd, DEFAULT_GAINS):
                loop.set_gains(*g)
    mp.setattr(SpiSlave, "_on_command", patched)


TEETH = [
    ("power_on_answer", _old_power_on),
    ("joint_limit_reference", _old_joint_limit),
    ("foot_target_signs", _y_mirrored),
    ("moving_until_the_move_ends", _moving_while_torque_on),
    ("foot_switch_debounce", _no_debounce),
    ("estop_after_content_checks", _estop_first),
    ("wrong_seq_starves_the_watchdog", _seq_rejects_feed_watchdog),
    ("repeated_seq_starves_the_watchdog", _seq_rejects_feed_watchdog),
    ("gain_units_kp", _gains_per_degree),
    ("gain_units_kd", _gains_per_degree),
    ("reset_keeps_gains", _reset_restores_gains),
]


def test_every_spec_leg_case_has_teeth_listed():
    assert sorted(n for n, _ in TEETH) == sorted(LEG_NAMES)


@pytest.mark.parametrize("name, breakage", TEETH, ids=[n for n, _ in TEETH])
def test_each_spec_case_fails_the_node_with_its_rule_broken(name, breakage, monkeypatch):
    assert _run(name).passed
    breakage(monkeypatch)
    case = _run(name)
    assert not case.passed, f"{name} passed with {breakage.__name__}"
    assert case.messages and all(": " in m for m in case.messages)


def test_the_master_watchdog_case_fails_a_master_that_leaves_the_default(monkeypatch):
    startup = central.CentralUnit._startup

    def patched(self, leg):
        cmd = startup(self, leg)
        return C.SetWatchdog(50) if isinstance(cmd, C.SetWatchdog) else cmd
    monkeypatch.setattr(central.CentralUnit, "_startup", patched)
    (case,) = runner.run_master(names=["master_sets_watchdog"])
    assert not case.passed
