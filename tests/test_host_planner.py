"""Path planning on the host (docs/host-link.md H10): the grid A* and its costs
(host/planner.py), the navigator's strikes (host/navigator.py), the scenario's
`[host] goal_mm` and the dashboard's goal, and two walks on the in-process hosted twin:
round a wall the robot cannot climb, and straight on open ground."""

import http.client
import json
import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mrowa.cluster.options import RunOptions
from mrowa.config import Where
from mrowa.errors import InputError
from mrowa.firmware.protocol import host_frames as HF
from mrowa.firmware.protocol import host_messages as M
from mrowa.host import planner as P
from mrowa.host import twin
from mrowa.host.dashboard.feed import LiveHost
from mrowa.host.dashboard.server import make_server, serve_in_thread
from mrowa.host.link import HostClient
from mrowa.host.mapper import HeightMap
from mrowa.host.navigator import Navigator
from mrowa.host.session import ScriptedHost, parse_host_session

SMALL = P.RobotLimits(half_width_mm=30.0, half_length_mm=30.0)     # 2-cell footprint


# -- the grid search ---------------------------------------------------------------

def reachable(blocked: np.ndarray, a, b) -> bool:
    """8-connected, no corner cut past a blocked cell: breadth-first, independent of A*."""
    ny, nx = blocked.shape
    seen, todo = {a}, deque([a])
    while todo:
        r, c = todo.popleft()
        if (r, c) == b:
            return True
        for dr, dc, _d in P.MOVES:
            rr, cc = r + dr, c + dc
            if (0 <= rr < ny and 0 <= cc < nx and (rr, cc) not in seen and not blocked[rr, cc]
                    and not (dr and dc and (blocked[r, cc] or blocked[rr, c]))):
                seen.add((rr, cc))
                todo.append((rr, cc))
    return False


@st.composite
def grids(draw):
    ny, nx = draw(st.integers(2, 14)), draw(st.integers(2, 14))
    bits = draw(st.lists(st.booleans(), min_size=ny * nx, max_size=ny * nx))
    blocked = np.array(bits, dtype=bool).reshape(ny, nx)
    costs = draw(st.lists(st.floats(1.0, 3.0), min_size=ny * nx, max_size=ny * nx))
    cells = st.tuples(st.integers(0, ny - 1), st.integers(0, nx - 1))
    a, b = draw(cells), draw(cells)
    blocked[a] = blocked[b] = False
    return np.array(costs).reshape(ny, nx), blocked, a, b


@settings(max_examples=300)
@given(grids())
def test_astar_is_connected_avoids_blocked_cells_and_ends_at_the_goal_when_reachable(g):
    cost, blocked, a, b = g
    path = P.astar(cost, blocked, a, b)
    assert (path is not None) == reachable(blocked, a, b)
    if path is None:
        return
    assert path[0] == a and path[-1] == b
    for (r0, c0), (r1, c1) in zip(path, path[1:]):
        assert max(abs(r1 - r0), abs(c1 - c0)) == 1                  # 8-connected
        assert not (r1 != r0 and c1 != c0 and (blocked[r0, c1] or blocked[r1, c0]))
    assert not any(blocked[p] for p in path)
    assert path == P.astar(cost, blocked, a, b)                       # deterministic


def mapped(heights: dict) -> HeightMap:
    """A map with one touchdown per cell (i, j) -> ground height, 20 mm cells."""
    m = HeightMap(20.0, 9.0)
    for (i, j), h in heights.items():
        m.add(((i + 0.5) * 20.0, (j + 0.5) * 20.0, h + 9.0))
    return m


@st.composite
def terrains(draw):
    """A 12 x 12-cell patch mapped in full: floor with some raised cells, low (climbable)
    or high; start and goal at two floor cells."""
    n = 12
    hs = {(i, j): 0.0 for i in range(n) for j in range(n)}
    for _ in range(draw(st.integers(0, 25))):
        c = (draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1)))
        hs[c] = draw(st.sampled_from([5.0, 15.0, 40.0, 80.0]))
    floor = [c for c, h in hs.items() if h == 0.0]
    a = draw(st.sampled_from(floor))
    b = draw(st.sampled_from(floor))
    return hs, a, b


