"""One run's parts, built the same way in every process from the run options: the
scenario, the codec and its CRC, the fault chain, the world; and, in the world process,
the traces, the ground-truth log, the summary and the plots."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mrowa.bus import faults as faults_mod
from mrowa.cluster.options import RunOptions
from mrowa.firmware import kinematics
from mrowa.firmware.master.imu import IMU_CS
from mrowa.firmware.protocol import adis16405
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec, FrameError
from mrowa.scenario import Scenario

# the master's QSPI runs the IMU's queue in the part's mode and at its burst rate
# (docs/protocol.md P1.1): chip-select -> (SPI mode, highest bit rate)
CS_MODES = {IMU_CS: (adis16405.SPI_MODE, adis16405.MAX_BURST_SCLK_HZ)}


@dataclass
class RunSetup:
    opts: RunOptions
    scenario: Scenario
    seed: int
    duration_ns: int
    crc_name: str
    codec: Codec
    frame_len: int
    bit_rate: int
    faults: faults_mod.FaultChain
    coupling: str = "windowed"     # docs/node-link.md: "windowed" or "tight"
    intended_mm: dict[int, list] = field(default_factory=dict)   # leg -> [(due ns, target)]
    faults_cleared: list = field(default_factory=lambda: [0] * 6)  # CLEAR_FAULTS sent, per leg
    output_error: str | None = None      # the --out file that could not be written

    @property
    def window_ns(self) -> int:
        """The exchange window: the quantum in tight coupling."""
        c = self.scenario.cluster
        return c.quantum_ns if self.coupling == "tight" else c.window_ns

    # -- world process only ---------------------------------------------------------
    def world(self):
        from mrowa.plant.world import World
        sc = self.scenario
        w = World(sc.geometry, sc.model, sc.terrain, quantum_ns=sc.cluster.quantum_ns)
        w.reset(sc.initial_pose)
        return w

    def imu(self, world, wire):
        """The ADIS16405 on CS6, sampling the world's truth at its site (None when the
        scenario fits no IMU)."""
        if not self.scenario.master.imu:
            return None
        from mrowa.plant.imu.adis16405 import Adis16405
        part = Adis16405(world.imu_truth, self.seed, bit_rate_hz=wire.rate_of(IMU_CS))
        wire.attach(IMU_CS, part)
        return part

    def tracers(self) -> list:
        if not self.opts.out_dir:
            return []
        from mrowa.bus.trace import (FRAMES_NAME, PCAP_NAME, VCD_NAME, FrameLog, PcapWriter,
                                     VcdWriter)
        out = Path(self.opts.out_dir)
        tr = [FrameLog(out / FRAMES_NAME)]
        if self.opts.vcd:
            tr.append(VcdWriter(out / VCD_NAME))
        if self.opts.pcap:
            tr.append(PcapWriter(out / PCAP_NAME, self.crc_name))
        return tr

    def note_sent(self, cs: int, mosi: bytes, t_ns: int) -> None:
        """The master's intention: the foot target it sent to a leg (decoded from the
        bytes it put on the wire, before any fault), due move_ms after the transfer."""
        if cs == IMU_CS:
            return
        try:
            req = self.codec.decode_request(cs + 1, mosi)
        except FrameError:
            return
        cmd = req.command
        if isinstance(cmd, C.FootTarget):
            due = t_ns + cmd.move_ms * 1_000_000
            self.intended_mm.setdefault(cs + 1, []).append(
                (due, np.array([cmd.x_mm, cmd.y_mm, cmd.z_mm])))
        elif isinstance(cmd, C.ClearFaults):   # the master re-arming a tripped joint
            self.faults_cleared[cs] += 1

    def foot_errors_mm(self, q: np.ndarray, t_ns: int) -> list[float]:
        """Per leg: distance between the measured foot (FK of the true joint angles, in
        O_i) and where the master meant it to be now (the last target due by now)."""
        out = []
        for leg, due in self.intended_mm.items():
            while len(due) > 1 and due[1][0] <= t_ns:
                due.pop(0)
            if due and due[0][0] <= t_ns:
                g = self.scenario.geometry.leg(leg)
                out.append(float(np.linalg.norm(kinematics.fk(g, q[leg - 1]) - due[0][1])))
        return out

    def summary(self, world, wire, ledger, stats, t_ns: int, problems: list[str],
                commanded, legs, loop_wall_s: float, imu=None, events=None,
                traces: dict[str, str] | None = None, write: bool = True) -> dict:
        """The run's summary; with --out (and `write`: no output has failed yet) the
        ground truth and the plots written, `traces` (the traces closed whole) listed
        with them. A file that cannot be written is a problem, and the rest are not
        written."""
        sc = self.scenario
        last = stats.samples[-1][1] if stats.samples else world.ground_truth()
        start = stats.t0_body if stats.t0_body is not None else last.body_position_mm[:2]
        # the walk in the body's starting frame: forward is its +Y
        d = np.asarray(last.body_position_mm[:2]) - start
        yaw0 = float(stats.samples[0][1].body_rpy_rad[2]) if stats.samples else 0.0
        c, s = math.cos(-yaw0), math.sin(-yaw0)
        d_body = (c * d[0] - s * d[1], s * d[0] + c * d[1])
        cx, cy, cth = commanded
        totals = ledger.totals()
        ledger_json = {"legs": [], "totals": {}}
        names = {"clean-accepted": "clean_accepted", "clean-rejected": "clean_rejected",
                 "corrupted-rejected": "corrupted_rejected", "corrupted-accepted": "corrupted_accepted"}
        for leg in range(1, 7):
            row = {"leg": leg}
            for direction in ("mosi", "miso"):
                got = totals.get(f"leg {leg}", {}).get(direction, {})
                row[direction] = {names[k]: int(got.get(k, 0)) for k in names}
                row[direction]["frames"] = int(got.get("frames", 0))
            ledger_json["legs"].append(row)
        if imu is not None:                    # CS6 is booked as "leg 7" by the wire
            row = {}
            for direction in ("mosi", "miso"):
                got = totals.get(f"leg {IMU_CS + 1}", {}).get(direction, {})
                row[direction] = {names[k]: int(got.get(k, 0)) for k in names}
                row[direction]["frames"] = int(got.get("frames", 0))
            ledger_json["imu"] = row
        ledger_json["totals"] = {names[k]: int(totals["all"].get(k, 0)) for k in names}
        ledger_json["totals"]["frames"] = int(totals["all"]["frames"])
        ledger_json["reasons"] = {f"{'imu' if leg == IMU_CS + 1 else f'leg {leg}'} {d_}: {why}": n
                                  for (leg, d_, why), n in sorted(ledger.reasons.items())}
        escaped_mosi = sum(r["mosi"]["corrupted_accepted"] for r in ledger_json["legs"])
        h = hashlib.sha256()
        h.update(wire.digest().encode())
        h.update(world.state_digest_bytes())
        h.update(json.dumps(ledger_json, sort_keys=True).encode())
        files = dict(traces or {})
        problems = list(problems)
        if self.opts.out_dir and write:
            from mrowa.errors import OutputError
            try:
                self.write_outputs(world, stats, files)
            except OutputError as e:
                self.output_error = f"{e}: the run's remaining files were not written"
                problems.append(self.output_error)
        n_err = stats.n_foot_error
        out = {
            "scenario": sc.name,
            "seed": self.seed,
            "crc": self.crc_name,
            "ber": self.opts.ber or 0.0,
            "quantum_ns": sc.cluster.quantum_ns,
            "sim_s": t_ns / 1e9,
            "world_wall_s": loop_wall_s,
            "distance_m": math.hypot(*d_body) / 1000.0,
            "displacement_mm": [float(d_body[0]), float(d_body[1])],
            "commanded_distance_m": math.hypot(cx, cy) / 1000.0,
            "commanded_displacement_mm": [cx, cy],
            "heading_deg": math.degrees(stats.yaw_unwrapped),
            "commanded_heading_deg": math.degrees(cth),
            "falls": stats.falls,
            "min_stability_margin_mm": stats.min_margin_mm if math.isfinite(stats.min_margin_mm) else None,
            "stability_ticks": stats.margin_ticks,
            "stability_ticks_below_zero": stats.margin_ticks_below_zero,
            "stability_dips": stats.margin_dips,
            "body_rise_mm": (float(last.body_position_mm[2] - stats.samples[0][1].body_position_mm[2])
                             if stats.samples else 0.0),
            "ledger": ledger_json,
            "corrupted_commands_applied": escaped_mosi,
            "max_foot_error_mm": stats.max_foot_error_mm if n_err else None,
            "rms_foot_error_mm": math.sqrt(stats.sum_sq_foot_error / n_err) if n_err else None,
            "dead_legs": [i for i, leg in legs.items() if not leg.alive],
            # per leg 1..6: how often the master cleared its faults, re-arming a joint
            # whose overcurrent protection had tripped (docs/cluster.md)
            "faults_cleared": list(self.faults_cleared),
            "problems": problems,
            "files": files,
            "digest": h.hexdigest(),
        }
        out.update(attitude_summary(stats, imu))
        # the run against its scenario's [expect]: a fall, a halt, a bound broken
        from mrowa.cluster import outcome
        ev = events if events is not None else outcome.Events()
        from mrowa.scenario import Expect
        judged, out["expect"] = outcome.judge(sc.expect or Expect(), out, ev)
        out["problems"] = list(problems) + judged
        out["halts"] = int(ev.halt_ns is not None)
        out["halted_at_s"] = ev.halt_ns / 1e9 if ev.halt_ns is not None else None
        return out

    def write_outputs(self, world, stats, files: dict[str, str]) -> dict[str, str]:
        """ground_truth.npz and the three plots, each whole under its name or not at all
        (mrowa/outfiles.py), added to `files` as they are written; OutputError on the
        first that cannot be."""
        from mrowa.outfiles import replacing
        from mrowa.plant.world import GroundTruthLog
        from mrowa.tools import plots
        out = Path(self.opts.out_dir)
        log = GroundTruthLog()
        for _, gt, _, _ in stats.samples:
            log.append(gt)
        t = np.array([s[0] for s in stats.samples], dtype=np.int64)
        q_ref = np.array([s[2] for s in stats.samples])
        q = np.array([s[3] for s in stats.samples])
        arrays = log.as_arrays()
        # each plot says which run it is
        note = (f"scenario {self.scenario.name}, seed {self.seed}, CRC {self.crc_name}, "
                f"BER {self.opts.ber or 0:g}, {self.duration_ns / 1e9:g} s")
        writers = (
            ("ground_truth", "ground_truth.npz",
             lambda p: log.save_npz(p, self.scenario.terrain)),
            ("path_png", "path.png",
             lambda p: plots.plot_body_path(arrays, self.scenario.terrain, p, note)),
            ("joints_png", "joints_leg1.png",
             lambda p: plots.plot_joint_tracking(t, q_ref[:, 0], q[:, 0], 1, p, note)),
            ("gait_png", "gait_timing.png",
             lambda p: plots.plot_contact_timing(t, arrays["foot_contact"], p, note)))
        for key, name, write in writers:
            with replacing(out / name) as tmp:
                write(tmp)
            files[key] = str(out / name)
        return files


def attitude_summary(stats, imu) -> dict:
    """The master's attitude estimate against the world's truth, and the body's tilt
    (docs/cluster.md, the summary)."""
    err = np.array([e[1:] for e in stats.attitude_err]) if stats.attitude_err else np.zeros((0, 3))
    out = {"body_tilt_max_deg": stats.tilt_max_deg,
           "body_tilt_ramp_max_deg": stats.tilt_ramp_max_deg,
           "attitude_rms_deg": None, "attitude_max_error_deg": None, "heading_rms_deg": None,
           "attitude_ticks": int(len(err))}
    if len(err):
        rp = np.degrees(err[:, :2])
        out["attitude_rms_deg"] = float(np.sqrt(np.mean(rp * rp)))
        out["attitude_max_error_deg"] = float(np.abs(rp).max())
        out["heading_rms_deg"] = float(np.sqrt(np.mean(np.degrees(err[:, 2]) ** 2)))
    if imu is not None:
        out["imu"] = dict(imu.stats)
    return out


def build(opts: RunOptions) -> RunSetup:
    sc = opts.scenario()
    seed = opts.seed if opts.seed is not None else sc.seed
    duration_s = opts.duration_s if opts.duration_s is not None else sc.duration_s
    crc_name = opts.crc or sc.bus.crc
    codec = Codec(crc_name)
    frame_len = len(codec.encode_request(1, 0, C.Nop()))
    specs = list(sc.bus.faults)
    if opts.ber:
        specs.append(faults_mod.FaultSpec("ber", ("mosi", "miso"), tuple(range(faults_mod.CS_COUNT)),
                                          {"ber": opts.ber}, name="cli-ber"))
    chain = faults_mod.FaultChain(specs, seed)
    return RunSetup(opts, sc, seed, int(round(duration_s * 1e9)), crc_name, codec, frame_len,
                    sc.bus.bit_rate_hz, chain, opts.coupling or sc.cluster.coupling)
