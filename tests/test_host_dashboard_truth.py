"""The simulator's truth for the dashboard (host/truth.py) and what the dashboard's feed
makes of it (host/dashboard/feed.py): the world's stdout line and its parser, the
launcher handing the lines on, the snapshot's attitude (the robot's estimate beside the
truth at the same moment), the thinned whole-path trail, the hosted run unchanged by
the truth being read, and `mrowa run --dashboard` serving the truth end to end."""

import json
import math
import re
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from mrowa.firmware.protocol import host_frames as HF
from mrowa.firmware.protocol import host_messages as M
from mrowa.host.dashboard import feed
from mrowa.host.dashboard.feed import LiveHost
from mrowa.host.dashboard.server import make_server, serve_in_thread
from mrowa.host.mapper import HeightMap
from mrowa.host.truth import Truth, format_line, parse_line

HANG_S = 600              # hang guards, not bounds: the conditions decide


def telemetry(t_ms, pose=(0.0, 0.0, 100.0), rpy=(0.0, 0.0, 0.0)) -> M.Telemetry:
    legs = tuple(M.LegTelemetry(4, 0, (0, 2000, -10000), 0, 0, 0) for _ in range(6))
    return M.Telemetry(t_ms, 1, M.F_POSE_OK, 0, 0, 0, 0, 0, pose, rpy, legs)


def frame(tel: M.Telemetry, seq=0) -> bytes:
    return HF.encode(M.TELEMETRY, seq, M.pack_telemetry(tel))


class FakeGroundTruth:
    def __init__(self, t_ns, pos, rpy):
        self.t_ns, self.body_position_mm, self.body_rpy_rad = t_ns, np.array(pos), np.array(rpy)


# -- the line ---------------------------------------------------------------------------

def test_a_truth_line_round_trips_in_fixed_point_with_yaw_wrapped():
    t = Truth.of(FakeGroundTruth(1_200_000_000, (12.346, -600.004, 108.5), (0.0123456, -0.2, 3.5)))
    line = format_line(t)
    assert line == "truth 1200000000 1235 -60000 10850 12346 -200000 -2783185"
    back = parse_line(line.encode())
    assert back.t_ns == t.t_ns
    assert back.position_mm == pytest.approx(t.position_mm, abs=0.005)
    assert back.rpy_rad[:2] == pytest.approx(t.rpy_rad[:2], abs=5e-7)
    assert back.rpy_rad[2] == pytest.approx(3.5 - 2 * math.pi, abs=5e-7)


@pytest.mark.parametrize("line", [
    b"", b"truth", b"truth 1 2 3 4 5 6", b"truth 1 2 3 4 5 6 7 8", b"progress 1 2 3 4 5 6 7",
    b"truth 1 2 3 4.5 5 6 7", b"truth 1 2 3 4 nan 6 7", b"truth 1 2 3 4 5 inf 7",
    b"truth 1 2 3 4 1e3 6 7", b"truth 1 0x10 3 4 5 6 7", b"truth 1 +2 3 4 5 6 7",
    b"truth 1 2 3 4 5 6 --7", b"truth -1 2 3 4 5 6 7", b"truth 1 2 3 4 5 6 7000001",
    b"truth 1 2 3 1000000001 5 6 7", b"truth 1 2 3 4 5 6 99999999999999999999999",
    b"truth \xff 2 3 4 5 6 7",
])
def test_a_line_that_is_not_a_truth_line_is_none(line):
    assert parse_line(line) is None


