"""The install a fresh clone's `make` runs: no setuptools warning (issue 19), and the
package's subpackages the same files whether Python starts in the checkout or elsewhere."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# what an editable wheel is built from: pyproject.toml's package-dir folders and the backend
SOURCE = ("pyproject.toml", "README.md", "buildsys", "mrowa", "firmware", "bus", "plant",
          "host", "tools")


def source_copy(tmp_path: Path) -> Path:
    """The tree a clone holds, in this test's own folder (the build writes mrowa.egg-info)."""
    copy = tmp_path / "clone"
    copy.mkdir()
    for name in SOURCE:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, copy / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(src, copy / name)
    return copy


def build_editable(copy: Path, backend: str, out: Path) -> subprocess.CompletedProcess:
    """A PEP 660 editable build as pip's hook runner makes it: the backend imported from its
    backend-path, warnings shown every time they are raised."""
    pytest.importorskip("setuptools", reason="SETUPTOOLS IS NOT IN THIS PYTHON, so the build was not tried")
    code = ("import sys; sys.path.insert(0, 'buildsys'); import importlib; "
            f"b = importlib.import_module({backend!r}); print(b.build_editable({str(out)!r}))")
    out.mkdir(exist_ok=True)
    return subprocess.run([sys.executable, "-W", "always", "-c", code], cwd=copy,
                          capture_output=True, text=True, check=True)


def test_the_editable_install_prints_no_setuptools_warning(tmp_path):
    copy = source_copy(tmp_path)
    plain = build_editable(copy, "setuptools.build_meta", tmp_path / "plain")
    # the note setuptools makes for this layout, which the package's backend leaves out
    assert "Editable installation" in plain.stderr, "setuptools no longer makes the note: " + plain.stderr
    ours = build_editable(copy, "mrowa_build", tmp_path / "ours")
    # (what it logs is not a warning: pip shows a backend's log only when the build fails)
    assert "Warning" not in ours.stderr, ours.stderr
    wheel = ours.stdout.strip().splitlines()[-1]
    assert wheel.endswith(".whl") and (tmp_path / "ours" / wheel).is_file()


@pytest.mark.parametrize("cwd", ["checkout", "elsewhere"])
def test_the_subpackages_are_the_checkouts_files_from_any_folder(cwd, tmp_path):
    """Why the note does not apply: the checkout's `mrowa/` is the package's own source, and
    `mrowa.firmware` (mapped from firmware/) is found from inside the checkout as well."""
    # (the Python source: a compiled pd, mrowa/native.py, is in build/native/)
    r = subprocess.run([sys.executable, "-c",
                        "import mrowa, mrowa.firmware.leg.pd as pd; print(mrowa.__file__); print(pd.__file__)"],
                       cwd=ROOT if cwd == "checkout" else tmp_path, capture_output=True, text=True, check=True,
                       env={**os.environ, "MROWA_NATIVE": "0"})
    init, pd = r.stdout.split()
    assert Path(init) == ROOT / "mrowa" / "__init__.py"
    assert Path(pd) == ROOT / "firmware" / "leg" / "pd.py"


@pytest.mark.parametrize("same", [False, True])
def test_make_says_when_the_venv_runs_another_interpreter(tmp_path, same):
    """A .venv made before is kept, whatever made it; make names its interpreter when it
    is not the one make would choose now (and says nothing for `make clean`)."""
    if shutil.which("make") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("make is not installed")
        pytest.skip("MAKE IS NOT INSTALLED, so the Makefile was not tried")
    shutil.copy2(ROOT / "Makefile", tmp_path / "Makefile")
    (tmp_path / "pyproject.toml").write_text("")
    for d in ("mrowa", "firmware", "bus", "plant", "host", "tools"):
        (tmp_path / d).mkdir()
    base = sys._base_executable
    fake = tmp_path / ".venv" / "bin" / "python"
    fake.parent.mkdir(parents=True)
    # the venv's interpreter, as make asks it for its base interpreter
    fake.write_text(f"#!/bin/sh\nexec {sys.executable} \"$@\"\n" if same else
                    "#!/bin/sh\necho /opt/another/python3.11\n")
    fake.chmod(0o755)

    def make(*goals):
        return subprocess.run(["make", "-n", f"PYTHON={base}", *goals], cwd=tmp_path,
                              capture_output=True, text=True).stdout
    for goals in [("test",), ()]:
        out = make(*goals)
        if same:
            assert "note:" not in out
        else:
            assert f"note: .venv runs /opt/another/python3.11, not {base}" in out
    assert "note:" not in make("clean")
