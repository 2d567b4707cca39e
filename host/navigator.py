"""Going to a goal (docs/host-link.md H10): the host plans over its height map
(host/planner.py), walks the robot along the plan with WALK commands, learns what it
cannot step onto from the feet that strike it, and replans as the map grows.

A `Navigator` sits beside a host endpoint (the scripted host, the dashboard's LiveHost):
it is shown every message the master sends (`on_message`) and asked, each time the
endpoint transmits, for what to send (`transmit(t_ns, client)`). Everything it decides
follows from the messages and virtual time, so a scripted run with a goal is as
deterministic as any other.

- **Chunks.** The robot is driven in short WALKs, each planned afresh once the one
  before has ended (the telemetry shows the command taken, walking, then not walking):
  one step (`max_step_mm`: each tripod swings once) where the ground ahead of the feet
  is unknown, four where feet have been, and the last one exactly the distance left.
  A foot that strikes something in a one-step WALK has the other tripod's swing after
  it and then stands; in a longer one the struck foot would carry the body through
  whole strokes while it slips down the face (measured: two-step WALKs into a 60 mm
  wall tipped the robot onto its plate; one-step WALKs did not). It never turns: a WALK's
  direction is the plan's bearing in the body frame, from the odometry's heading.
- **Strikes.** The map holds only where feet have landed, so a wall is known only once a
  foot has met it. A swinging foot that meets a face it cannot step onto closes its
  switch on the face, at about its lift height and short of its stride: a touchdown
  `STRIKE_RISE_MM` or more above the same leg's last one that has come less than
  `STRIKE_TRAVEL` of the walk's step from it. The cell beyond it along the walk's
  direction is then an obstacle for good (`strikes`), a STOP goes out (the step under
  way ends; nothing queued follows), and the next chunk is planned round it — leaving
  first through the footprint's margin, since the robot now stands closer to it than
  its footprint allows. A touchdown that lands high but made its stride (the 20 mm step)
  is ground: it goes into the map, whose step limit judges it.
- **Done** once the odometry's pose is within `tolerance_mm` of the goal ("reached"), or
  when no plan reaches it ("unreachable"), or on E-stop or a halt ("stopped").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mrowa.firmware.protocol import host_messages as M
from mrowa.host import planner as P
from mrowa.host.mapper import HeightMap

STRIKE_RISE_MM = 10.0
STRIKE_TRAVEL = 0.6
F_TORQUE = 0x01                 # a leg's status flag: its start-up is done


def wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class NavSettings:
    max_step_mm: float = 30.0      # the master's longest step ([master] max_step_mm)
    tolerance_mm: float = 15.0     # close enough to the goal, by the robot's own pose
    max_chunks: int = 400          # a bound on the WALKs for one goal
    unknown_steps: int = 1         # steps a WALK where the ground ahead is unknown
    retreat_mm: float = 30.0       # the step back after a strike
    heading_tolerance_deg: float = 4.0   # turned back to the goal's heading beyond this


class Navigator:
    def __init__(self, goal_mm: tuple[float, float], start: tuple[float, float, float],
                 limits: P.RobotLimits, settings: NavSettings = NavSettings(),
                 hmap: HeightMap | None = None, cell_mm: float = 20.0,
                 foot_radius_mm: float = 9.0):
        self.goal = (float(goal_mm[0]), float(goal_mm[1]))
        self.limits = limits
        self.settings = settings
        self.own_map = hmap is None            # else the endpoint feeds its map itself
        self.map = hmap if hmap is not None else HeightMap(cell_mm, foot_radius_mm, start)
        self.foot_radius_mm = foot_radius_mm
        self.state = "waiting"                 # walking | reached | unreachable | stopped | cancelled
        self.phase = "idle"                    # of the chunk: idle | sent | walking
        self.plan: P.Plan | None = None
        self.pose: tuple[float, float, float] | None = None   # x, y mm, yaw deg (world)
        self.tel: M.Telemetry | None = None
        self.fresh = False                     # a telemetry frame not yet acted on
        self.sent_seq = -1
        self.sent_ms = 0
        self.walk_step_mm = settings.max_step_mm
        self.walk_dir = (0.0, 1.0)             # world unit vector of the walk under way
        self.last_td: dict[int, tuple[float, float, float]] = {}
        self.strikes: dict[tuple[int, int], tuple[float, float]] = {}   # cell -> strike point
        self.stop_now = False
        self.retreat = False                   # the next chunk backs off from a strike
        self.retreat_dir = (0.0, -1.0)         # ... this way: back the way it came
        self.retreating = False                # the WALK under way is that
        self.heading = 0.0                     # deg, world: held while going to the goal
        self.chunks = 0
        self.replans = 0
        self.reached_ms: int | None = None
        self.log: list[tuple[int, str]] = []

    # -- what the master says -------------------------------------------------------
    def on_message(self, msg: Any) -> None:
        if isinstance(msg, M.Telemetry):
            self.tel = msg
            self.fresh = True
            x, y = self.map.to_world(msg.pose_mm[0], msg.pose_mm[1])
            self.pose = (x, y, math.degrees(msg.rpy_rad[2]) + self.map.start[2])
        elif isinstance(msg, M.TouchdownEvent):
            if self.own_map:
                self.map.add_event(msg)
            if msg.pose_ok:
                self._touchdown(msg)

    def _touchdown(self, td: M.TouchdownEvent) -> None:
        x, y = self.map.to_world(td.foot_mm[0], td.foot_mm[1])
        z = td.foot_mm[2]
        prev = self.last_td.get(td.leg)
        self.last_td[td.leg] = (x, y, z)
        if prev is None or self.state != "walking" or self.retreating:
            return                              # backing off: feet coming off the face
        rise = z - prev[2]
        travel = math.hypot(x - prev[0], y - prev[1])
        if rise > self.limits.max_step_mm or (
                rise >= STRIKE_RISE_MM and travel < STRIKE_TRAVEL * self.walk_step_mm):
            reach = self.foot_radius_mm + self.map.cell_mm / 2
            px, py = x + reach * self.walk_dir[0], y + reach * self.walk_dir[1]
            c = self.map.cell_mm
            self.strikes[(math.floor(px / c), math.floor(py / c))] = (px, py)
            self.stop_now = self.retreat = True
            self.retreat_dir = (-self.walk_dir[0], -self.walk_dir[1])
            self.log.append((td.t_ms, f"strike leg {td.leg} at ({px:.0f}, {py:.0f}) mm, "
                                      f"{rise:.1f} mm up, {travel:.1f} mm on"))

    # -- what to send ---------------------------------------------------------------
    def transmit(self, t_ns: int, client) -> None:
        if self.stop_now:
            self.stop_now = False
            self.sent_seq = client.tx_seq          # the chunk ends with the STOP taken
            client.send(M.HostCommand(M.STOP))
            if self.phase != "walking":
                self.phase, self.sent_ms = "sent", t_ns // 1_000_000
        if not self.fresh or self.state not in ("waiting", "walking"):
            return
        self.fresh = False
        tel = self.tel
        if tel.flags & M.F_ESTOP or tel.state == M.MasterState.HALTED:
            self._end(tel.t_ms, "stopped")
            return
        if self.state == "waiting":
            if not all(g.flags & F_TORQUE for g in tel.legs) \
                    or tel.state == M.MasterState.WALKING:
                return                          # still starting up, or busy
            self.state = "walking"
            self.heading = self.pose[2]         # kept: the robot walks without turning
            self.log.append((tel.t_ms, "goal taken"))
        if self.phase == "sent":
            if tel.last_seq != self.sent_seq:
                return
            if tel.state == M.MasterState.WALKING:
                self.phase = "walking"
            elif tel.t_ms - self.sent_ms > 1000:    # taken, and nothing to walk
                self.phase = "idle"
        elif self.phase == "walking" and tel.state != M.MasterState.WALKING:
            self.phase = "idle"
        if self.phase == "idle":
            self._next_chunk(tel.t_ms, client)

    def _next_chunk(self, t_ms: int, client) -> None:
        x, y, yaw = self.pose
        left = math.dist((x, y), self.goal)
        if left <= self.settings.tolerance_mm:
            self.reached_ms = t_ms
            self._end(t_ms, "reached")
            return
        if self.chunks >= self.settings.max_chunks:
            self._end(t_ms, "stopped")
            return
        self.plan = P.plan(self.map, (x, y), self.goal, self.limits, yaw,
                           frozenset(self.strikes))
        self.replans += 1
        if not self.plan.reachable:
            self._end(t_ms, "unreachable")
            return
        if self.retreat:
            # straight back the way it came: the foot on the face lifts off it first
            self.retreat = False
            self._send_walk(t_ms, client, *self.retreat_dir, self.settings.retreat_mm, yaw)
            self.retreating = True
            return
        off = wrap_deg(yaw - self.heading)
        if abs(off) > self.settings.heading_tolerance_deg:
            # a strike's jolt turns the body: turned back, the footprint is the planned one
            self.sent_seq = client.tx_seq
            client.send(M.HostCommand(M.TURN, angle_deg=round(-off, 2)))
            self.sent_ms, self.phase = t_ms, "sent"
            self.chunks += 1
            self.log.append((t_ms, f"turn {-off:.1f} deg back to the heading"))
            return
        way = self.plan.waypoints_mm
        k = 1
        while k < len(way) - 1 and math.dist((x, y), way[k]) < 5.0:
            k += 1                              # a waypoint already under the robot
        tx, ty = way[k]
        d = math.dist((x, y), (tx, ty))
        steps = self.settings.unknown_steps if self._unknown_ahead(x, y, tx, ty, d) else 4
        self._send_walk(t_ms, client, (tx - x) / d, (ty - y) / d,
                        min(d, steps * self.settings.max_step_mm), yaw)

    def _send_walk(self, t_ms: int, client, ux: float, uy: float, dist: float, yaw: float) -> None:
        self.retreating = False
        bearing = math.degrees(math.atan2(-ux, uy))        # 0 = +Y, 90 = -X (H3)
        self.walk_dir = (ux, uy)
        self.walk_step_mm = dist / math.ceil(dist / self.settings.max_step_mm - 1e-9)
        self.sent_seq = client.tx_seq
        client.send(M.HostCommand(M.WALK, distance_mm=round(dist, 1),
                                  direction_deg=round(wrap_deg(bearing - yaw), 2)))
        self.sent_ms = t_ms
        self.phase = "sent"
        self.chunks += 1

    def _unknown_ahead(self, x: float, y: float, tx: float, ty: float, d: float) -> bool:
        """Ground a foot has not touched where the leading feet would land after four
        steps toward (tx, ty): the front edge of the footprint, moved that far."""
        u = min(d, 4 * self.settings.max_step_mm) / d
        cx, cy = x + u * (tx - x), y + u * (ty - y)
        ux, uy = (tx - x) / d, (ty - y) / d
        lead = self.limits.half_length_mm - self.settings.max_step_mm
        c = self.map.cell_mm
        for side in (-1.0, 0.0, 1.0):
            # the leading edge: ahead along the walk, spread across it
            px = cx + lead * ux - side * self.limits.half_width_mm * 0.8 * uy
            py = cy + lead * uy + side * self.limits.half_width_mm * 0.8 * ux
            i, j = math.floor(px / c), math.floor(py / c)
            if not any((i + a, j + b) in self.map.cells for a in (-1, 0, 1) for b in (-1, 0, 1)):
                return True
        return False

    def _end(self, t_ms: int, state: str) -> None:
        self.state = state
        self.log.append((t_ms, state))

    def cancel(self) -> None:
        """The user has taken control (a button)."""
        if self.state in ("waiting", "walking"):
            self.state = "cancelled"

    # -- what the dashboard shows ---------------------------------------------------
    def remaining_mm(self) -> float | None:
        """Along the plan from where the robot is now."""
        if self.pose is None:
            return None
        here = self.pose[:2]
        if self.plan is None or not self.plan.reachable or len(self.plan.waypoints_mm) < 2:
            return math.dist(here, self.goal)
        way = self.plan.waypoints_mm
        k = 1
        while k < len(way) - 1 and math.dist(here, way[k]) < 5.0:
            k += 1
        return math.dist(here, way[k]) + sum(math.dist(p, q) for p, q in zip(way[k:], way[k + 1:]))

    def snapshot(self) -> dict[str, Any]:
        rem = self.remaining_mm()
        return {"goal_mm": list(self.goal), "state": self.state,
                "waypoints_mm": self.plan.as_json()["waypoints_mm"] if self.plan else [],
                "plan_length_mm": round(self.plan.length_mm, 1) if self.plan else None,
                "remaining_mm": None if rem is None else round(rem, 1),
                "strikes_mm": [[round(x, 1), round(y, 1)] for x, y in self.strikes.values()],
                "chunks": self.chunks, "replans": self.replans,
                "reached_s": None if self.reached_ms is None else self.reached_ms / 1000}


def robot_of(sc) -> dict[str, Any]:
    """The scenario's robot for a navigator: `limits` (footprint, step) and `settings`
    (the master's step), as LiveHost and Navigator take them."""
    lim = sc.master.limits
    return {"limits": P.limits_for(sc.geometry, sc.model.foot_radius_mm, lim.max_step_mm,
                                   lim.offset_up_mm),
            "nav_settings": NavSettings(max_step_mm=lim.max_step_mm)}


def for_scenario(sc, goal_mm: tuple[float, float], hmap: HeightMap | None = None) -> Navigator:
    """A navigator for a scenario's robot: its start, footprint, step and foot."""
    p = sc.initial_pose
    robot = robot_of(sc)
    return Navigator(goal_mm, (p.x_mm, p.y_mm, p.yaw_deg), robot["limits"],
                     robot["nav_settings"], hmap=hmap, foot_radius_mm=sc.model.foot_radius_mm)