def too_high(hs: dict, limit: float) -> set:
    """Cells standing more than `limit` above an 8-neighbour, from the heights alone."""
    out = set()
    for (i, j), h in hs.items():
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                nb = hs.get((i + di, j + dj))
                if nb is not None and h - nb > limit:
                    out.add((i, j))
    return out


@settings(max_examples=120)
@given(terrains())
def test_a_plan_keeps_the_footprint_off_every_cell_above_the_step_limit(t):
    hs, a, b = t
    m = mapped(hs)
    centre = lambda c: ((c[0] + 0.5) * 20.0, (c[1] + 0.5) * 20.0)     # noqa: E731
    plan = P.plan(m, centre(a), centre(b), SMALL, pad_mm=40.0)
    bad = too_high(hs, SMALL.max_step_mm)
    hr, hc = P.footprint_cells(SMALL, 20.0, 0.0)
    if not plan.reachable:
        return
    assert plan.waypoints_mm[0] == centre(a) and plan.waypoints_mm[-1] == centre(b)
    cells = [(math.floor(x / 20.0), math.floor(y / 20.0)) for x, y in plan.cells_mm]
    near = [any((i + di, j + dj) in bad for di in range(-hc, hc + 1) for dj in range(-hr, hr + 1))
            for i, j in cells]
    # no bad cell inside the footprint's box, once the path has left a start that had one
    # (it may only leave such a start, never enter one)
    k = near.index(False) if False in near else len(near)
    assert not any(near[k:]), cells
    assert k == 0 or near[0]
    for (i0, j0), (i1, j1) in zip(cells, cells[1:]):
        assert max(abs(i1 - i0), abs(j1 - j0)) == 1
    # the waypoints' straight segments are no longer than the cells they stand for
    assert plan.length_mm <= 20.0 * P.SQRT2 * (len(cells) - 1) + 1e-6 + 2 * 20.0


def test_a_wall_of_strikes_is_planned_round_and_open_ground_is_straight():
    m = mapped({(i, j): 0.0 for i in range(-12, 12) for j in range(-6, 6)})
    lim = P.RobotLimits()
    straight = P.plan(m, (0.0, 0.0), (0.0, 700.0), lim)
    assert straight.waypoints_mm == [(0.0, 0.0), (0.0, 700.0)]
    wall = {(i, 17) for i in range(-9, 9)}                 # x -180..180, y 340..360
    round_it = P.plan(m, (0.0, 0.0), (0.0, 700.0), lim, strikes=wall)
    assert round_it.reachable and round_it.length_mm > 900.0
    hr, hc = P.footprint_cells(lim, 20.0, 0.0)
    for x, y in round_it.cells_mm:
        i, j = math.floor(x / 20.0), math.floor(y / 20.0)
        assert not any(abs(i - wi) <= hc and abs(j - wj) <= hr for wi, wj in wall)


def test_a_start_too_near_an_obstacle_leaves_it_by_the_shortest_way_out():
    m = mapped({(i, j): 0.0 for i in range(-12, 12) for j in range(-6, 6)})
    lim = P.RobotLimits()
    wall = {(i, 10) for i in range(-30, 30)}               # y 200..220, x -600..600
    p = P.plan(m, (0.0, 100.0), (0.0, -300.0), lim, strikes=wall)
    assert p.reachable
    ys = [y for _x, y in p.cells_mm]
    assert ys == sorted(ys, reverse=True)                  # straight away from it, never back
    # a goal the footprint cannot stand at: no plan
    assert not P.plan(m, (0.0, 100.0), (0.0, 300.0), lim, strikes=wall).reachable


