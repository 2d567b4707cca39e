"""Which of the package's source files a process imported, written when it exits, if
MROWA_IMPORT_LOG names a folder: `make figures` (tools/figures.py) keys a measurement's
kept output by the files its processes imported, so a change to code it never ran keeps
it. Every process of the package imports `mrowa` first, children included (the
environment is inherited), so a run's eight processes each leave their own list. A
compiled module (mrowa/native.py) counts as the source it was compiled from."""

from __future__ import annotations

import atexit
import os
import sys

ENV = "MROWA_IMPORT_LOG"


def _imported_files() -> list[str]:
    from mrowa import native
    compiled = native.state.sources       # a compiled module's file is its source's
    return sorted({os.path.abspath(compiled.get(name, f)) for name, mod in list(sys.modules.items())
                   if (name == "mrowa" or name.startswith("mrowa."))
                   and isinstance(f := getattr(mod, "__file__", None), str)})


def install(folder: str) -> None:
    def write() -> None:
        path = os.path.join(folder, f"{os.getpid()}.txt")
        try:
            with open(path + ".tmp", "w", encoding="utf-8") as f:
                f.write("\n".join(_imported_files()) + "\n")
            os.replace(path + ".tmp", path)
        except OSError:
            pass                     # the folder went away: the tool falls back to all files
    atexit.register(write)


def read(folder: str) -> set[str]:
    """Every file the processes that wrote into `folder` imported."""
    out: set[str] = set()
    for name in os.listdir(folder):
        if name.endswith(".txt"):
            with open(os.path.join(folder, name), encoding="utf-8") as f:
                out.update(line.strip() for line in f if line.strip())
    return out