def test_the_launcher_hands_truth_lines_on_and_ignores_the_rest(tmp_path):
    from mrowa.cluster.launcher import Progress, _watch
    from mrowa.cluster.options import RunOptions
    from mrowa.cluster.world_node import RESULT_PREFIX
    script = ("import sys\n"
              "print('progress 100000000 1000000000')\n"
              "print('truth 100000000 0 50 10850 1000 -2000 3000')\n"
              "print('truth 200000000 0 oops 10850 1000 -2000 3000')\n"
              "print('first-frame')\n"
              "print('truth 200000000 -1 60 10850 0 0 -3141593')\n")
    world = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, cwd=tmp_path)
    got = []
    first, result = _watch(world, Progress(False), RESULT_PREFIX, RunOptions(), on_truth=got.append)
    world.stdout.close()
    assert first is not None and result is None          # no result line: none
    assert [t.t_ns for t in got] == [100_000_000, 200_000_000]
    assert got[0].position_mm == (0.0, 0.5, 108.5) and got[0].rpy_rad == (0.001, -0.002, 0.003)
    assert got[1].rpy_rad[2] == pytest.approx(-math.pi, abs=1e-6)


# -- the snapshot -----------------------------------------------------------------------

def live(start=(0.0, 0.0, 0.0), truth_from="the simulator (test)") -> LiveHost:
    return LiveHost(HeightMap(20.0, 9.0, start), truth_from=truth_from)


def test_the_snapshot_puts_the_truth_of_the_telemetrys_moment_beside_the_estimate():
    h = live(start=(0.0, 0.0, 170.0))
    for k in range(5):                           # 100 ms apart, the last one at 500 ms
        h.truth(Truth((k + 1) * 100_000_000, (1.0, 2.0, 108.0),
                      (math.radians(k), math.radians(-k), math.radians(175 + k))))
    h.receive(0, frame(telemetry(300, rpy=(math.radians(2.5), math.radians(-2.0), math.radians(7.0)))))
    a = h.snapshot()["attitude"]
    assert a["truth_from"] == "the simulator (test)" and a["truth_note"] is None
    e, t = a["estimate"], a["truth"]
    assert e["t_ms"] == 300 and t["t_ms"] == 300            # the sample of the same moment
    assert e["roll_deg"] == pytest.approx(2.5, abs=1e-4) and e["pitch_deg"] == pytest.approx(-2.0, abs=1e-4)
    assert e["yaw_deg"] == pytest.approx(177.0, abs=1e-4)        # 7° + the start's 170°
    assert t["roll_deg"] == pytest.approx(2.0) and t["pitch_deg"] == pytest.approx(-2.0)
    assert t["yaw_deg"] == pytest.approx(177.0)
    assert (t["x_mm"], t["y_mm"], t["z_mm"]) == (1.0, 2.0, 108.0)
    json.dumps(h.snapshot(), allow_nan=False)                              # plain JSON


