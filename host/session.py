"""Scripted host sessions: commands at virtual times, sent over the emulated UART by an
in-process host, so a mapping run is deterministic (no wall clock, no TCP).

Scenario table (docs/host-link.md H7):

    [host]
    baud = 115200
    heartbeat_ms = 500            # PING period while a drive command is in force
    [[host.commands]]
    at_s = 0.5
    walk_mm = 600                 # or turn_deg, drive = {step_mm, direction_deg, turn_deg},
                                  # pose = {roll_deg, pitch_deg, height_mm}, stop, estop
    goal_mm = [0.0, 800.0]        # walk there, planning round what the feet find
                                  # (host/navigator.py; docs/host-link.md H10)
    [[host.faults]]               # UART faults (bus/uart.py)
    kind = "byte_error"           # byte_error | bit_error | drop
    rate = 0.01
    direction = "both"            # to_host | to_master | both
    start_s = 2.0
    end_s = 4.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mrowa.bus.uart import DIRECTIONS, KINDS, UartFaultSpec
from mrowa.config import (MAX_SIM_S, Where, as_float, as_floats, as_int, as_str, as_time_s,
                          reject_unknown, table, timed_choice)
from mrowa.firmware.protocol import host_messages as M
from mrowa.host.link import HostClient

MAX_EXTENT_MM = 1e7            # a goal within the terrain's bound on positions (10 km)


@dataclass(frozen=True)
class HostSessionConfig:
    baud: int = 115_200
    heartbeat_ns: int = 500_000_000
    commands: tuple[tuple[int, M.HostCommand], ...] = ()
    faults: tuple[UartFaultSpec, ...] = ()
    goal_mm: tuple[float, float] | None = None     # go there (host/navigator.py)


_KINDS = ("walk_mm", "turn_deg", "drive", "pose", "stop", "estop")


def _command(t: dict[str, Any], w: Where) -> tuple[int, M.HostCommand]:
    at_ns, k = timed_choice(t, w, _KINDS)
    if k == "walk_mm":
        return at_ns, M.HostCommand(M.WALK, distance_mm=as_float(t[k], w / k, lo=-100_000, hi=100_000),
                                    direction_deg=as_float(t.get("direction_deg", 0.0),
                                                           w / "direction_deg", lo=-180, hi=180))
    if k == "turn_deg":
        return at_ns, M.HostCommand(M.TURN, angle_deg=as_float(t[k], w / k, lo=-3600, hi=3600))
    if k == "drive":
        d = table(t[k], w / k)
        reject_unknown(d, {"step_mm", "direction_deg", "turn_deg"}, w / k)
        return at_ns, M.HostCommand(
            M.DRIVE, step_mm=as_float(d.get("step_mm", 0.0), w / k / "step_mm", lo=-100, hi=100),
            direction_deg=as_float(d.get("direction_deg", 0.0), w / k / "direction_deg", lo=-180, hi=180),
            turn_deg=as_float(d.get("turn_deg", 0.0), w / k / "turn_deg", lo=-30, hi=30))
    if k == "pose":
        d = table(t[k], w / k)
        reject_unknown(d, {"roll_deg", "pitch_deg", "height_mm"}, w / k)
        return at_ns, M.HostCommand(
            M.POSE, roll_deg=as_float(d.get("roll_deg", 0.0), w / k / "roll_deg", lo=-20, hi=20),
            pitch_deg=as_float(d.get("pitch_deg", 0.0), w / k / "pitch_deg", lo=-20, hi=20),
            height_mm=as_float(d.get("height_mm", 0.0), w / k / "height_mm", lo=-50, hi=50))
    if t[k] is not True:
        raise (w / k).error(f"write {k} = true")
    return at_ns, M.HostCommand(M.STOP if k == "stop" else M.ESTOP)


def _fault(t: dict[str, Any], w: Where) -> UartFaultSpec:
    reject_unknown(t, {"kind", "rate", "direction", "start_s", "end_s"}, w)
    kind = as_str(t.get("kind"), w / "kind", set(KINDS)) if "kind" in t else None
    if kind is None:
        raise (w / "kind").error(f"missing; one of {', '.join(KINDS)}")
    rate = as_float(t.get("rate", 0.0), w / "rate", lo=0.0, hi=1.0 if kind != "bit_error" else 0.5)
    d = as_str(t.get("direction", "both"), w / "direction", {"both", *DIRECTIONS})
    start = as_time_s(t.get("start_s", 0.0), w / "start_s")
    end = as_float(t["end_s"], w / "end_s", lo=start, hi=MAX_SIM_S) if "end_s" in t else float("inf")
    return UartFaultSpec(kind, rate, DIRECTIONS if d == "both" else (d,), start, end)


def parse_host_session(raw: Any, where: Where) -> HostSessionConfig:
    """The scenario's [host] table -> HostSessionConfig; InputError naming the key."""
    t = table(raw, where)
    reject_unknown(t, {"baud", "heartbeat_ms", "commands", "faults", "goal_mm"}, where)
    baud = as_int(t.get("baud", 115_200), where / "baud", lo=1200, hi=3_000_000)
    hb = as_int(t.get("heartbeat_ms", 500), where / "heartbeat_ms", lo=10, hi=10_000)
    for key in ("commands", "faults"):
        if key in t and not isinstance(t[key], list):
            raise (where / key).error(f"expected an array of tables [[host.{key}]]")
    cmds = tuple(sorted((_command(table(c, where / "commands" / i), where / "commands" / i)
                         for i, c in enumerate(t.get("commands", []))), key=lambda c: c[0]))
    faults = tuple(_fault(table(f, where / "faults" / i), where / "faults" / i)
                   for i, f in enumerate(t.get("faults", [])))
    goal = None
    if "goal_mm" in t:
        goal = as_floats(t["goal_mm"], 2, where / "goal_mm")
        for k, v in enumerate(goal):
            as_float(v, where / "goal_mm" / k, lo=-MAX_EXTENT_MM, hi=MAX_EXTENT_MM)
    return HostSessionConfig(baud, hb * 1_000_000, cmds, faults, goal)


