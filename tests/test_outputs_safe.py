"""Output files written whole or not at all (mrowa/outfiles.py): a temporary name in the
same folder, renamed when complete; a full disk stops the run (or the command) with one
line naming the file, exit 1, and nothing half-written under a final name."""

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
from mrowa.errors import OutputError
from mrowa.outfiles import StreamFile, replacing, temporary_name

FLAT = """
[scenario]
name = "short"
duration_s = {duration}
[terrain]
cell_mm = 10.0
x_range_mm = [-600.0, 600.0]
y_range_mm = [-400.0, 1000.0]
base_depth_mm = 50.0
[[commands]]
at_s = 0.2
walk_mm = 60.0
"""


def enospc():
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


# -- the pieces -----------------------------------------------------------------------

def test_a_stream_is_under_its_name_only_once_committed(tmp_path):
    final = tmp_path / "frames.jsonl"
    f = StreamFile(final)
    f.write("one\n")
    assert not final.exists() and temporary_name(final).exists()
    assert temporary_name(final).parent == tmp_path and temporary_name(final).name.startswith(".")
    f.commit()
    assert final.read_text() == "one\n" and sorted(os.listdir(tmp_path)) == ["frames.jsonl"]


def test_a_stream_that_cannot_write_gives_up_and_says_which_file(tmp_path, monkeypatch):
    final = tmp_path / "bus.vcd"
    f = StreamFile(final)
    f.write("head\n")

    def full(text):
        raise enospc()
    monkeypatch.setattr(f.f, "write", full)
    f.write("more\n")                       # never raises: the owner looks at .error
    assert f.error == f"cannot write {final}: No space left on device"
    f.write("after\n")
    assert os.listdir(tmp_path) == []       # the temporary file is gone too
    with pytest.raises(OutputError, match="bus.vcd: No space left on device"):
        f.commit()
    assert os.listdir(tmp_path) == []


def test_replacing_renames_when_whole_and_removes_on_any_error(tmp_path):
    final = tmp_path / "plot.png"
    with replacing(final) as tmp:
        assert tmp.endswith(".png") and Path(tmp).parent == tmp_path
        Path(tmp).write_text("png")
    assert final.read_text() == "png" and os.listdir(tmp_path) == ["plot.png"]
    with pytest.raises(OutputError) as e:
        with replacing(tmp_path / "b.png") as tmp:
            Path(tmp).write_text("half")
            raise enospc()
    assert str(e.value) == f"cannot write {tmp_path / 'b.png'}: No space left on device"
    with pytest.raises(KeyError):
        with replacing(tmp_path / "c.png") as tmp:
            Path(tmp).write_text("half")
            raise KeyError("a bug")
    assert os.listdir(tmp_path) == ["plot.png"]