def test_without_telemetry_the_latest_truth_and_without_a_truth_channel_a_note():
    h = live()
    assert h.snapshot()["attitude"]["estimate"] is None and h.snapshot()["attitude"]["truth"] is None
    h.truth(Truth(100_000_000, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    h.truth(Truth(200_000_000, (0.0, 0.0, 0.0), (0.01, 0.0, 0.0)))
    assert h.snapshot()["attitude"]["truth"]["t_ms"] == 200
    blind = live(truth_from=None)                # mrowa host --connect
    blind.receive(0, frame(telemetry(100)))
    a = blind.snapshot()["attitude"]
    assert a["truth"] is None and a["estimate"]["t_ms"] == 100
    assert "does not reach this dashboard" in a["truth_note"] and "--connect" in a["truth_note"]


def test_the_trail_keeps_the_whole_path_thinned_to_a_bound():
    h = live()
    n = 3 * feed.TRAIL_POINTS
    for k in range(n):                           # 3 mm a frame along +Y
        h.receive(0, frame(telemetry(k * 100, pose=(0.0, 3.0 * k, 100.0)), seq=k))
    trail = h.snapshot()["trail"]
    assert len(trail) <= feed.TRAIL_POINTS
    assert trail[0] == (0.0, 0.0) and trail[-1] == (0.0, 3.0 * (n - 1))
    ys = [p[1] for p in trail]
    assert ys == sorted(ys) and max(np.diff(ys)) <= 4 * 3.0 + 1e-9


def test_the_state_endpoint_serves_the_attitude_and_the_runs_end():
    h = live()
    h.receive(0, frame(telemetry(100)))
    h.truth(Truth(100_000_000, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    server = make_server(h, 0)
    serve_in_thread(server)
    try:
        req = urllib.request.Request(f"http://127.0.0.1:{server.port}/state",
                                     headers={"X-Mrowa-Token": server.token})
        s = json.loads(urllib.request.urlopen(req, timeout=HANG_S).read())
        assert s["attitude"]["truth"]["t_ms"] == 100 and s["ended"] is False
        h.end()
        assert json.loads(urllib.request.urlopen(req, timeout=HANG_S).read())["ended"] is True
    finally:
        server.shutdown()
        server.server_close()


# -- the runs ---------------------------------------------------------------------------

def hosted(tmp_path, name, with_truth):
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    sc = tmp_path / f"{name}.toml"
    sc.write_text("commands = []\n[scenario]\nduration_s = 2.0\n")
    h = live()
    h.command("forward")
    got = []
    r = twin.run(RunOptions(scenario_path=str(sc)), host=h, interactive=True,
                 truth=got.append if with_truth else None)
    return r, h, got


def test_reading_the_truth_leaves_the_hosted_run_bit_for_bit(tmp_path):
    a, ha, truths = hosted(tmp_path, "a", True)
    b, hb, none = hosted(tmp_path, "b", False)
    assert a.result["digest"] == b.result["digest"]
    assert ha.snapshot()["cells"] == hb.snapshot()["cells"] and none == []
    # the first quantum's sample, then every 100 ms of virtual time the world's own
    # sample of that gait tick
    assert [t.t_ns for t in truths] == [1_000_000] + [k * 100_000_000 for k in range(1, 21)]
    assert all(abs(t.rpy_rad[0]) < 0.05 and abs(t.rpy_rad[1]) < 0.05 for t in truths)
    # it has set off once the IMU's calibration let it (1.3 s: docs/imu.md)
    assert truths[-1].position_mm[1] - truths[0].position_mm[1] > 0.1


def test_run_dashboard_serves_the_world_process_truth_beside_the_estimate(tmp_path):
    sc = tmp_path / "short.toml"
    sc.write_text("commands = []\n[scenario]\nduration_s = 3.0\n")
    proc = subprocess.Popen([sys.executable, "-m", "mrowa", "run", str(sc), "--dashboard", "0",
                             "--realtime", "--no-progress", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        line = proc.stderr.readline()
        m = re.search(r"http://127\.0\.0\.1:(\d+)/\?token=([\w-]+)$", line.strip())
        assert m, f"no dashboard address with its token in {line!r}"
        url = f"http://127.0.0.1:{m.group(1)}/state?token={m.group(2)}"
        with pytest.raises(urllib.error.HTTPError) as refused:       # the token is asked
            urllib.request.urlopen(f"http://127.0.0.1:{m.group(1)}/state", timeout=HANG_S)
        assert refused.value.code == 403
        seen = None
        deadline = time.monotonic() + HANG_S
        while proc.poll() is None:               # until both have arrived, or the run ends
            assert time.monotonic() < deadline, f"the run has not ended after {HANG_S} s"
            try:
                a = json.loads(urllib.request.urlopen(url, timeout=HANG_S).read())["attitude"]
            except OSError:
                a = None                         # the run is ending, and its server with it
            if a and a["estimate"] and a["truth"] and a["estimate"]["t_ms"] >= 1000:
                seen = a
                break
            time.sleep(0.1)                      # the poll's period; the condition decides
        assert seen is not None, "the dashboard never showed an estimate and a truth"
        assert "world process" in seen["truth_from"]
        e, t = seen["estimate"], seen["truth"]
        assert abs(e["t_ms"] - t["t_ms"]) <= 100, seen
        for k in ("roll_deg", "pitch_deg", "yaw_deg"):
            assert abs(e[k] - t[k]) <= 2.0, seen
        out, err = proc.communicate(timeout=HANG_S)
        assert proc.returncode == 0, err[-2000:]
        assert "Traceback" not in err, err[-2000:]
        assert json.loads(out)["falls"] == 0
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=HANG_S)
