"""A generic resumable parallel sweep: a point function over a grid of parameter dicts.

* Results go to a JSON-lines file as each point finishes (one line, flushed and fsynced),
  in completion order: {"key", "params", "status": "ok"|"error", "result"|"error",
  "wall_s"}. A re-run reads the file and skips every point whose key has an "ok" line;
  failed points and a torn last line (a crash mid-write) are run again.
* The key is the canonical JSON of the point's parameters, so it does not depend on grid
  order or on where the point ran. Points must be deterministic in their parameters
  (seeds are parameters), which makes results independent of scheduling.
* Executors: inline (jobs=1), a local process pool (default), or a Dask distributed
  cluster (`scheduler="tcp://host:port"`). The point function must be importable by
  name (module-level), as both pools pickle it by reference.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from mrowa.errors import InputError, OutputError
from mrowa.outfiles import describe

PointFn = Callable[[dict], dict]


def point_key(params: dict) -> str:
    return json.dumps(params, sort_keys=True, separators=(",", ":"))


def grid(**axes: Iterable[Any]) -> list[dict]:
    """The cartesian product of named axes, in the order given (last axis fastest)."""
    points: list[dict] = [{}]
    for name, values in axes.items():
        values = list(values)
        if not values:
            raise InputError(f"sweep axis {name!r} is empty")
        points = [{**p, name: v} for p in points for v in values]
    return points


def read_results(path: Path) -> dict[str, dict]:
    """The last line per key of a results file. A line cut short (a crash mid-write: a
    prefix of a record, so it starts with "{") is skipped; anything else that is not a
    record means the file is not a results file, an InputError naming it and the line,
    before it is appended to."""
    out: dict[str, dict] = {}
    if not path.exists():
        return out
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a results file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    for n, raw in enumerate(data.split(b"\n"), 1):
        if not raw.strip():
            continue
        try:
            line = raw.decode("ascii")         # records are written as ASCII JSON
        except UnicodeDecodeError:
            raise InputError(f"{path}: line {n}: not a results record (bytes that are not "
                             f"ASCII): not a results file") from None
        try:
            rec = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            if line.lstrip().startswith("{"):
                continue                        # a torn write: run that point again
            raise InputError(f"{path}: line {n}: not a results record: not a results file") from None
        if not (isinstance(rec, dict) and isinstance(rec.get("key"), str)):
            raise InputError(f"{path}: line {n}: not a results record (no \"key\"): "
                             "not a results file")
        if rec.get("status") == "ok" or out.get(rec["key"], {}).get("status") != "ok":
            out[rec["key"]] = rec
    return out


def _run_one(fn: PointFn, params: dict) -> dict:
    """Runs in the worker: never raises, so one bad point does not sink the sweep."""
    t0 = time.perf_counter()
    try:
        res = fn(dict(params))
        rec = {"status": "ok", "result": res}
    except Exception as e:           # noqa: BLE001 - recorded, reported, re-run next time
        rec = {"status": "error", "error": f"{type(e).__name__}: {e}",
               "traceback": traceback.format_exc(limit=5)}
    rec["wall_s"] = time.perf_counter() - t0
    return rec


@dataclass
class SweepReport:
    records: list[dict]                  # one per grid point, grid order
    ran: int = 0
    skipped: int = 0
    failed: list[dict] = field(default_factory=list)


class _Writer:
    """The results file, appended a whole line at a time (straight to the descriptor,
    so nothing half-written waits in a buffer)."""

    def __init__(self, path: Path | None):
        self.fd = None
        self.path = path
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            # a torn last line from a crash must not glue onto the next record
            needs_nl = path.exists() and path.stat().st_size > 0 and \
                path.read_bytes()[-1:] != b"\n"
            self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            if needs_nl:
                self._append(b"\n")

    def write(self, rec: dict) -> None:
        if self.fd is not None:
            self._append((json.dumps(rec, sort_keys=True) + "\n").encode())

    def _append(self, data: bytes) -> None:
        """All of `data` or none: a line that cannot be written whole (a full disk) is
        cut off again, so the file holds whole records only, and OutputError names it."""
        size = os.fstat(self.fd).st_size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self.fd, view):]
            os.fsync(self.fd)
        except OSError as e:
            try:
                os.ftruncate(self.fd, size)
            except OSError:
                pass                 # then a torn last line, which read_results skips
            self.close()
            raise OutputError(describe(self.path, e)) from None

    def close(self) -> None:
        fd, self.fd = self.fd, None
        if fd is not None:
            os.close(fd)


def _progress(total: int, initial: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, desc=desc, unit="pt", file=sys.stderr,
                dynamic_ncols=True, smoothing=0.1)


def run_sweep(fn: PointFn, points: list[dict], out: Path | None = None, *, jobs: int = 0,
              scheduler: str | None = None, progress: bool = False, desc: str = "sweep",
              on_result: Callable[[dict], None] | None = None) -> SweepReport:
    """Run fn over points, skipping those already ok in `out`. jobs: 0 = one per CPU,
    1 = inline (no pool)."""
    keys = [point_key(p) for p in points]
    if len(set(keys)) != len(keys):
        raise InputError("sweep grid lists a point twice")
    done = read_results(out) if out is not None else {}
    todo = [(k, p) for k, p in zip(keys, points) if done.get(k, {}).get("status") != "ok"]
    report = SweepReport(records=[], skipped=len(points) - len(todo))
    results: dict[str, dict] = {k: v for k, v in done.items() if v.get("status") == "ok"}
    writer = _Writer(out)
    bar = _progress(len(points), report.skipped, progress, desc)

    def finish(key: str, params: dict, rec: dict) -> None:
        rec = {"key": key, "params": params, **rec}
        writer.write(rec)
        results[key] = rec
        report.ran += 1
        if rec["status"] != "ok":
            report.failed.append(rec)
        if on_result is not None:
            on_result(rec)
        if bar is not None:
            bar.update(1)

    try:
        if not todo:
            pass
        elif scheduler:
            _run_dask(fn, todo, scheduler, finish)
        elif jobs == 1:
            for k, p in todo:
                finish(k, p, _run_one(fn, p))
        else:
            workers = jobs if jobs > 0 else (os.cpu_count() or 1)
            with cf.ProcessPoolExecutor(max_workers=min(workers, len(todo))) as pool:
                futs = {pool.submit(_run_one, fn, p): (k, p) for k, p in todo}
                try:
                    for fut in cf.as_completed(futs):
                        k, p = futs[fut]
                        finish(k, p, fut.result())
                except BaseException:
                    # stopping (the results file cannot be written, Ctrl-C): the points
                    # not started are dropped, only those running are waited for
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
    finally:
        writer.close()
        if bar is not None:
            bar.close()
    report.records = [results[k] for k in keys if k in results]
    return report


def _run_dask(fn: PointFn, todo: list[tuple[str, dict]], scheduler: str, finish) -> None:
    if not scheduler.startswith(("tcp://", "tls://", "inproc://")):
        raise InputError(f"--scheduler must be an address like tcp://HOST:PORT, got {scheduler!r}")
    from distributed import Client, as_completed
    try:
        client = Client(scheduler, timeout="10s")
    except OSError as e:
        raise InputError(f"--scheduler {scheduler}: cannot connect ({e})") from None
    try:
        futs = {}
        for k, p in todo:
            # pure=False: a point is re-run on request, never served from a stale cache
            futs[client.submit(_run_one, fn, p, pure=False)] = (k, p)
        for fut in as_completed(list(futs)):
            k, p = futs[fut]
            finish(k, p, fut.result())
    finally:
        client.close()
