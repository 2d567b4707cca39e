"""The dashboard steers and says so (docs/host-link.md H4, H9): the master counts the
commands it takes apart from the heartbeats and names the last one's seq, so the page can
mark each press taken (or lost, or refused under the E-stop latch) from the robot's own
telemetry; the robot's activity (standing, walking, turning, stopping, stopped, e-stop)
comes from the telemetry's state and motion flags; `mrowa host` starts idle.

The host's end (host/dashboard/feed.LiveHost) and the master's (HostLink) are wired
back to back here, gait tick by gait tick, without the simulator."""

from hypothesis import example, given, settings, strategies as st

from mrowa.firmware import gait
from mrowa.firmware.master import walk
from mrowa.firmware.master.host_link import HostLink
from mrowa.firmware.protocol import host_messages as M
from mrowa.geometry import default
from mrowa.host.dashboard.feed import ACK_TIMEOUT_NS, LiveHost
from mrowa.host.mapper import HeightMap

LEGS = default().legs
TICK = 20_000_000


class BackToBack:
    """A LiveHost and a master's HostLink joined by a perfect wire; `cut` loses the
    host's bytes of the next tick."""

    def __init__(self):
        self.host = LiveHost(HeightMap(20.0, 9.0, (0.0, 0.0, 0.0)))
        self.link = HostLink(LEGS)
        self.planner = walk.WalkPlanner(LEGS, gait.GaitTiming(), [])
        self.t = 0
        self.cut = False

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            data = self.host.transmit(self.t)
            if not self.cut:
                self.link.on_rx(data)
            self.cut = False
            self.planner.update(self.t)
            state = M.MasterState.WALKING if self.planner.active is not None \
                else M.MasterState.STANDING
            self.link.tick(self.t, state, {}, self.planner)
            self.host.receive(self.t, self.link.take_tx())
            self.t += TICK

    def until(self, cond, what: str, limit_s: float = 60.0) -> None:
        """Tick until cond() holds (virtual time: a bound on the loop, not on the wall)."""
        for _ in range(int(limit_s * 1e9 / TICK)):
            if cond():
                return
            self.tick()
        raise AssertionError(f"not within {limit_s} s of virtual time: {what}")

    def press(self, name: str) -> dict:
        self.host.command(name)
        return self.host.presses[-1]

    def snap(self) -> dict:
        return self.host.snapshot()


def test_heartbeats_are_not_counted_as_commands():
    b = BackToBack()
    b.tick(10)
    assert b.snap()["telemetry"]["commands_taken"] == 0
    p = b.press("left")
    b.until(lambda: p["status"] == "taken", "the turn taken")
    assert b.snap()["telemetry"]["commands_taken"] == 1
    b.tick(int(5e9 / TICK))                       # 5 s of drive mode: a PING every 0.5 s
    s = b.snap()
    assert s["heartbeats_sent"] >= 9 and b.link.heartbeats == s["heartbeats_sent"]
    assert s["telemetry"]["commands_taken"] == 1 and b.link.commands_ok == 1
    assert s["telemetry"]["last_command_seq"] == p["seq"]     # a PING's seq is not named
    q = b.press("stop")
    b.until(lambda: q["status"] == "taken", "the stop taken")
    assert b.snap()["telemetry"]["commands_taken"] == 2 and b.snap()["commands_sent"] == 2


def test_each_press_is_marked_taken_from_the_telemetry_not_when_sent():
    b = BackToBack()
    b.tick(3)
    p = b.press("forward")
    assert p["status"] == "sent" and p["taken_t_ms"] is None
    b.tick()                                      # taken at this tick, told at the next telemetry
    b.until(lambda: p["status"] == "taken", "the walk taken")
    assert b.host.presses[-1]["taken_t_ms"] >= p["sent_t_ns"] // 1_000_000
    # two presses within one telemetry period: both taken, in order
    x, y = b.press("left"), b.press("stop")
    b.until(lambda: y["status"] != "sent", "the second press told")
    assert (x["status"], y["status"]) == ("taken", "taken")
    assert [p["n"] for p in b.host.presses] == [1, 2, 3]


