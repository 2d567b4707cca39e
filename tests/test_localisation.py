"""Issue 14: the localisation module at work on the default course — the attitude the
master estimates, the body it keeps level, and the height map of the whole course the
host builds from the touchdowns (docs/imu.md, docs/host-link.md H6.1, H8)."""

import json
import math

import numpy as np
import pytest

from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
from mrowa.plant import terrain

STEP_Y, RAMP_Y0, RAMP_Y1 = 600.0, 1200.0, 1800.0     # the default terrain's features


def map_of(out):
    stack = np.load(out / "map.npy")
    axes = np.load(out / "map_axes.npy")
    return stack, axes


def test_the_course_is_walked_with_the_body_level_and_the_attitude_known(default_course):
    r, _out = default_course
    s = r.result
    assert s["falls"] == 0 and s["problems"] == [], s["problems"]
    assert s["body_rise_mm"] > 120.0                          # up on the plateau
    assert s["attitude_rms_deg"] <= 1.0, s["attitude_rms_deg"]
    assert s["attitude_ticks"] > 0.95 * s["stability_ticks"]  # the whole walk, not a part
    assert s["body_tilt_ramp_max_deg"] <= 2.0, s["body_tilt_ramp_max_deg"]
    assert s["body_tilt_max_deg"] <= 3.0


def test_the_map_covers_the_whole_course_against_the_worlds_terrain(default_course):
    r, out = default_course
    stack, axes = map_of(out)
    cell = axes[0]
    mean, count = stack[0], stack[1]
    ny, nx = mean.shape
    xs, ys = axes[1:1 + nx], axes[1 + nx:]
    gx, gy = np.meshgrid(xs, ys)
    t = terrain.default()
    walked = count > 0
    edge = t.edge_mask(gx, gy, cell / 2, 9.0)
    err = (mean - t.height_mm(gx, gy))[walked & ~edge]
    assert np.sqrt(np.mean(err ** 2)) <= 5.0                    # every cell, the edge's aside
    assert (walked & edge).sum() <= 0.05 * walked.sum()         # ... and those are few
    for name, lo, hi in (("flat floor", -1e9, STEP_Y), ("step", STEP_Y, RAMP_Y0),
                         ("ramp", RAMP_Y0, RAMP_Y1), ("plateau", RAMP_Y1, 1e9)):
        n = int((walked & ~edge & (gy >= lo) & (gy < hi)).sum())
        assert n >= 20, f"{name}: {n} cells"
    # the summary's figures are the same map's
    s = r.summary
    assert s["map_cells"] == int(walked.sum())
    assert s["map_rmse_off_edges_mm"] == pytest.approx(np.sqrt(np.mean(err ** 2)))
    assert s["touchdowns_untrusted"] == 0                       # nothing left out


def test_the_step_and_the_ramp_read_off_the_map(default_course):
    """Fitted from the map alone: the step's height, the ramp's slope."""
    r, _out = default_course
    m = r.map
    flat = m.profile(0.0, STEP_Y - 40.0)
    top = m.profile(STEP_Y + 40.0, RAMP_Y0 - 20.0)
    ramp = m.profile(RAMP_Y0 + 40.0, RAMP_Y1 - 40.0)
    assert flat[2] >= 10 and top[2] >= 10 and ramp[2] >= 10
    y_mid = 0.5 * (STEP_Y + 40.0 + RAMP_Y0 - 20.0)
    step_mm = (top[0] + top[1] * y_mid) - (flat[0] + flat[1] * y_mid)
    assert step_mm == pytest.approx(20.0, abs=3.0)
    assert math.degrees(math.atan(ramp[1])) == pytest.approx(10.0, abs=1.0)


def test_the_imu_is_on_cs6_of_the_wire(default_course):
    """Its transfers are booked like the legs': in the ledger, and in the frame log with
    its words decoded."""
    r, out = default_course
    led = r.result["ledger"]["imu"]
    assert led["miso"]["frames"] > 2 * 50 * r.result["sim_s"] * 0.95       # two bursts a tick
    assert led["miso"]["clean_rejected"] == 0 and led["mosi"]["corrupted_accepted"] == 0
    n, bursts = 0, 0
    with open(out / "frames.jsonl", encoding="utf-8") as f:
        for line in f:
            row = json.loads(line)
            if row["cs"] == 6:
                n += 1
                if row["decoded"]["mosi"] == ["burst"]:
                    bursts += 1
                    regs = [w["register"] for w in row["decoded"]["miso"][1:]]
                    assert regs[:4] == ["SUPPLY_OUT", "XGYRO_OUT", "YGYRO_OUT", "ZGYRO_OUT"]
    assert n == led["miso"]["frames"] and bursts > 0.95 * n