def test_the_sweeps_results_file_keeps_whole_lines_only(tmp_path, monkeypatch):
    from mrowa.tools.experiments import sweep
    out = tmp_path / "results.jsonl"
    w = sweep._Writer(out)
    w.write({"key": "a", "status": "ok"})
    real = os.write

    def half_then_full(fd, data):
        real(fd, bytes(data[: len(data) // 2]))
        raise enospc()
    monkeypatch.setattr(sweep.os, "write", half_then_full)
    with pytest.raises(OutputError, match="results.jsonl: No space left on device"):
        w.write({"key": "b", "status": "ok"})
    monkeypatch.undo()
    assert out.read_text() == '{"key": "a", "status": "ok"}\n'
    assert list(sweep.read_results(out)) == ["a"]


# -- a run ----------------------------------------------------------------------------

def test_a_trace_that_fails_mid_run_stops_it_and_leaves_nothing(tmp_path, monkeypatch):
    """The in-process twin (the eight processes' run bit for bit): bus.vcd fails on its
    50th write; the run stops at the window's end, both traces are given up."""
    sc = tmp_path / "short.toml"
    sc.write_text(FLAT.format(duration=2.0))
    out = tmp_path / "out"
    out.mkdir()
    writes = {"n": 0}
    real = StreamFile.write

    def write(self, text):
        if self.path.name == "bus.vcd":
            writes["n"] += 1
            if writes["n"] == 50 and self.f is not None:
                return self._fail(enospc())
        return real(self, text)
    monkeypatch.setattr(StreamFile, "write", write)
    r = inprocess.run(RunOptions(scenario_path=str(sc), out_dir=str(out), vcd=True))
    assert len(r["problems"]) == 1, r["problems"]
    p = r["problems"][0]
    assert p.startswith(f"cannot write {out / 'bus.vcd'}: No space left on device: the run "
                        "stopped at t = "), p
    assert r["sim_s"] < 2.0 and r["files"] == {}
    assert os.listdir(out) == []


def test_a_file_that_fails_at_the_end_leaves_the_whole_ones_and_writes_no_more(tmp_path,
                                                                             monkeypatch):
    from mrowa.plant.world import GroundTruthLog
    sc = tmp_path / "short.toml"
    sc.write_text(FLAT.format(duration=1.0))
    out = tmp_path / "out"
    out.mkdir()

    def save_npz(self, path, terrain=None):
        Path(path).write_bytes(b"half")
        raise enospc()
    monkeypatch.setattr(GroundTruthLog, "save_npz", save_npz)
    r = inprocess.run(RunOptions(scenario_path=str(sc), out_dir=str(out), vcd=True))
    assert r["problems"] == [f"cannot write {out / 'ground_truth.npz'}: No space left on "
                             "device: the run's remaining files were not written"]
    assert sorted(r["files"]) == ["frames", "vcd"]          # closed whole before
    assert sorted(os.listdir(out)) == ["bus.vcd", "frames.jsonl"]
    last = (out / "frames.jsonl").read_text().splitlines()[-1]
    assert json.loads(last)["t_ns"] > 0


# -- a full disk, for real: a 200 KiB tmpfs in a user and mount namespace ------------

UNSHARE = ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c"]


def in_tmpfs(folder: Path, script: str, size: str = "200k") -> subprocess.CompletedProcess:
    """`script` with a tmpfs of `size` mounted on `folder` (only this process sees it)."""
    folder.mkdir(exist_ok=True)
    return subprocess.run(UNSHARE + [f"mount -t tmpfs -o size={size} none '{folder}' && {script}"],
                          capture_output=True, text=True, timeout=600)


@pytest.fixture
def tmpfs_allowed(tmp_path):
    probe = in_tmpfs(tmp_path / "probe", "true", "4k") if shutil.which("unshare") else None
    if probe is None or probe.returncode != 0:
        why = ("NO USER+MOUNT NAMESPACE (unshare --user --map-root-user --mount; mount -t "
               f"tmpfs): the full-disk test did not run ({probe.stderr.strip() if probe else 'no unshare'})")
        if os.environ.get("CI") == "true":
            pytest.fail(why)
        pytest.skip("SKIPPED LOUDLY: " + why)


def test_a_run_onto_a_full_disk_exits_1_naming_the_file_and_leaves_nothing(tmp_path,
                                                                         tmpfs_allowed):
    sc = tmp_path / "short.toml"
    sc.write_text(FLAT.format(duration=3.0))
    full, listing = tmp_path / "full", tmp_path / "listing"
    p = in_tmpfs(full, f"{sys.executable} -m mrowa run '{sc}' --out '{full}' --vcd "
                       f"--duration 2 --json --no-progress; rc=$?; ls -A '{full}' > '{listing}'; "
                       "exit $rc")
    assert p.returncode == 1, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0], p.stderr
    assert f"cannot write {full}/bus.vcd" in lines[0] or f"cannot write {full}/frames.jsonl" in lines[0]
    r = json.loads(p.stdout)
    assert r["files"] == {} and any("the run stopped at t = " in x for x in r["problems"])
    assert listing.read_text() == ""        # nothing under a final name, no temporary file


@pytest.mark.parametrize("argv, name", [
    (["gait", "--steps", "4", "--plot", "{d}/gait.png"], "gait.png"),
    (["experiment", "crc", "--exact-only", "--crc", "CRC-8/SMBUS", "--ber", "1e-3",
      "--plot", "{d}/pud.png", "--no-progress"], "pud.png"),
    (["conformance", "--case", "power_on", "--no-master", "--junit", "{d}/report.xml"],
     "report.xml"),
])
def test_a_command_onto_a_full_disk_exits_1_naming_the_file(tmp_path, tmpfs_allowed, argv, name):
    full, listing = tmp_path / "full", tmp_path / "listing"
    args = " ".join(f"'{a.format(d=full)}'" for a in argv)
    p = in_tmpfs(full, f"(head -c 300k /dev/zero > '{full}/filler' 2>/dev/null || true); "
                       f"{sys.executable} -m mrowa {args} > /dev/null; rc=$?; "
                       f"ls -A '{full}' > '{listing}'; exit $rc")
    assert p.returncode == 1, (p.returncode, p.stderr[-2000:])
    assert p.stderr.strip() == (f"mrowa {argv[0]}: cannot write {full}/{name}: No space left "
                                "on device"), p.stderr
    assert listing.read_text().split() == ["filler"]
