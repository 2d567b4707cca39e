"""What the dashboard shows and where its buttons go: a HostClient fed with the master's
bytes by some transport, a growing height map, and a queue of commands to send.

`LiveHost` is a UART endpoint (bus/uart.py) for the in-process hosted run: the wire calls
receive/transmit from the simulation thread, the HTTP handlers call snapshot/command from
theirs; one lock guards it all. `truth` takes the simulator's truth (host/truth.py) when
the run can give it, from the simulation thread or the launcher's; the snapshot puts the
sample taken when the latest telemetry was beside the robot's estimate.

Every command sent is a `press`, followed until the robot's telemetry says the master
took it (docs/host-link.md H9): the master names the seq of the last command it took,
heartbeats (PINGs) apart, and which of the 15 seqs before it it took (H4), so each press
up to the last seq is told taken or lost as its own bytes fared on the link; one still
waiting past the ack timeout was lost too.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any

from mrowa.firmware.protocol import host_messages as M
from mrowa.host import planner
from mrowa.host.link import HostClient
from mrowa.host.mapper import HeightMap
from mrowa.host.navigator import NavSettings, Navigator
from mrowa.host.truth import Truth

DEG = 180.0 / math.pi
TRAIL_POINTS = 1000          # the trail is thinned (every other point kept) past this
TRUTH_KEPT = 64              # 6.4 s of truth samples at 10 Hz, to pair with the telemetry
PRESSES_KEPT = 20
# a command is taken at the next gait tick and told in the next telemetry (10 Hz), so
# ~0.1 s; one not told within this is lost (the link dropped it). Well under the 256
# frames after which a seq comes round again (a PING every 0.5 s)
ACK_TIMEOUT_NS = 2_000_000_000
NO_TRUTH = ("the simulator's truth does not reach this dashboard: it steers a robot run "
            "elsewhere through the robot's link (mrowa host --connect), which carries only "
            "what the robot knows")

BUTTONS = {
    "forward": M.HostCommand(M.DRIVE, step_mm=30.0, direction_deg=0.0),
    "back": M.HostCommand(M.DRIVE, step_mm=30.0, direction_deg=180.0),
    "left": M.HostCommand(M.DRIVE, turn_deg=10.0),
    "right": M.HostCommand(M.DRIVE, turn_deg=-10.0),
    "stop": M.HostCommand(M.STOP),
    "estop": M.HostCommand(M.ESTOP),
}


def activity(tel: M.Telemetry | None, last_taken: M.HostCommand | None) -> str:
    """What the robot is doing, from its telemetry and the last command it took:
    waiting (no telemetry yet), e-stop, halted (a leg's fault stopped the master),
    walking, turning, posing, stopping (a STOP taken, the step cycle under way ending),
    stopped (standing since a STOP) or standing."""
    if tel is None:
        return "waiting"
    if tel.flags & M.F_ESTOP:
        return "e-stop"
    if tel.state == M.MasterState.HALTED:
        return "halted"
    stop = last_taken is not None and last_taken.kind == M.STOP
    if tel.state == M.MasterState.WALKING:
        if stop:
            return "stopping"
        return ("turning" if tel.flags & M.F_TURNING else
                "posing" if tel.flags & M.F_POSING else "walking")
    if tel.flags & M.F_DRIVE:       # between two chunks of a drive: the drive's motion
        d = last_taken
        return "turning" if d is not None and d.kind == M.DRIVE and not d.step_mm else "walking"
    return "stopped" if stop else "standing"


def wrap_deg(a: float) -> float:
    """An angle in degrees into [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


class LiveHost:
    """`truth_from`: where the simulator's truth comes from (shown on the page), or None
    when this dashboard cannot have it."""

    def __init__(self, hmap: HeightMap, heartbeat_ns: int = 500_000_000,
                 truth_from: str | None = None, limits: planner.RobotLimits | None = None,
                 nav_settings: NavSettings = NavSettings()):
        self.client = HostClient()
        self.map = hmap
        self.lock = threading.Lock()
        self.heartbeat_ns = heartbeat_ns
        self.driving = False
        self.next_ping_ns = 0
        self.t_ns = 0
        self.sent: list[str] = []
        self.presses: list[dict[str, Any]] = []    # the commands sent, as the page shows them
        self._waiting: list[tuple[dict[str, Any], M.HostCommand]] = []   # sent, not yet told
        self.last_taken: M.HostCommand | None = None
        self.commands_sent = 0                     # commands sent, PINGs not counted
        self.heartbeats = 0                        # PINGs sent
        self._estop_told = False                   # the last telemetry had the E-stop latched
        self.trail: list[tuple[float, float]] = []
        self.trail_step_mm = 2.0
        self.truth_from = truth_from
        self.truths: deque[Truth] = deque(maxlen=TRUTH_KEPT)
        self.ended = False
        # going to a goal clicked on the map (host/navigator.py): the robot's limits
        self.limits = limits or planner.RobotLimits()
        self.nav_settings = nav_settings
        self.nav: Navigator | None = None

    # UART endpoint (simulation thread) ---------------------------------------------
    def receive(self, t_ns: int, data: bytes) -> None:
        with self.lock:
            self.t_ns = t_ns
            for msg in self.client.feed(data):
                if isinstance(msg, M.TouchdownEvent):
                    self.map.add_event(msg)
                elif isinstance(msg, M.Telemetry):
                    self._extend_trail(*self.map.to_world(msg.pose_mm[0], msg.pose_mm[1]))
                    self._acknowledge(msg)
                if self.nav is not None:
                    self.nav.on_message(msg)

    def _acknowledge(self, tel: M.Telemetry) -> None:
        """Mark the presses this telemetry tells taken (or lost); see the module's doc."""
        latched = self._estop_told
        self._estop_told = bool(tel.flags & M.F_ESTOP)
        waiting = self._waiting

        def back(press) -> int:                  # seqs back from the last one taken
            return (tel.last_seq - press["seq"]) & 0xFF

        told = [k for k, (press, _cmd) in enumerate(waiting) if back(press) < M.TAKEN_WINDOW] \
            if tel.taken_mask & 1 else []        # bit 0 clear: nothing taken yet
        if told:
            # the presses up to the newest the telemetry tells of; a later one is on its way
            for press, cmd in waiting[:told[-1] + 1]:
                k = back(press)
                if k >= M.TAKEN_WINDOW or not tel.taken_mask >> k & 1:
                    press["status"] = "lost"
                    continue
                # the master takes a command it refuses under its E-stop latch too
                press["status"] = "refused" if latched else "taken"
                press["taken_t_ms"] = tel.t_ms
                latched = latched or cmd.kind == M.ESTOP
                if press["status"] == "taken":
                    self.last_taken = cmd
            del waiting[:told[-1] + 1]
        while waiting and self.t_ns - waiting[0][0]["sent_t_ns"] > ACK_TIMEOUT_NS:
            waiting.pop(0)[0]["status"] = "lost"

    def _extend_trail(self, x: float, y: float) -> None:
        """The whole path, bounded: a point every trail_step_mm; past TRAIL_POINTS every
        other point goes and the spacing doubles."""
        tr = self.trail
        if tr and abs(tr[-1][0] - x) + abs(tr[-1][1] - y) <= self.trail_step_mm:
            return
        tr.append((round(x, 1), round(y, 1)))
        if len(tr) > TRAIL_POINTS:
            self.trail = tr[::-2][::-1]          # keeps the newest point
            self.trail_step_mm *= 2

    def transmit(self, t_ns: int) -> bytes:
        with self.lock:
            if self.driving and t_ns >= self.next_ping_ns:
                self.client.send(M.HostCommand(M.PING))
                self.heartbeats += 1
                self.next_ping_ns = t_ns + self.heartbeat_ns
            if self.nav is not None:
                self.nav.transmit(t_ns, self.client)
            return self.client.take()

    # the simulator's truth (simulation or launcher thread) -------------------------
    def truth(self, t: Truth) -> None:
        with self.lock:
            self.truths.append(t)

    def end(self) -> None:
        """The run has ended (the page says so; the map and the last telemetry stay)."""
        with self.lock:
            self.ended = True

    # HTTP side ---------------------------------------------------------------------
    def command(self, name: str) -> None:
        """A button pressed: its command sent, and followed until the robot tells of it."""
        with self.lock:
            if self.nav is not None:
                self.nav.cancel()               # a button takes control back
            self.send(BUTTONS[name], name)

    def send(self, cmd: M.HostCommand, label: str) -> dict[str, Any]:
        """Send a command (not a PING) and follow it; the caller holds the lock."""
        self.commands_sent += 1
        press = {"n": self.commands_sent, "button": label, "seq": self.client.tx_seq,
                 "sent_t_ns": self.t_ns, "status": "sent", "taken_t_ms": None}
        self.client.send(cmd)
        self.driving = cmd.kind == M.DRIVE
        self.next_ping_ns = self.t_ns + self.heartbeat_ns
        self.sent.append(label)
        self.presses.append(press)
        del self.presses[:-PRESSES_KEPT]
        self._waiting.append((press, cmd))
        return press

    def goal(self, x_mm: float, y_mm: float) -> None:
        """Go to (x, y), world frame (a click on the map): a drive in force is stopped
        first, then the navigator plans and walks, from the telemetry that follows."""
        with self.lock:
            if self.nav is not None:
                self.nav.cancel()
            if self.driving:
                self.client.send(M.HostCommand(M.STOP))
                self.driving = False
            self.nav = Navigator((x_mm, y_mm), self.map.start, self.limits, self.nav_settings,
                                 hmap=self.map, cell_mm=self.map.cell_mm,
                                 foot_radius_mm=self.map.foot_radius_mm)
            self.sent.append(f"goal {x_mm:.0f} {y_mm:.0f}")

    def snapshot(self) -> dict[str, Any]:
        with self.lock:
            tel = self.client.telemetry
            cells = [[i, j, round(v[1], 1), v[0]] for (i, j), v in self.map.cells.items()]
            out: dict[str, Any] = {"t_ns": self.t_ns, "cell_mm": self.map.cell_mm, "cells": cells,
                                   "trail": list(self.trail), "sent": self.sent[-20:],
                                   "presses": [dict(p) for p in self.presses],
                                   "commands_sent": self.commands_sent, "heartbeats_sent": self.heartbeats,
                                   "activity": activity(tel, self.last_taken),
                                   "host_rx_dropped": self.client.rx_dropped,
                                   "touchdowns": len(self.client.touchdowns),
                                   "ended": self.ended, "attitude": self._attitude(tel),
                                   "plan": None if self.nav is None else self.nav.snapshot()}
            if tel is not None:
                x, y = self.map.to_world(tel.pose_mm[0], tel.pose_mm[1])
                out["telemetry"] = {
                    "t_ms": tel.t_ms, "state": tel.state,
                    "estop": bool(tel.flags & M.F_ESTOP), "drive": bool(tel.flags & M.F_DRIVE),
                    "turning": bool(tel.flags & M.F_TURNING), "posing": bool(tel.flags & M.F_POSING),
                    "last_command_seq": tel.last_seq,
                    "pose_ok": bool(tel.flags & M.F_POSE_OK),
                    "x_mm": x, "y_mm": y, "z_mm": tel.pose_mm[2],
                    "yaw_deg": tel.rpy_rad[2] * DEG + self.map.start[2],
                    "roll_deg": tel.rpy_rad[0] * DEG,
                    "pitch_deg": tel.rpy_rad[1] * DEG,
                    "commands_taken": tel.commands_ok, "master_rx_dropped": tel.rx_dropped,
                    "legs": [{"flags": g.flags, "phase": g.phase, "q_deg": [v / 100 for v in g.q_cdeg],
                              "crc_errors": g.crc_errors, "rejects": g.rejects,
                              "miso_bad": g.miso_bad} for g in tel.legs],
                }
            return out

    def _attitude(self, tel: M.Telemetry | None) -> dict[str, Any]:
        """The robot's estimate (its telemetry: the IMU's roll, pitch and yaw, the yaw
        turned into the world by the start's) and the simulator's truth at the
        same moment: the kept sample nearest the telemetry's time. Degrees; yaw wrapped."""
        out: dict[str, Any] = {"estimate": None, "truth": None, "truth_from": self.truth_from,
                               "truth_note": None if self.truth_from else NO_TRUTH}
        t_ns = None
        if tel is not None:
            t_ns = tel.t_ms * 1_000_000
            out["estimate"] = {"t_ms": tel.t_ms, "roll_deg": tel.rpy_rad[0] * DEG,
                               "pitch_deg": tel.rpy_rad[1] * DEG,
                               "yaw_deg": wrap_deg(tel.rpy_rad[2] * DEG + self.map.start[2])}
        if self.truths:
            tr = (self.truths[-1] if t_ns is None
                  else min(self.truths, key=lambda s: abs(s.t_ns - t_ns)))
            out["truth"] = {"t_ms": round(tr.t_ns / 1e6, 3), "roll_deg": tr.rpy_rad[0] * DEG,
                            "pitch_deg": tr.rpy_rad[1] * DEG,
                            "yaw_deg": wrap_deg(tr.rpy_rad[2] * DEG),
                            "x_mm": tr.position_mm[0], "y_mm": tr.position_mm[1],
                            "z_mm": tr.position_mm[2]}
        return out