def test_levelling_off_lets_the_body_follow_the_ramp(tmp_path):
    """The same robot without levelling, from the step's top up the ramp: the body
    tilts with the ground (docs/imu.md has both runs over the whole course)."""
    sc = tmp_path / "ramp.toml"
    sc.write_text('[scenario]\nduration_s = 40\n[start]\ny_mm = 1100.0\n'
                  '[[commands]]\nat_s = 0.5\nwalk_mm = 420.0\ngait = "wave"\n'
                  '[master]\nlevelling = false\n')
    r = inprocess.run(RunOptions(scenario_path=str(sc)))
    assert r["falls"] == 0
    # the ramp's 10°, where levelling holds the whole course within 2° (measured 10.2°)
    assert 8.0 <= r["body_tilt_ramp_max_deg"] <= 12.0, r["body_tilt_ramp_max_deg"]
    assert r["attitude_rms_deg"] <= 1.0          # the IMU's estimate holds either way


def test_bit_errors_on_the_bus_reach_the_imu_and_the_attitude_holds(tmp_path):
    r = inprocess.run(RunOptions(duration_s=8.0, ber=1e-3, seed=3))
    imu = r["ledger"]["imu"]
    assert imu["miso"]["corrupted_rejected"] > 50               # detected by the pair check
    assert imu["miso"]["corrupted_accepted"] <= 0.1 * imu["miso"]["corrupted_rejected"]
    assert imu["mosi"]["corrupted_accepted"] + imu["mosi"]["corrupted_rejected"] > 0
    assert r["attitude_rms_deg"] <= 1.0 and r["falls"] == 0
    reasons = {k: v for k, v in r["ledger"]["reasons"].items() if k.startswith("imu miso")}
    assert sum(reasons.values()) == imu["miso"]["corrupted_rejected"] + imu["miso"]["clean_rejected"]


def test_a_pose_command_poses_the_body_with_the_signs_it_names(tmp_path):
    """Issue 14: roll 6°, pitch 4°, height +15 mm put the world's body at +6°, +4° and
    15 mm higher (before, every sign came out against its name)."""
    sc = tmp_path / "pose.toml"
    sc.write_text('[scenario]\nduration_s = 4\n[[commands]]\nat_s = 0.5\n'
                  'pose = { roll_deg = 6.0, pitch_deg = 4.0, height_mm = 15.0 }\n')
    lp = inprocess.loop(RunOptions(scenario_path=str(sc)))
    r = lp.run()
    assert r["problems"] == []
    first, last = lp.stats.samples[0][1], lp.stats.samples[-1][1]
    roll, pitch, _ = last.body_rpy_rad
    z = float(last.body_position_mm[2]) - float(first.body_position_mm[2])
    # within the gears' friction band, where a joint comes to rest depends on how it got
    # there: the joints rest up to 4 counts (0.35°) off their seeks in either coupling,
    # which tilts the body by as much; measured roll, pitch 6.01°, 4.09° tight, 6.01°,
    # 4.33° windowed at 5 ms, 6.18°, 4.13° at 10 ms
    assert math.degrees(roll) == pytest.approx(6.0, abs=0.4)
    assert math.degrees(pitch) == pytest.approx(4.0, abs=0.4)
    assert z == pytest.approx(15.0, abs=1.0)


def test_a_command_before_the_imus_calibration_waits_for_it(tmp_path):
    """A turn due at 0.2 s, before the IMU's 50 standing readings (they begin at 0.32 s):
    the walk waits for them, so the heading starts at the start's. (Before, the walk set
    off uncalibrated at 1.2 s and the IMU calibrated at the next standing pause, taking
    the turned heading for 0, 19° off from there on.)"""
    sc = tmp_path / "turns.toml"
    sc.write_text('[scenario]\nduration_s = 6\n'
                  '[[commands]]\nat_s = 0.2\nturn_deg = 20.0\n'
                  '[[commands]]\nat_s = 3.5\nturn_deg = 20.0\n')
    lp = inprocess.loop(RunOptions(scenario_path=str(sc)))
    r = lp.run()
    assert r["problems"] == [] and r["falls"] == 0
    assert abs(r["heading_deg"] - 40.0) <= 5.0, r["heading_deg"]
    first_estimate_ns = lp.stats.attitude_err[0][0]
    assert first_estimate_ns <= 1_400_000_000, first_estimate_ns
    assert r["heading_rms_deg"] <= 1.0, r["heading_rms_deg"]
