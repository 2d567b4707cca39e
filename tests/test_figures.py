"""`make figures` (tools/figures.py): every figure block in docs/ is one the tool makes,
and a deterministic figure comes back byte for byte; a block that differs is rewritten,
and --check names it; a measurement's output is kept while the code its processes
imported (and the data) is the same and re-measured when it moved; the tables read the commands' JSON as they print it."""

import json
import re
import shutil
from pathlib import Path

import pytest

from mrowa.tools import figures

DOCS = Path(figures.ROOT) / "docs"


def test_every_figure_block_in_the_docs_is_made_by_the_tool_and_each_figure_has_one():
    named = []
    for doc in sorted(DOCS.glob("*.md")):
        text = doc.read_text(encoding="utf-8")
        opened = len(re.findall(r"<!-- figure ", text))
        found = figures.blocks(text)
        assert opened == len(found) == text.count("<!-- /figure -->"), f"{doc}: a block not closed"
        for m in found:
            assert m.group("name") in figures.FIGURES, f"{doc}: unknown figure {m.group('name')}"
            assert figures.FIGURES[m.group("name")].doc == f"docs/{doc.name}"
            assert f"python -m mrowa.tools.figures {m.group('name')}" in m.group(0)
            named.append(m.group("name"))
    assert sorted(named) == sorted(figures.FIGURES)


def test_the_exact_weights_come_back_as_the_doc_has_them():
    """Every row but CRC-32's, whose streamed dual takes minutes (make figures runs it)."""
    text = (DOCS / "experiments.md").read_text(encoding="utf-8")
    block = next(m for m in figures.blocks(text) if m.group("name") == "exact-weights").group("body")
    quick = [c for c in figures.EXACT_CRCS if c not in figures.SLOW_EXACT]
    made = figures.exact_table(figures.exact_rows(quick)).splitlines()
    doc_lines = [line for line in block.splitlines() if "--slow-exact" not in line]
    assert made == doc_lines


def test_a_block_that_differs_is_named_by_check_and_rewritten_by_the_tool(tmp_path, monkeypatch):
    (tmp_path / "docs").mkdir()
    doc = tmp_path / "docs" / "experiments.md"
    shutil.copy(DOCS / "experiments.md", doc)
    monkeypatch.setitem(figures.FIGURES, "exact-weights", figures.Figure(
        "docs/experiments.md", lambda out: "| a | b |\n|---|---|\n| 1 | 2 |\n", "a stand-in"))
    assert figures.remake(["exact-weights"], check=True, root=tmp_path) == ["exact-weights"]
    assert doc.read_bytes() == (DOCS / "experiments.md").read_bytes()       # --check writes nothing
    assert figures.remake(["exact-weights"], root=tmp_path) == ["exact-weights"]
    text = doc.read_text(encoding="utf-8")
    assert "<!-- figure exact-weights: python -m mrowa.tools.figures exact-weights -->\n| a | b |\n" in text
    assert figures.remake(["exact-weights"], check=True, root=tmp_path) == []   # now the same
    assert figures.main(["nosuch"]) == 2


def test_every_measurement_is_a_command_of_the_repo_and_every_figure_names_its_own():
    for name, fig in figures.FIGURES.items():
        assert all(m in figures.MEASUREMENTS for m in fig.needs), name
    used = {m for f in figures.FIGURES.values() for m in f.needs}
    assert used == set(figures.MEASUREMENTS)
    for name, m in figures.MEASUREMENTS.items():
        # one CPU-bound process each, so --jobs says how many cores make figures takes
        assert m.argv[m.argv.index("--jobs") + 1] == "1", name


def test_a_measurement_is_kept_while_the_source_is_the_same_and_redone_when_it_moved(tmp_path, monkeypatch):
    root = tmp_path / "repo"
    (root / "tools").mkdir(parents=True)
    (root / "tools" / "thing.py").write_text("A = 1\n")
    m = figures.Measurement(("mrowa", "experiment", "crc", "--exact-only", "--crc", "CRC-8/SMBUS",
                             "--ber", "1e-3", "--jobs", "1", "--json"))
    monkeypatch.setitem(figures.MEASUREMENTS, "tiny", m)
    first = figures.outputs(["tiny"], 1, root)["tiny"]
    assert json.loads(first)[0]["hd"] == 2
    out, meta = root / figures.RESULTS / "tiny.out", root / figures.RESULTS / "tiny.meta.json"
    assert json.loads(meta.read_text())["done"] is True
    out.write_text("kept\n")                         # the kept output is what comes back
    assert figures.outputs(["tiny"], 1, root)["tiny"] == "kept\n"
    (root / "tools" / "thing.py").write_text("A = 2\n")   # the source moved:
    assert figures.outputs(["tiny"], 1, root, keep=True)["tiny"] == "kept\n"   # kept, if asked
    assert figures.outputs(["tiny"], 1, root)["tiny"] == first                  # else measured again