def test_a_press_lost_on_the_link_is_marked_lost():
    b = BackToBack()
    b.tick(3)
    lost = b.press("forward")
    b.cut = True
    b.tick()                                      # its bytes never reach the master
    kept = b.press("left")
    b.until(lambda: kept["status"] != "sent", "the second press told")
    assert (lost["status"], kept["status"]) == ("lost", "taken")
    # alone, a lost press is given up once it has had its time
    alone = b.press("stop")
    b.cut = True
    b.tick()
    b.until(lambda: alone["status"] != "sent", "the lone press given up")
    assert alone["status"] == "lost" and b.t >= ACK_TIMEOUT_NS


def test_after_an_emergency_stop_presses_are_refused_and_the_robot_says_e_stop():
    b = BackToBack()
    b.tick(3)
    e = b.press("estop")
    b.until(lambda: e["status"] != "sent", "the E-stop told")
    assert e["status"] == "taken" and b.snap()["activity"] == "e-stop"
    f = b.press("forward")
    b.until(lambda: f["status"] != "sent", "the walk told")
    assert f["status"] == "refused" and b.snap()["activity"] == "e-stop"


def test_the_robots_activity_follows_its_motion():
    b = BackToBack()
    seen = []

    def watch(n):
        for _ in range(n):
            b.tick()
            a = b.snap()["activity"]
            if not seen or seen[-1] != a:
                seen.append(a)
    watch(5)
    b.press("left")
    watch(int(3e9 / TICK))
    b.press("stop")
    watch(int(4e9 / TICK))
    b.press("forward")
    watch(int(3e9 / TICK))
    assert seen[:2] == ["standing", "turning"], seen
    assert seen[2:5] == ["stopping", "stopped", "walking"], seen
    assert b.snap()["telemetry"]["turning"] is False


def test_a_pose_command_shows_as_posing():
    b = BackToBack()
    b.tick(5)
    with b.host.lock:
        b.host.send(M.HostCommand(M.POSE, roll_deg=5.0), "pose")
    b.until(lambda: b.snap()["activity"] == "posing", "the pose under way")
    assert b.snap()["telemetry"]["posing"] is True


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["forward", "back", "left", "right", "stop"]),
                          st.integers(0, 8), st.booleans()), min_size=1, max_size=12))
# a press lost between two taken within one telemetry's 100 ms: the count alone told the
# older one lost and this one taken (hypothesis found it; H4's taken mask places it)
@example([("forward", 0, False)] * 5 + [("forward", 0, True), ("forward", 0, False)])
def test_every_press_ends_taken_or_lost_as_the_wire_had_it(script):
    """Any presses, any gaps, any lost: each is told taken exactly when its bytes reached
    the master, and the count moved by the presses that reached it, never by PINGs."""
    b = BackToBack()
    b.tick(2)
    reached = []
    for name, gap, lose in script:
        b.press(name)
        b.cut = lose
        reached.append(not lose)
        b.tick(1 + gap)
    b.until(lambda: all(p["status"] != "sent" for p in b.host.presses), "every press told",
            limit_s=2 * ACK_TIMEOUT_NS / 1e9)
    assert [p["status"] == "taken" for p in b.host.presses] == reached
    assert b.snap()["telemetry"]["commands_taken"] == sum(reached)


def test_mrowa_host_starts_idle_whatever_the_scenario_scripts(tmp_path):
    """The scenario's own walk is not run by `mrowa host` (twin.run scripted=False): the
    robot stands until the host moves it, then a button acts at once."""
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    sc = tmp_path / "scripted.toml"
    sc.write_text("[[commands]]\nat_s = 0.1\nwalk_mm = 2000\n[scenario]\nduration_s = 2.5\n")
    h = LiveHost(HeightMap(20.0, 9.0, (0.0, 0.0, 0.0)))
    r = twin.run(RunOptions(scenario_path=str(sc)), host=h, interactive=True, scripted=False)
    assert r.master.unit.planner.log == []           # nothing scripted started
    assert h.snapshot()["activity"] == "standing"
    tel = h.snapshot()["telemetry"]
    assert abs(tel["y_mm"]) < 1.0 and tel["commands_taken"] == 0
