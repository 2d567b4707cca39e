"""`make` compiles the hot path (mrowa/native.py MODULES) with mypyc into build/native/.

    python -m mrowa.tools.native_build            # build, unless the last build is of these sources
    python -m mrowa.tools.native_build --force    # build anyway
    python -m mrowa.tools.native_build --status   # what `import mrowa` loads, and why

The package is staged as installed (build/native-stage/mrowa/...: mypyc names a module
by its path), mypyc compiles the modules there into one extension each and a library
they share, and those go into a new folder build/native/<build>/; manifest.json, written
last and in one step, points to it and holds the SHA-256 of every source the build read:
the modules, and every package module they import (the types mypyc compiled against
come from those). A run that starts during a build loads the last build whole.

Exit codes: 0 built, up to date, or nothing to build with (no C compiler or no Python
headers: said on stderr, and the runs stay pure Python); 1 the compile failed.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

from mrowa import native
from mrowa.tools.package_layout import ROOT, source_file, stage

STAGE = ROOT / "build" / "native-stage"
KEEP_BUILDS = 2          # the new one and the one before (a run may still be loading it)


def _imports(module: str, path: Path) -> set[str]:
    """The package modules `module` names in its imports (and the packages above them)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text("utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            for n in range(1, len(parts) + 1):
                if parts[0] == "mrowa":
                    out.add(".".join(parts[:n]))
    return {m for m in out if source_file(m) is not None}


def sources_read(modules=native.MODULES) -> dict[str, str]:
    """Checkout path -> SHA-256 of each module and of every package module it imports,
    transitively."""
    seen: dict[str, Path] = {}
    todo = list(modules)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        path = source_file(m)
        if path is None:
            raise SystemExit(f"tools/native_build.py: module {m}: no source file in the checkout")
        seen[m] = path
        todo.extend(_imports(m, path) - seen.keys())
    return {p.relative_to(ROOT).as_posix(): native.sha256(p) for p in sorted(set(seen.values()))}


def _toolchain() -> str | None:
    """Why this machine cannot compile an extension, or None if it can."""
    if importlib.util.find_spec("mypyc") is None:
        return "no mypyc (pip install -e '.[native]', as make does)"
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:
        return f"no C compiler ({cc})"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        return f"no Python headers ({sysconfig.get_paths()['include']}/Python.h)"
    return None


def _up_to_date(sources: dict[str, str]) -> bool:
    try:
        data = json.loads((native.FOLDER / native.MANIFEST).read_text("utf-8"))
    except (OSError, ValueError):
        return False
    return (data.get("abi") == native.abi() and data.get("sources") == sources
            and set(native.MODULES) <= set(data.get("modules", ())) and native.check()[0] is not None)


def build(force: bool = False) -> int:
    sources = sources_read()
    manifest = native.FOLDER / native.MANIFEST
    if not force and _up_to_date(sources):
        os.utime(manifest)              # make's stamp: newer than every source again
        print("native build: up to date", file=sys.stderr)
        return 0
    why = _toolchain()
    if why is not None:
        print(f"native build: skipped, {why}; runs use the Python source (the same runs, "
              f"slower: docs/native.md)", file=sys.stderr)
        return 0
    stage(STAGE)
    staged = [m.replace(".", "/") + ".py" for m in native.MODULES]     # mypyc's module names
    print(f"native build: compiling {len(staged)} modules with mypyc ...", file=sys.stderr)
    cmd = [sys.executable, "-m", "mypyc", "--follow-imports=silent", "--ignore-missing-imports",
           *staged]
    env = {**os.environ, native.ENV: "0"}
    done = subprocess.run(cmd, cwd=STAGE, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True)
    if done.returncode != 0:
        sys.stderr.write(done.stdout)
        print("native build: mypyc failed (above); runs use the Python source", file=sys.stderr)
        return 1
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    digest = hashlib.sha256(json.dumps(sources, sort_keys=True).encode()).hexdigest()[:16]
    folder = native.FOLDER / digest
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    modules: dict[str, dict] = {}
    for m, rel in zip(native.MODULES, staged):
        ext = STAGE / rel.replace(".py", suffix)
        name = f"{m}{suffix}"
        shutil.copy2(ext, folder / name)
        modules[m] = {"extension": name, "source": source_file(m).relative_to(ROOT).as_posix()}
    for lib in sorted(STAGE.glob(f"*__mypyc{suffix}")):       # the library the modules share
        shutil.copy2(lib, folder / lib.name)
        modules[lib.name[:-len(suffix)]] = {"extension": lib.name, "source": None}
    data = {"abi": native.abi(), "folder": digest, "modules": modules, "sources": sources,
            "mypyc": _mypyc_version()}
    tmp = manifest.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", "utf-8")
    os.replace(tmp, manifest)
    builds = sorted((p for p in native.FOLDER.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime)
    for old in builds[:-KEEP_BUILDS]:
        if old != folder:
            shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(STAGE, ignore_errors=True)     # a copy of the package: it would only mislead
    print(f"native build: {len(native.MODULES)} modules in {folder}", file=sys.stderr)
    return 0


def _mypyc_version() -> str:
    from mypy.version import __version__   # noqa: deferred: only the build needs mypy
    return __version__


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.native_build",
                                description="compile the hot path with mypyc (docs/native.md)")
    p.add_argument("--force", action="store_true", help="build even if the last build is of these sources")
    p.add_argument("--status", action="store_true", help="say what `import mrowa` loads, and why")
    args = p.parse_args(argv)
    if args.status:
        print(native.state.line())
        return 0
    return build(args.force)


if __name__ == "__main__":
    sys.exit(main())
