"""Leg node: CPU time per simulated second, firmware / electronics / stand separately (1 kHz loop, 1 ms quantum)."""

from __future__ import annotations

import statistics
import time

from mrowa import geometry
from mrowa.firmware import kinematics
from mrowa.firmware.leg.commands import MoveFoot, SetTorque
from mrowa.firmware.leg.servo import LegFirmware
from mrowa.plant.board import LegBoard, LegNode
from mrowa.plant.stand import TestStand

SIM_MS = 2000
REPEATS = 5
QUANTUM_NS = 1_000_000
# a stepping pattern: foot forward-up, forward-down, back-down, back-up, every 250 ms
FEET = [(100.0, 30.0, -80.0), (100.0, 30.0, -100.0), (100.0, -30.0, -100.0), (100.0, -30.0, -80.0)]


def _commands_at(ms: int):
    if ms % 250 == 0:
        x, y, z = FEET[(ms // 250) % len(FEET)]
        return MoveFoot(x, y, z, 240)
    return None


def _record():
    """One closed-loop run: the states the stand produced and the drives it got."""
    leg = geometry.default().leg(1)
    q0 = kinematics.ik(leg, leg.neutral_foot_mm)
    stand = TestStand(leg, q0_rad=q0)
    state = stand.state()
    node = LegNode(leg, initial=state)
    node.command(SetTorque(True))
    states, drives, pwm = [], [], []
    fw = node.firmware
    for n in range(SIM_MS):
        cmd = _commands_at(n)
        if cmd:
            node.command(cmd)
        states.append(state)
        drive = node.advance((n + 1) * QUANTUM_NS, state)
        drives.append(drive)
        pwm.append((tuple(fw.drive), tuple(fw.torque_on)))
        state = stand.advance((n + 1) * QUANTUM_NS, drive)
    if not all(fw.torque_on):
        raise RuntimeError("bench_leg: the recorded run tripped a joint; not a fair load")
    return leg, q0, states, drives, pwm


def _median_cpu(fn) -> float:
    times = []
    for _ in range(REPEATS):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times)


class _Replay:
    """Peripherals that hand the firmware recorded readings (no electronics)."""

    def __init__(self, counts, atd):
        self.counts = counts
        self.atd = atd
        self.i = 0

    def pwm_write(self, channel, duty, forward):
        pass

    def pwm_disable(self, channel):
        pass

    def atd_read(self, channel):
        return self.atd[self.i][channel]

    def encoder_read(self, channel):
        return self.counts[self.i][channel]

    def gpio_foot(self):
        return False


def run():
    leg, q0, states, drives, pwm = _record()
    sim_s = SIM_MS / 1000.0

    def node_run():
        node = LegNode(leg, initial=states[0])
        node.command(SetTorque(True))
        for n in range(SIM_MS):
            cmd = _commands_at(n)
            if cmd:
                node.command(cmd)
            node.advance((n + 1) * QUANTUM_NS, states[n])

    # the sensor readings the firmware saw, for the firmware-alone replay
    probe = LegNode(leg, initial=states[0])
    enc = [[probe.board.encoder.counts(float(s.q_rad[j])) for j in range(3)] for s in states]
    atd = [[512 + int(410 * float(d.torque_nm[j]) / 0.813) for j in range(3)] for d in drives]

    def firmware_run():
        periph = _Replay(enc, atd)
        fw = LegFirmware(periph, leg)
        fw.torque(True)
        for n in range(SIM_MS):
            cmd = _commands_at(n)
            if cmd:
                fw.command(cmd)
            periph.i = n
            fw.on_timer()

    def electronics_run():
        board = LegBoard()
        for n in range(SIM_MS):
            s = states[n]
            board.set_mechanics(s.q_rad, s.qd_rad_s, s.foot_contact)
            for j in range(3):
                board.encoder_read(j)
                board.atd_read(j)
            d, on = pwm[n]
            for j in range(3):
                if on[j]:
                    board.pwm_write(j, abs(d[j]), d[j] >= 0)
                else:
                    board.pwm_disable(j)
            board.gpio_foot()
            board.integrate(QUANTUM_NS)

    def stand_run():
        stand = TestStand(leg, q0_rad=q0)
        for n in range(SIM_MS):
            stand.advance((n + 1) * QUANTUM_NS, drives[n])

    node_cpu = _median_cpu(node_run) / sim_s * 1000.0
    fw_cpu = _median_cpu(firmware_run) / sim_s * 1000.0
    el_cpu = _median_cpu(electronics_run) / sim_s * 1000.0
    st_cpu = _median_cpu(stand_run) / sim_s * 1000.0
    note = f"median of {REPEATS}, {SIM_MS} ms stepping run"
    return [
        ("firmware alone (servo ISR, 3 joints)", fw_cpu, "ms CPU / sim s", note),
        ("electronics alone (bridges, motors, sensors)", el_cpu, "ms CPU / sim s", note),
        ("leg node: firmware + electronics", node_cpu, "ms CPU / sim s",
         "target <= 40" + (" : met" if node_cpu <= 40.0 else " : MISSED")),
        ("test stand (pymunk, 0.25 ms substeps)", st_cpu, "ms CPU / sim s", note),
        ("node + stand, real-time factor", 1000.0 / (node_cpu + st_cpu), "x", ""),
    ]
