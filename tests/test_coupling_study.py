"""tools/coupling_study.py: windowed runs against their tight twins."""

import base64
import subprocess
import sys

import numpy as np
import pytest

from mrowa.tools import coupling_study


def run_tool(*args, **kw):
    return subprocess.run([sys.executable, "-m", "mrowa.tools.coupling_study", *args],
                          capture_output=True, text=True, timeout=600, **kw)


def _row(q_deg, t_ns, holds=(), distance=0.5, heading=1.0, map_rmse=2.0):
    q = np.asarray(q_deg, dtype=np.float32)
    return {"joints_deg_f32": base64.b64encode(q.tobytes()).decode(), "sample_t_ns": list(t_ns),
            "holds": [list(h) for h in holds], "distance_m": distance, "heading_deg": heading,
            "map_rmse_mm": map_rmse}


def test_compare_measures_the_joints_at_equal_time_and_at_equal_plan_time():
    t = [20_000_000 * k for k in range(6)]
    tight = np.zeros((6, 6, 3))
    tight[:, 2, 1] = np.arange(6.0)                    # leg 3's femur ramps 1° a tick
    # the windowed run is held one tick at the third: from then on a tick behind in time,
    # and in step with the tight run on the plan
    win = np.concatenate([tight[:3], tight[2:5]])
    a = _row(win, t, holds=[(t[3], 20_000_000)], distance=0.505, heading=1.5, map_rmse=2.3)
    b = _row(tight, t)
    c = coupling_study.compare(a, b)
    assert c["distance_diff_pct"] == pytest.approx(1.0)
    assert c["heading_diff_deg"] == pytest.approx(0.5)
    assert c["map_rmse_diff_mm"] == pytest.approx(0.3)
    assert c["joint_rms_worst"] == "leg 3 q2"
    assert c["joint_rms_max_deg"] == pytest.approx(np.sqrt(3 / 6))     # 1° at three of six ticks
    assert c["plan_joint_rms_max_deg"] == pytest.approx(0.0)
    assert c["ticks_compared"] == 6 and c["holds"] == 1 and c["tight_holds"] == 0


def test_a_map_missing_on_either_side_gives_no_difference():
    q = np.zeros((2, 6, 3))
    c = coupling_study.compare(_row(q, [0, 1], map_rmse=float("nan")), _row(q, [0, 1]))
    assert c["map_rmse_diff_mm"] is None and c["joint_rms_max_deg"] == 0.0


def test_the_points_are_a_tight_run_and_each_window_per_walk_and_seed():
    pts = coupling_study.points(["flat", "turn"], [2, 5], ["hold"], [1, 2])
    assert len(pts) == 2 * 2 * 3
    assert {"walk": "turn", "coupling": "tight", "seed": 2} in pts
    assert {"walk": "flat", "coupling": "windowed", "window_ms": 5, "load": "hold", "seed": 1} in pts


def test_a_short_study_compares_each_window_with_its_tight_twin(tmp_path, monkeypatch):
    """The turn cut to 1 s: a tight run and a 2 ms window, the host's map beside them."""
    monkeypatch.setitem(coupling_study.WALKS, "turn",
                        coupling_study.WALKS["turn"].replace("duration_s = 20.0", "duration_s = 1.0"))
    rep = coupling_study.sweep.run_sweep(
        coupling_study.study_point, coupling_study.points(["turn"], [2], ["hold"], [1]),
        tmp_path / "study.jsonl", jobs=1, progress=False, desc="study")
    assert rep.failed == []
    rows = {r["coupling"]: r for r in coupling_study.table_rows(rep.records)}
    assert set(rows) == {"tight", "windowed"}
    w = rows["windowed"]
    assert w["ticks_compared"] == pytest.approx(50, abs=1)          # 1 s of 50 Hz gait ticks
    assert 0.0 < w["joint_rms_max_deg"] < 1.0                     # another run, near the tight one
    assert rows["tight"]["digest"] != w["digest"]
    assert "map_cells" in w


@pytest.mark.parametrize("args, name", [
    (("--walks", "flat,hill"), "--walks"),
    (("--windows", "1"), "--windows"),
    (("--windows", "11"), "--windows"),
    (("--load", "guess"), "--load"),
    (("--contact", "feel"), "--contact"),
    (("--seeds", "x"), "--seeds"),
    (("--jobs", "two"), "--jobs"),
])
def test_bad_arguments_exit_2_naming_the_argument(args, name):
    p = run_tool(*args)
    assert p.returncode == 2 and name in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and p.stdout == ""


def test_an_unwritable_results_file_exits_2_naming_out(tmp_path):
    p = run_tool("--walks", "turn", "--windows", "2", "--out", str(tmp_path))   # a directory
    assert p.returncode == 2 and "--out" in p.stderr and "Traceback" not in p.stderr, p.stderr