@dataclass
class ScriptedHost:
    """The UART endpoint of a scripted session: sends each command when its time comes,
    PINGs while a drive is in force, and keeps everything the master sent."""

    config: HostSessionConfig
    client: HostClient = field(default_factory=HostClient)
    on_message: Any = None               # optional callback(msg), e.g. the mapper
    navigator: Any = None                # host/navigator.py, for the session's goal_mm
    _next: int = 0
    _driving: bool = False
    _next_ping_ns: int = 0

    @classmethod
    def for_scenario(cls, config: HostSessionConfig, sc, **kw) -> "ScriptedHost":
        """The session's host for a scenario's robot: with a navigator if it has a goal."""
        nav = None
        if config.goal_mm is not None:
            from mrowa.host.navigator import for_scenario
            nav = for_scenario(sc, config.goal_mm)
        return cls(config, navigator=nav, **kw)

    def receive(self, t_ns: int, data: bytes) -> None:
        for msg in self.client.feed(data):
            if self.navigator is not None:
                self.navigator.on_message(msg)
            if self.on_message is not None:
                self.on_message(msg)

    def transmit(self, t_ns: int) -> bytes:
        cmds = self.config.commands
        while self._next < len(cmds) and cmds[self._next][0] <= t_ns:
            cmd = cmds[self._next][1]
            self._next += 1
            self.client.send(cmd)
            self._driving = cmd.kind == M.DRIVE
            self._next_ping_ns = t_ns + self.config.heartbeat_ns
        if self._driving and t_ns >= self._next_ping_ns:
            self.client.send(M.HostCommand(M.PING))
            self._next_ping_ns = t_ns + self.config.heartbeat_ns
        if self.navigator is not None:
            self.navigator.transmit(t_ns, self.client)
        return self.client.take()