def test_slopes_the_robot_climbs_pass_and_a_steep_one_does_not():
    lim = P.RobotLimits()

    def ramp(deg):
        return np.array([[j * 20.0 * math.tan(math.radians(deg)) for _i in range(6)]
                         for j in range(30)])
    for deg, blocked in ((10.0, False), (25.0, True)):
        _step, slope, obstacle = P.terrain(ramp(deg), 20.0, lim)
        assert obstacle.any() == blocked, deg
        assert slope.max() == pytest.approx(deg, abs=0.5)
    # a 20 mm step (the default course's) is neither a step too high nor a slope
    step = np.array([[0.0 if j < 10 else 20.0 for _i in range(6)] for j in range(30)])
    s, slope, obstacle = P.terrain(step, 20.0, lim)
    assert not obstacle.any() and s.max() == 20.0 and slope.max() < lim.max_slope_deg


# -- the navigator ---------------------------------------------------------------

def telemetry(t_ms, state=M.MasterState.STANDING, pose=(0.0, 0.0), last_seq=0):
    legs = tuple(M.LegTelemetry(0x01 | 0x04, 3, (0, 0, 0), 0, 0, 0) for _ in range(6))
    return M.Telemetry(t_ms, state, M.F_POSE_OK, last_seq, 0, 0, 0, 0, (pose[0], pose[1], 100.0),
                       (0.0, 0.0, 0.0), legs)


def frames(data: bytes) -> list[M.HostCommand]:
    return [M.unpack_command(f.kind, f.body) for f in HF.Deframer().feed(data)]


def test_a_foot_that_lands_high_and_short_is_a_strike_and_stops_the_walk():
    nav = Navigator((0.0, 600.0), (0.0, 0.0, 0.0), P.RobotLimits())
    client = HostClient()
    nav.on_message(telemetry(100))
    nav.transmit(100_000_000, client)
    (walk,) = frames(client.take())           # unknown ground ahead: one step, straight on
    assert (walk.kind, walk.distance_mm, walk.direction_deg) == (M.WALK, 30.0, 0.0)
    assert nav.state == "walking" and nav.phase == "sent" and nav.chunks == 1
    assert nav.walk_dir == pytest.approx((0.0, 1.0))
    # the leg 1 foot: on the floor, then 28 mm up the wall's face, 5 mm on
    nav.on_message(M.TouchdownEvent(50, 1, True, (-160.0, 140.0, 9.0), 0))
    nav.on_message(M.TouchdownEvent(900, 1, True, (-160.0, 145.0, 37.0), 1))
    assert list(nav.strikes) == [(math.floor(-160.0 / 20), math.floor((145.0 + 19.0) / 20))]
    nav.on_message(telemetry(1000, state=M.MasterState.WALKING, last_seq=0))
    nav.transmit(1_000_000_000, client)
    assert [c.kind for c in frames(client.take())] == [M.STOP]
    # a foot that landed 20 mm up a step, a whole stride on, is ground, not a strike
    nav.on_message(M.TouchdownEvent(1500, 4, True, (160.0, 140.0, 9.0), 2))
    nav.on_message(M.TouchdownEvent(2500, 4, True, (160.0, 200.0, 29.0), 3))
    assert len(nav.strikes) == 1


# -- the scenario's goal and the dashboard's -------------------------------------

def test_the_host_table_takes_a_goal_and_refuses_a_bad_one():
    assert parse_host_session({"goal_mm": [0, 700.5]}, Where("s.toml", "host")).goal_mm == (0.0, 700.5)
    assert parse_host_session({}, Where("s.toml", "host")).goal_mm is None
    for bad, said in (([1.0], "expected a list of 2 numbers"), ("far", "expected a list of 2"),
                      ([0, "x"], "host.goal_mm.1"), ([0, 1e12], "must be <=")):
        with pytest.raises(InputError, match=said):
            parse_host_session({"goal_mm": bad}, Where("s.toml", "host"))


def post(port, token, body):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        c.request("POST", "/command", body=json.dumps(body),
                  headers={"X-Mrowa-Token": token, "Content-Type": "application/json"})
        r = c.getresponse()
        return r.status, r.read()
    finally:
        c.close()


