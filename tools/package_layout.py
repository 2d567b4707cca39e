"""The package as installed. pyproject.toml's package-dir maps the checkout's top-level
folders under the one import name `mrowa` (firmware/ is `mrowa.firmware`), so a tool that
needs the files at their import paths (mutmut: tools/mutation.py; mypyc:
tools/native_build.py) stages a copy laid out as `mrowa/firmware/...`."""

from __future__ import annotations

import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# pyproject.toml [tool.setuptools] package-dir: import path -> the checkout's folder
PACKAGE_DIRS = {"mrowa": "mrowa", "mrowa/firmware": "firmware", "mrowa/bus": "bus",
                "mrowa/plant": "plant", "mrowa/host": "host", "mrowa/tools": "tools"}


def stage(dest: Path, root: Path = ROOT) -> None:
    """dest/mrowa/...: every file of the package at its import path (dest emptied first)."""
    if dest.exists():
        shutil.rmtree(dest)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.so")
    for target, folder in sorted(PACKAGE_DIRS.items()):
        shutil.copytree(root / folder, dest / target, ignore=ignore, dirs_exist_ok=True)


def source_file(module: str, root: Path = ROOT) -> Path | None:
    """The checkout's file of a module (`mrowa.firmware.leg.servo` ->
    firmware/leg/servo.py; a package -> its __init__.py), or None if there is none."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        folder = PACKAGE_DIRS.get("/".join(parts[:n]))
        if folder is None:
            continue
        base = root.joinpath(folder, *parts[n:])
        for path in (base.with_suffix(".py"), base / "__init__.py"):
            if path.is_file():
                return path
        return None
    return None
