"""The compiled hot path (mrowa/native.py, docs/native.md): loaded only while the build
matches the sources, and a run compiled is the Python source's run bit for bit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import textwrap

import pytest

from mrowa import native
from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
from mrowa.tools import native_build

from conftest import under_ci

SUFFIX = sysconfig.get_config_var("EXT_SUFFIX")


def _needs_build() -> None:
    """The build is there on a machine with a C compiler (make builds it); without one
    the test skips loudly, and under CI, where .ci/run installs gcc, it fails."""
    if native.state.loaded:
        return
    why = f"no compiled hot path in this process ({native.state.why})"
    if under_ci():
        pytest.fail(f"CI=true and {why}", pytrace=False)
    pytest.skip(why)


def _python(code: str, **env) -> str:
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                       env={**os.environ, **env}, timeout=600)
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_the_compiled_modules_are_the_ones_loaded():
    _needs_build()
    for name in native.MODULES:
        mod = sys.modules.get(name) or __import__(name, fromlist=["_"])
        assert mod.__file__.endswith(SUFFIX) and str(native.FOLDER) in mod.__file__, name
        assert native.state.sources[name].suffix == ".py"
    # what the tests and the conformance mutants patch stays a Python class
    from mrowa.firmware.leg.servo import LegFirmware
    LegFirmware.patched_here = True
    del LegFirmware.patched_here


def test_mrowa_native_0_loads_the_python_source():
    out = _python("""
        import mrowa.native as n, mrowa.firmware.leg.servo as s
        print(n.state.loaded, n.state.line(), s.__file__)""", MROWA_NATIVE="0")
    assert out.split()[:1] == ["False"] and "MROWA_NATIVE=0" in out and out.strip().endswith("servo.py")


@pytest.mark.parametrize("coupling, ber, duration", [("windowed", 1e-3, 1.5), ("tight", 0.0, 0.5)])
def test_a_run_compiled_is_the_python_sources_run_bit_for_bit(coupling, ber, duration):
    """The in-process twin here, compiled, and in a process of the Python source alone:
    every leg tick, every frame and the physics behind them give the same digest."""
    _needs_build()
    opts = dict(seed=3, duration_s=duration, coupling=coupling, ber=ber, crc="CRC-16/EN-13757")
    compiled = inprocess.run(RunOptions(**opts))["digest"]
    pure = _python(f"""
        from mrowa.cluster import inprocess
        from mrowa.cluster.options import RunOptions
        print(inprocess.run(RunOptions(**{opts!r}))["digest"])""", MROWA_NATIVE="0").strip()
    assert compiled == pure


def _fake_build(tmp_path, source_text="x = 1\n"):
    """A checkout of one source and a build of it (the extension's bytes are not read)."""
    root, folder = tmp_path / "checkout", tmp_path / "checkout" / "build" / "native"
    (root / "firmware").mkdir(parents=True)
    src = root / "firmware" / "thing.py"
    src.write_text(source_text)
    (folder / "b1").mkdir(parents=True)
    (folder / "b1" / f"mrowa.firmware.thing{SUFFIX}").write_bytes(b"")
    manifest = {"abi": native.abi(), "folder": "b1", "sources": {"firmware/thing.py": native.sha256(src)},
                "modules": {"mrowa.firmware.thing": {"extension": f"mrowa.firmware.thing{SUFFIX}",
                                                     "source": "firmware/thing.py"}}}
    (folder / native.MANIFEST).write_text(json.dumps(manifest))
    return root, folder, src, manifest


def test_a_build_of_these_sources_is_loaded(tmp_path):
    root, folder, _, _ = _fake_build(tmp_path)
    files, why = native.check(folder, root)
    assert files == {"mrowa.firmware.thing": (folder / "b1" / f"mrowa.firmware.thing{SUFFIX}",
                                              "firmware/thing.py")}, why


def test_a_source_changed_since_the_build_loads_nothing_compiled_and_names_the_file(tmp_path):
    root, folder, src, _ = _fake_build(tmp_path)
    src.write_text("x = 2\n")
    assert native.check(folder, root) == (
        None, "firmware/thing.py changed since the native build (make rebuilds it)")
    src.unlink()
    assert native.check(folder, root)[0] is None


@pytest.mark.parametrize("spoil, says", [
    (lambda m: m.update(abi="cpython 3.0.0 .so"), "the native build is for cpython 3.0.0 .so"),
    (lambda m: m.update(folder="../elsewhere"), "unreadable"),
    (lambda m: m["modules"]["mrowa.firmware.thing"].update(extension="../x" + SUFFIX), "unreadable"),
    (lambda m: m["modules"]["mrowa.firmware.thing"].update(extension="thing.py"), "unreadable"),
    (lambda m: m["modules"]["mrowa.firmware.thing"].update(source="firmware/other.py"), "unreadable"),
    (lambda m: m.pop("sources"), "unreadable"),
])
def test_a_manifest_that_is_not_this_builds_loads_nothing_and_says_why(tmp_path, spoil, says):
    root, folder, _, manifest = _fake_build(tmp_path)
    spoil(manifest)
    (folder / native.MANIFEST).write_text(json.dumps(manifest))
    files, why = native.check(folder, root)
    assert files is None and says in why


def test_a_missing_extension_or_manifest_loads_nothing(tmp_path):
    root, folder, _, _ = _fake_build(tmp_path)
    (folder / "b1" / f"mrowa.firmware.thing{SUFFIX}").unlink()
    assert "is missing" in native.check(folder, root)[1]
    (folder / native.MANIFEST).write_text("{not json")
    assert "unreadable" in native.check(folder, root)[1]
    (folder / native.MANIFEST).unlink()
    assert native.check(folder, root) == (None, "no native build (make builds it)")


def test_the_build_hashes_every_package_module_the_compiled_ones_import():
    """The types mypyc compiled against come from the modules imported: an edit to one
    of those, not only to a compiled module, makes the build stale."""
    read = native_build.sources_read()
    for name in native.MODULES:
        assert native_build.source_file(name).relative_to(native.ROOT).as_posix() in read
    # servo.py imports kinematics (IK at touchdown) and the leg's command types
    assert {"firmware/kinematics.py", "firmware/leg/commands.py", "mrowa/native.py"} <= set(read)
    assert "host/twin.py" not in read


def test_without_a_compiler_the_build_is_skipped_with_a_note_and_exit_0(monkeypatch, capsys):
    """make goes on: the runs use the Python source, and the note says why."""
    before = (native.FOLDER / native.MANIFEST).stat().st_mtime_ns if (native.FOLDER / native.MANIFEST).exists() else None
    monkeypatch.setattr(native_build, "_up_to_date", lambda sources: False)
    monkeypatch.setattr(native_build, "_toolchain", lambda: "no C compiler (cc)")
    assert native_build.build() == 0
    err = capsys.readouterr().err
    assert "native build: skipped, no C compiler (cc); runs use the Python source" in err
    after = (native.FOLDER / native.MANIFEST).stat().st_mtime_ns if (native.FOLDER / native.MANIFEST).exists() else None
    assert after == before                      # nothing staged, nothing written
