"""The generic sweep runner: JSONL as points finish, resume, local pool, Dask."""

import json
import re
import subprocess
import sys

import pytest

from mrowa.errors import InputError
from mrowa.tools.experiments import sweep
from mrowa.tools.experiments.crc_experiment import crc_point


def cheap_points(n_bers=3, crcs=("CRC-8/SMBUS", "CRC-16/XMODEM")):
    bers = [1e-2, 3e-3, 1e-3, 3e-4][:n_bers]
    return [{"crc": c, "data_bits": 120, "channel": "bsc", "ber": b, "frames": 20_000,
             "codec_frames": 50, "strat_samples": 0, "seed": 3, "exact_only": False} for c in crcs for b in bers]


def strip(records):
    return [(r["key"], r["result"]) for r in records]


def test_grid_and_keys():
    g = sweep.grid(crc=["a", "b"], ber=[1, 2, 3])
    assert len(g) == 6 and g[0] == {"crc": "a", "ber": 1} and g[-1] == {"crc": "b", "ber": 3}
    assert sweep.point_key({"a": 1, "b": 2}) == sweep.point_key({"b": 2, "a": 1})
    with pytest.raises(InputError, match="empty"):
        sweep.grid(crc=[])
    with pytest.raises(InputError, match="twice"):
        sweep.run_sweep(crc_point, [cheap_points()[0]] * 2, jobs=1)


def test_results_written_as_they_finish(tmp_path):
    out = tmp_path / "r.jsonl"
    seen = []

    def on_result(rec):
        lines = out.read_text().splitlines()       # already on disk when reported
        seen.append(len(lines))
        assert json.loads(lines[-1])["key"] == rec["key"]

    pts = cheap_points()
    rep = sweep.run_sweep(crc_point, pts, out, jobs=1, on_result=on_result)
    assert seen == list(range(1, len(pts) + 1))
    assert rep.ran == len(pts) and rep.skipped == 0 and not rep.failed
    assert [r["params"] for r in rep.records] == pts            # grid order in the report


def test_resume_skips_finished_points(tmp_path):
    out = tmp_path / "r.jsonl"
    pts = cheap_points()
    first = sweep.run_sweep(crc_point, pts[:4], out, jobs=1)
    assert first.ran == 4
    with out.open("a") as f:                       # a crash mid-write leaves a torn line
        f.write('{"key": "torn')
    ran = []
    second = sweep.run_sweep(crc_point, pts, out, jobs=1, on_result=ran.append)
    assert second.skipped == 4 and second.ran == len(pts) - 4
    assert {r["key"] for r in ran} == {sweep.point_key(p) for p in pts[4:]}
    assert strip(second.records[:4]) == strip(first.records)
    third = sweep.run_sweep(crc_point, pts, out, jobs=1)
    assert third.ran == 0 and third.skipped == len(pts)
    assert strip(third.records) == strip(second.records)
    lines = [json.loads(line) for line in out.read_text().splitlines() if line.startswith('{"')
             and line.endswith("}")]
    assert len(lines) == len(pts)


def test_failed_points_are_recorded_and_rerun(tmp_path):
    out = tmp_path / "r.jsonl"
    pts = cheap_points(1) + [{**cheap_points(1)[0], "crc": "NO-SUCH-CRC"}]
    rep = sweep.run_sweep(crc_point, pts, out, jobs=1)
    assert len(rep.failed) == 1 and "NO-SUCH-CRC" in rep.failed[0]["error"]
    again = sweep.run_sweep(crc_point, pts, out, jobs=1)
    assert again.skipped == len(pts) - 1 and again.ran == 1      # only the failure re-runs


def test_local_pool_equals_inline(tmp_path):
    pts = cheap_points()
    inline = sweep.run_sweep(crc_point, pts, tmp_path / "a.jsonl", jobs=1)
    pool = sweep.run_sweep(crc_point, pts, tmp_path / "b.jsonl", jobs=2)
    assert strip(pool.records) == strip(inline.records)
    assert len((tmp_path / "b.jsonl").read_text().splitlines()) == len(pts)


def test_dask_local_cluster(tmp_path):
    import dask
    import distributed          # a dependency (pyproject.toml): missing is a failure, not a skip
    # port 0: the kernel picks a free one as it binds (a port looked up first could be
    # taken by another process before the scheduler binds it)
    # Dask's scratch space and its locks in the test's folder, not the shared /tmp
    with dask.config.set({"temporary-directory": str(tmp_path / "dask")}), \
            distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                     host="127.0.0.1", scheduler_port=0,
                                     dashboard_address=None) as cluster:
        assert re.fullmatch(r"tcp://127\.0\.0\.1:\d+", cluster.scheduler_address)
        pts = cheap_points()
        out = tmp_path / "d.jsonl"
        rep = sweep.run_sweep(crc_point, pts, out, scheduler=cluster.scheduler_address)
        inline = sweep.run_sweep(crc_point, pts, None, jobs=1)
        assert strip(rep.records) == strip(inline.records)
        # the CLI path on the same cluster resumes from the file the library wrote
        proc = subprocess.run([sys.executable, "-m", "mrowa", "experiment", "crc",
                               "--crc", "CRC-8/SMBUS,CRC-16/XMODEM", "--ber", "1e-2,3e-3,1e-3,3e-4",
                               "--frames", "20000", "--codec-frames", "50",
                               "--strat-samples", "0", "--seed", "3", "--out", str(out),
                               "--scheduler", cluster.scheduler_address, "--json"],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        rows = json.loads(proc.stdout)
        assert len(rows) == 8
        assert len(out.read_text().splitlines()) == 8          # 6 + the 2 new points
    with pytest.raises(InputError, match="scheduler"):
        sweep.run_sweep(crc_point, pts[:1], None, scheduler="localhost:1")
