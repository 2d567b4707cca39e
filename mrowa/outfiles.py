"""Output files written safely: each goes to a temporary name in its own folder and is
renamed to its final name (os.replace, atomic) only once complete. A file under its final
name is therefore always whole; on a full disk (ENOSPC) or any other OSError the
temporary file is removed and an OutputError names the final file (exit 1).

The temporary name keeps the suffix, since matplotlib and numpy choose the format from it
(or append one): `path.png` is written as `.path.<pid>.part.png`."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from mrowa.errors import OutputError


def temporary_name(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(f".{p.stem}.{os.getpid()}.part{p.suffix}")


def describe(path: str | Path, e: OSError) -> str:
    """One line: which file, and why."""
    return f"cannot write {path}: {e.strerror or e}"


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _sync(path: Path) -> None:
    """What the writer closed reaches the disk before the rename (a full disk or a lost
    network share may only say so here)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def replacing(path: str | Path) -> Iterator[str]:
    """`with replacing(final) as tmp: write(tmp)`: the file written to `tmp` becomes
    `final` when the block ends; on an error it is removed, and an OSError becomes an
    OutputError naming `final`."""
    final = Path(path)
    tmp = temporary_name(final)
    try:
        yield str(tmp)
        _sync(tmp)
        os.replace(tmp, final)
    except OSError as e:
        _remove(tmp)
        raise OutputError(describe(final, e)) from None
    except BaseException:
        _remove(tmp)
        raise


class StreamFile:
    """A text file written as a run goes (a trace): into its temporary name, renamed by
    `commit()`. Writing never raises: the first OSError removes the temporary file, is
    kept in `error` (one line naming the file) and makes every later write a no-op, so a
    writer deep in a loop fails quietly and its owner stops at the next check; `commit()`
    raises it (OutputError) if the owner has not looked."""

    def __init__(self, path: str | Path, encoding: str | None = "utf-8"):
        """encoding None: a binary file, written bytes."""
        self.path = Path(path)
        self.tmp = temporary_name(self.path)
        self.error: str | None = None
        self.f = None
        try:
            self.f = self.tmp.open("wb") if encoding is None else self.tmp.open("w", encoding=encoding)
        except OSError as e:
            self._fail(e)

    def write(self, text: str | bytes) -> None:
        if self.f is None:
            return
        try:
            self.f.write(text)
        except OSError as e:
            self._fail(e)

    def _fail(self, e: OSError) -> None:
        if self.error is None:
            self.error = describe(self.path, e)
        self.abort()

    def abort(self) -> None:
        """Give the file up: closed, its temporary file removed, nothing under its name."""
        f, self.f = self.f, None
        if f is not None:
            try:
                f.close()
            except OSError:
                pass
        _remove(self.tmp)

    @property
    def closed(self) -> bool:
        return self.f is None

    def commit(self) -> None:
        """Flushed, synced and renamed to its final name; OutputError if it cannot be."""
        f = self.f
        if f is not None:
            try:
                f.flush()
                os.fsync(f.fileno())
                f.close()
                self.f = None
                os.replace(self.tmp, self.path)
            except OSError as e:
                self._fail(e)
        if self.error is not None:
            raise OutputError(self.error)