def test_the_dashboard_takes_a_goal_through_its_command_path_and_shows_the_plan():
    live = LiveHost(HeightMap(20.0, 9.0, (0.0, 0.0, 0.0)))
    server = make_server(live, 0, token="T" * 32)
    serve_in_thread(server)
    try:
        assert post(server.port, "T" * 32, {"goal_mm": [100, 650]})[0] == 200
        assert live.nav is not None and live.nav.goal == (100.0, 650.0)
        for bad in ({"goal_mm": [1]}, {"goal_mm": [1, True]}, {"goal_mm": [1, 2e7]},
                    {"goal_mm": [1, 2], "button": "stop"}, {"goal_mm": "here"}):
            status, text = post(server.port, "T" * 32, bad)
            assert status == 400 and b'{"goal_mm": [X, Y]}' in text, bad
        assert post(server.port, "wrong", {"goal_mm": [0, 0]})[0] == 403   # the checks stand
        assert live.nav.goal == (100.0, 650.0)
        live.receive(100_000_000, b"")                   # no telemetry yet: nothing planned
        snap = live.snapshot()["plan"]
        assert snap["goal_mm"] == [100.0, 650.0] and snap["state"] == "waiting"
        live.command("stop")                             # a button takes control back
        assert live.snapshot()["plan"]["state"] == "cancelled"
    finally:
        server.shutdown()
        server.server_close()


# -- the two walks on the hosted twin ---------------------------------------------
# A 40 mm wall: higher than the 30 mm foot lift, so no foot gets onto it, and well under
# the body plate (~100 mm up), so only feet meet it. 360 mm wide: both front feet (x =
# ±160) strike it. The goal 0.5 m ahead, behind it.

WALL = """
commands = []
[scenario]
duration_s = {duration}
[terrain]
cell_mm = 10.0
x_range_mm = [-800.0, 800.0]
y_range_mm = [-500.0, 1200.0]
base_depth_mm = 50.0
{features}
[host]
goal_mm = [0.0, 500.0]
"""
BOX = """[[terrain.features]]
kind = "box"
center_mm = [0.0, 245.0]
size_mm = [360.0, 30.0]
height_mm = 40.0"""


def walk_to_goal(tmp_path, features, duration):
    sc = tmp_path / "goal.toml"
    sc.write_text(WALL.format(duration=duration, features=features))
    opts = RunOptions(scenario_path=str(sc))
    s = opts.scenario()
    host = ScriptedHost.for_scenario(s.host, s)
    truths = []
    r = twin.run(opts, host=host, truth=truths.append)
    xy = np.array([t.position_mm[:2] for t in truths])
    return r, host.navigator, xy


@pytest.fixture(scope="module")
def round_the_wall(tmp_path_factory):
    return walk_to_goal(tmp_path_factory.mktemp("wall"), BOX, 110)   # reached at 107.0 s (seed 1)


@pytest.fixture(scope="module")
def open_ground(tmp_path_factory):
    return walk_to_goal(tmp_path_factory.mktemp("open"), "", 40)    # reached at 36.8 s


@pytest.mark.slow        # 110 s of walking (80 s of wall time): CI's `make test-slow`
def test_the_host_plans_round_a_wall_and_reaches_the_goal_without_a_fall(round_the_wall):
    r, nav, xy = round_the_wall
    assert r.result["falls"] == 0 and r.result["halts"] == 0, r.result["problems"]
    assert nav.state == "reached", nav.log
    assert len(nav.strikes) >= 1                      # it found the wall with its feet
    assert math.dist(xy[-1], (0.0, 500.0)) <= 50.0    # the truth, not the robot's estimate
    # round it: the body never crossed the wall's span, and went past one of its ends
    over = (np.abs(xy[:, 0]) < 180.0) & (np.abs(xy[:, 1] - 245.0) < 15.0)
    assert not over.any()
    assert np.abs(xy[:, 0]).max() > 180.0
    assert r.summary["navigation"]["state"] == "reached"


def test_the_same_goal_on_open_ground_is_walked_straight(open_ground):
    r, nav, xy = open_ground
    assert r.result["falls"] == 0 and nav.state == "reached" and not nav.strikes
    assert math.dist(xy[-1], (0.0, 500.0)) <= 50.0
    walked = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
    straight = math.dist(xy[0], (0.0, 500.0))
    assert walked <= 1.05 * straight, (walked, straight)
    assert np.abs(xy[:, 0]).max() < 25.0              # no detour to either side