def test_a_run_records_the_package_files_its_processes_import_children_too(tmp_path):
    import os
    import subprocess
    import sys
    from mrowa import importlog
    env = {**os.environ, importlog.ENV: str(tmp_path)}
    subprocess.run([sys.executable, "-m", "mrowa", "experiment", "crc", "--exact-only", "--crc",
                    "CRC-8/SMBUS", "--ber", "1e-3", "--jobs", "1", "--json"],
                   check=True, capture_output=True, env=env)
    files = figures._package_files(importlog.read(str(tmp_path)), figures.ROOT)
    assert "tools/experiments/crc_experiment.py" in files and "firmware/protocol/crc.py" in files
    # the command line imports every subcommand's module, but nothing runs a walk here:
    # neither the physics, the firmware's loops nor the world's
    assert not any(f.startswith("plant/") for f in files), files
    assert not {"firmware/leg/servo.py", "firmware/master/central.py", "firmware/master/footholds.py",
                "mrowa/cluster/worldloop.py"} & set(files), files
    child = tmp_path / "child"
    child.mkdir()
    # a process that does not import the package itself, and a child of it that does
    subprocess.run([sys.executable, "-c", "import subprocess, sys; subprocess.run([sys.executable, "
                    "'-c', 'import mrowa.plant.motor'], check=True)"],
                   check=True, env={**os.environ, importlog.ENV: str(child)})
    assert figures._package_files(importlog.read(str(child)), figures.ROOT) == [
        "mrowa/__init__.py", "mrowa/importlog.py", "mrowa/native.py", "plant/__init__.py",
        "plant/motor.py"]
    # a compiled module (mrowa/native.py) is the source it was compiled from
    grand = tmp_path / "compiled"
    grand.mkdir()
    subprocess.run([sys.executable, "-c", "import mrowa.firmware.leg.pd"], check=True,
                   env={**os.environ, importlog.ENV: str(grand)})
    assert "firmware/leg/pd.py" in figures._package_files(importlog.read(str(grand)), figures.ROOT)


def test_a_kept_output_is_redone_only_when_a_file_its_run_imported_moved(tmp_path, monkeypatch):
    root = tmp_path / "repo"
    (root / "tools").mkdir(parents=True)
    for f in ("used.py", "other.py"):
        (root / "tools" / f).write_text("A = 1\n")
    m = figures.Measurement(("mrowa", "experiment", "crc", "--exact-only", "--crc", "CRC-8/SMBUS",
                             "--ber", "1e-3", "--jobs", "1", "--json"))
    monkeypatch.setitem(figures.MEASUREMENTS, "tiny", m)
    out, meta = root / figures.RESULTS / "tiny.out", root / figures.RESULTS / "tiny.meta.json"
    out.parent.mkdir(parents=True)
    out.write_text("kept\n")
    meta.write_text(json.dumps({"argv": list(m.argv), "done": True, "files": ["tools/used.py"],
                                "source": figures.source_hash(root, ["tools/used.py"])}))
    assert figures.outputs(["tiny"], 1, root)["tiny"] == "kept\n"
    (root / "tools" / "other.py").write_text("A = 2\n")     # code the run never imported
    assert figures.outputs(["tiny"], 1, root)["tiny"] == "kept\n"
    (root / "tools" / "data.toml").write_text("a = 1\n")    # data: every run may read it
    assert json.loads(figures.outputs(["tiny"], 1, root)["tiny"])[0]["hd"] == 2
    out.write_text("kept\n")
    meta.write_text(json.dumps({"argv": list(m.argv), "done": True, "files": ["tools/used.py"],
                                "source": figures.source_hash(root, ["tools/used.py"])}))
    (root / "tools" / "used.py").write_text("A = 2\n")      # code it imported
    assert json.loads(figures.outputs(["tiny"], 1, root)["tiny"])[0]["hd"] == 2


def test_a_measurement_that_fails_names_its_command(tmp_path, monkeypatch):
    monkeypatch.setitem(figures.MEASUREMENTS, "bad", figures.Measurement(
        ("mrowa", "experiment", "crc", "--crc", "NO-SUCH-CRC", "--jobs", "1")))
    with pytest.raises(RuntimeError, match=r"figure measurement bad \(mrowa experiment crc --crc NO-SUCH-CRC.*exited 2"):
        figures.outputs(["bad"], 1, tmp_path)


def _run(**k):
    base = {"sim_s": 180.0, "distance_m": 2.369, "heading_deg": 0.22, "falls": 0, "body_rise_mm": 125.8,
            "min_stability_margin_mm": -6.0, "stability_ticks": 9001, "stability_ticks_below_zero": 119,
            "stability_dips": 7, "map_rmse_mm": 1.79, "problems": [], "digest": "7688c4f0aabbccdd"}
    return {**base, **k}


def test_the_course_matrix_table_says_up_stalled_and_fell_with_the_docs_minus():
    tight = {"runs": [_run(start_mm=-10.0, seed=1), _run(start_mm=0.0, seed=1, body_rise_mm=20.0, distance_m=1.35),
                      _run(start_mm=10.0, seed=2, falls=1, distance_m=0.61, body_rise_mm=0.0)],
             "summary": {"runs": 3, "climbed": 1, "fell": 1, "margin_below_zero": 3, "ticks_below_zero": 357,
                         "dips": 21, "worst_margin_mm": -6.0, "worst_abs_heading_deg": 0.22, "mean_map_rmse_mm": 1.79}}
    windowed = {"runs": tight["runs"][:1], "summary": {**tight["summary"], "runs": 1, "fell": 0}}
    table = figures.course_matrix_table({"course-tight": json.dumps(tight), "course-windowed": json.dumps(windowed)})
    lines = table.splitlines()
    assert lines[2] == "| \u221210 mm, 1 | up; 7 (119), \u22126.0 mm, +0.2°, 1.79 mm | up; 7 (119), \u22126.0 mm, +0.2°, 1.79 mm |"
    assert lines[3].startswith("| 0, 1 (the default) | **stalled** at 1.35 m;") and lines[3].endswith("| — |")
    assert "**fell** (0.61 m)" in lines[4]
    assert lines[5].startswith("| **all** | **1 of 3 up**, 1 fell;") and "none falls" in lines[5]
    assert lines[5].count("map 1.79 mm on average") == 2
