"""tools/map_drift.py: its measurements read the run and leave it as it is, and what they
report is what the run did."""

import json

import pytest

from mrowa.tools import map_drift


def test_the_measured_run_is_the_plain_run_and_its_frames_match_the_world(capsys, tmp_path):
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    from mrowa.tools.coupling_study import WALKS
    assert map_drift.main(["--windows", "1,10", "--duration", "3", "--json"]) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [r["window_ms"] for r in rows] == [1, 10]
    sc = tmp_path / "flat.toml"
    sc.write_text(WALKS["flat"] + "[cluster]\ncoupling = \"windowed\"\nwindow_ms = 10\n")
    plain = twin.run(RunOptions(scenario_path=str(sc), seed=1, duration_s=3.0))
    assert rows[1]["digest"] == plain.result["digest"]          # wrapped, not moved
    assert rows[1]["map_rmse_mm"] == pytest.approx(plain.summary["map_rmse_mm"])
    # a frame is taken 1 ms into a window: the leg's joints are the world's, near enough
    assert abs(rows[1]["frame_dz_mm"]["mean"]) < 0.01 and rows[1]["frame_dz_mm"]["sd"] < 0.01
    assert rows[0]["frame_dz_mm"] is None                        # tight: no prediction
    for r in rows:
        assert r["touchdowns"] > 0 and len(r["mapped_by_sixth_mm"]) == 6
        assert 0.0 < r["sink_mm"] < 0.5                          # the sphere rests on the floor
        assert all(abs(v) < 2.0 for v in r["mapped_by_sixth_mm"])  # mapped near the truth


def test_the_prototype_splits_windows_and_bad_windows_exit_2(capsys):
    assert map_drift.main(["--windows", "10", "--fine-ms", "2", "--duration", "3", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert 0.0 < r["fine_share"] < 1.0 and r["exchanges"] > 300     # 3 s of 10 ms windows: 300
    assert map_drift.main(["--windows", "0"]) == 2
    assert "--windows" in capsys.readouterr().err
