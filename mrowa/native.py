"""The compiled hot path: the modules a run spends its time in, compiled by mypyc from
these same sources, and loaded in their place while the build matches the sources.

`make` builds them (tools/native_build.py) into build/native/: one extension per module
and the library they share, and manifest.json, which names each module's extension, the
interpreter they were built for and the SHA-256 of every source the build read (the
modules and every package module they import). `import mrowa` checks the manifest: the
same interpreter and every source unchanged, then a finder ahead of the others on
sys.meta_path loads the compiled modules. If anything differs (a file edited since the
build, another Python) nothing compiled is loaded, since the modules share one library
and half of them would be stale, and every module is the Python source, as with no
build at all. Compiled or not, a run is the same run bit for bit (tests/test_native.py);
compiled, it takes less time (docs/native.md).

MROWA_NATIVE=0 turns it off: a profiler or a debugger sees the Python frames then.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import sys
import sysconfig
from pathlib import Path
from typing import NamedTuple

ENV = "MROWA_NATIVE"
ROOT = Path(__file__).resolve().parent.parent      # the checkout (an editable install's)
FOLDER = ROOT / "build" / "native"
MANIFEST = "manifest.json"

# What a run spends its time in (docs/native.md "What is compiled"): the leg firmware's
# tick and the protocol's leg endpoint, the leg's board and joints, the master's host link.
MODULES = (
    "mrowa.firmware.leg.curve",
    "mrowa.firmware.leg.encoder",
    "mrowa.firmware.leg.footswitch",
    "mrowa.firmware.leg.motion",
    "mrowa.firmware.leg.pd",
    "mrowa.firmware.leg.pwm",
    "mrowa.firmware.leg.safety",
    "mrowa.firmware.leg.servo",
    "mrowa.firmware.leg.spi_slave",
    "mrowa.firmware.protocol.slave",
    "mrowa.plant.board",
    "mrowa.plant.hbridge",
    "mrowa.plant.joints",
    "mrowa.plant.motor",
    "mrowa.plant.sensors",
    "mrowa.firmware.master.host_link",
)


def abi() -> str:
    """The interpreter an extension runs in: mypyc's code is built against one
    CPython's internals, so the whole version and the extension suffix must match."""
    return f"{sys.implementation.name} {sys.version.split()[0]} {sysconfig.get_config_var('EXT_SUFFIX')}"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class State(NamedTuple):
    loaded: bool
    why: str                      # one line: what was loaded, or why nothing was
    sources: dict[str, Path] = {}     # module -> its source file (never mutated)

    def line(self) -> str:
        if self.loaded:
            return f"compiled hot path: {len(self.sources)} modules (mypyc)"
        return f"pure Python: {self.why}"


state = State(False, "not checked")


def check(folder: Path = FOLDER, root: Path = ROOT) -> tuple[dict[str, tuple[Path, str | None]] | None, str]:
    """Per module to load, its extension file and its source (None for the library the
    modules share); or None and why nothing is to be loaded."""
    path = folder / MANIFEST
    if not path.is_file():
        return None, "no native build (make builds it)"
    try:
        data = json.loads(path.read_text("utf-8"))
        built_for, sources, modules, sub = data["abi"], data["sources"], data["modules"], data["folder"]
        if not (isinstance(built_for, str) and isinstance(sources, dict) and sources
                and isinstance(modules, dict) and modules and isinstance(sub, str)
                and sub == Path(sub).name and sub not in ("", ".", "..")):
            raise ValueError("abi, sources, modules or folder of the wrong type")
        files = {}
        for name, entry in modules.items():
            file, source = entry["extension"], entry["source"]
            # a bare file name in the build's own folder, nothing else
            if not (isinstance(file, str) and file == Path(file).name and file.endswith(
                    sysconfig.get_config_var("EXT_SUFFIX")) and (source is None or source in sources)):
                raise ValueError(f"module {name!r}: extension {file!r}, source {source!r}")
            files[name] = (folder / sub / file, source)
    except (OSError, ValueError, KeyError, TypeError) as e:
        return None, f"{path}: unreadable ({e})"
    if built_for != abi():
        return None, f"the native build is for {built_for}, this is {abi()}"
    for rel, digest in sorted(sources.items()):
        try:
            same = sha256(root / rel) == digest
        except OSError:
            same = False
        if not same:
            return None, f"{rel} changed since the native build (make rebuilds it)"
    for name, (file, _) in files.items():
        if not file.is_file():
            return None, f"{path}: module {name}: {file} is missing"
    return files, f"built from these sources in {folder}"


class _Finder:
    """A sys.meta_path finder (the protocol is find_spec alone) of the compiled modules."""

    def __init__(self, files: dict[str, Path]):
        self.files = files

    def find_spec(self, name, path=None, target=None):
        file = self.files.get(name)
        if file is None:
            return None
        return importlib.util.spec_from_file_location(name, file)


def install() -> State:
    """Put the finder first on sys.meta_path if the build matches; the state either way."""
    global state
    if os.environ.get(ENV) == "0":
        state = State(False, f"{ENV}=0")
        return state
    files, why = check()
    if files is None:
        state = State(False, why)
        return state
    sys.meta_path.insert(0, _Finder({name: file for name, (file, _) in files.items()}))
    state = State(True, why, {name: ROOT / src for name, (_, src) in files.items() if src})
    return state
