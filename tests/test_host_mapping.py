"""The terrain map from foot touchdowns, through the whole real pipeline: leg statuses
-> the master's odometry and host link -> COBS/CRC frames over the emulated UART -> the
host's mapper; and the link surviving injected UART corruption (docs/host-link.md)."""

import numpy as np
import pytest

from mrowa.bus.uart import UartFaultSpec
from mrowa.cluster.options import RunOptions
from mrowa.firmware.protocol import host_messages as M
from mrowa.host import twin
from mrowa.host.mapper import HeightMap, touchdowns_from_ground_truth
from mrowa.host.session import HostSessionConfig, ScriptedHost
from mrowa.plant import terrain


@pytest.fixture(scope="module")
def default_run(default_course):
    return default_course                       # the whole course (tests/conftest.py)


def test_default_scenario_map_within_5_mm(default_run):
    r, out = default_run
    s = r.summary
    assert s["map_rmse_mm"] <= 5.0, s           # every cell walked, the step's edge too
    assert s["map_cells"] >= 200                # the whole course (tests/test_localisation.py)
    # every landing the master's footholds saw, and the six feet it starts on, reach the
    # host as touchdowns, and none is lost on the way
    assert s["touchdowns"] >= len(r.master.unit.footholds.touchdowns) + 6
    assert s["touchdowns_lost"] == 0
    assert s["master_rx_dropped"] == 0 and s["host_rx_dropped"] == 0
    for name in ("map.png", "map_error.png", "map.npy"):
        assert (out / name).stat().st_size > 0
    stack = np.load(out / "map.npy")
    assert stack.shape[0] == 3 and np.nansum(stack[1]) == s["touchdowns"] - s["touchdowns_untrusted"]


def test_map_from_true_touchdowns_bounds_the_mapper_alone(default_run):
    """Fed the world's true foot centres at contact rising edges, the mapper's own error
    (cell quantisation, the step's edge) is small; the pipeline's extra is odometry."""
    _r, out = default_run
    gt = dict(np.load(out / "ground_truth.npz"))
    m = HeightMap(20.0, 9.0)
    for _t, _leg, p in touchdowns_from_ground_truth(gt):
        m.add(p)
    c = m.compare(terrain.default())
    assert c["map_rmse_mm"] < 1.5 and c["map_cells"] > 200
    assert c["map_rmse_mm"] < _r.summary["map_rmse_mm"]


def test_height_map_cells_keep_mean_count_spread():
    m = HeightMap(10.0, 9.0)
    for z in (19.0, 21.0, 23.0):
        m.add((5.0, 5.0, z))
    m.add((15.0, 5.0, 9.0), pose_ok=False)
    a = m.arrays()
    assert a["count"].sum() == 3 and m.rejected == 1
    assert a["mean_mm"][0, 0] == pytest.approx(12.0)
    assert a["spread_mm"][0, 0] == pytest.approx(np.std([10.0, 12.0, 14.0]))


IDLE = 'commands = []\n[scenario]\nduration_s = 9\n'


def corrupted_session():
    return HostSessionConfig(
        commands=((500_000_000, M.HostCommand(M.DRIVE, step_mm=30.0)),),
        faults=(UartFaultSpec("byte_error", 0.02, start_s=2.0, end_s=4.0),      # both ways
                UartFaultSpec("byte_error", 0.5, ("to_master",), start_s=5.0, end_s=7.0)))


def run_corrupted(tmp_path):
    sc = tmp_path / "idle.toml"
    sc.write_text(IDLE)
    y = []
    host = ScriptedHost(corrupted_session(), on_message=lambda m: y.append(
        (m.t_ms, m.pose_mm[1], bool(m.flags & M.F_DRIVE))) if isinstance(m, M.Telemetry) else None)
    return twin.run(RunOptions(scenario_path=str(sc)), host=host), y


@pytest.fixture(scope="module")
def corrupted(tmp_path_factory):
    return run_corrupted(tmp_path_factory.mktemp("uart"))


def test_uart_corruption_counted_dropped_and_policy_kept(corrupted):
    r, tel = corrupted
    s = r.summary
    inj = s["uart"]["injected"]
    assert inj["to_host"]["byte_error"] > 10 and inj["to_master"]["byte_error"] > 10
    assert s["host_rx_dropped"] > 0 and s["master_rx_dropped"] > 0       # counted, both sides
    # 2-4 s at 2 % byte errors: frames lost, the drive command stays in force
    during = [(t, y) for t, y, d in tel if 2000 <= t <= 4000]
    assert during and all(d for t, _y, d in tel if 1000 <= t <= 4500)
    # still walking (~30 mm/s) between the telemetry frames that got through (which
    # ones do is the byte errors' draw: measured 14.3 mm from 3.1 s to 4.0 s, 16 mm/s)
    (t0, y0), (t1, y1) = during[0], during[-1]
    assert t1 - t0 >= 300 and (y1 - y0) / (t1 - t0) * 1000 > 8.0, during   # not stopped
    # 5-7 s: the host's PINGs are destroyed -> the heartbeat times out -> the robot stops
    log = dict((name, t) for t, name in r.master.link.log)
    assert 5.5e9 < log["drive-timeout"] < 7.0e9
    after = [(t, y) for t, y, d in tel if t >= log["drive-timeout"] / 1e6 + 2500]
    assert after and not any(d for t, _y, d in tel if t > log["drive-timeout"] / 1e6)
    assert after[-1][1] - after[0][1] < 1.0          # standing still


def test_corrupted_session_is_deterministic(corrupted, tmp_path):
    a, ta = corrupted
    b, tb = run_corrupted(tmp_path)
    assert ta == tb and a.summary["uart"] == b.summary["uart"]
    assert a.result["digest"] == b.result["digest"]


def test_a_scenarios_host_table_is_the_session(tmp_path):
    sc = tmp_path / "session.toml"
    sc.write_text('commands = []\n[scenario]\nduration_s = 5\n'
                  '[host]\n[[host.commands]]\nat_s = 0.5\nwalk_mm = 60.0\n')
    r = twin.run(RunOptions(scenario_path=str(sc)))
    assert r.master.link.log == [(520_000_000, "walk")]     # the first gait tick after 0.5 s
    assert r.master.unit.planner.commanded_mm_rad[1] == pytest.approx(60.0)
    x, y = r.master.link.odometry.pose()[:2]
    truth = r.result["displacement_mm"]                       # the world's, start frame
    assert abs(truth[1] - 60.0) < 5.0
    assert abs(y - truth[1]) < 1.0 and abs(x - truth[0]) < 1.0  # the master's own estimate
