"""Sweeps (issue 20): `experiment cluster`'s points at 1 and 2 local workers and through a
local Dask cluster of 2 workers, on the in-process twin, and at 1 worker on the eight
processes; the configurations interleaved, round by round, so a loaded machine slows
them alike.

Targets: 2 workers >= 1.8x one (local pool and Dask), twin engine; the twin-engine sweep
>= 1.5x the cluster-engine sweep at one worker.
"""

from __future__ import annotations

import statistics
import tempfile
import time

from mrowa.tools.experiments import cluster_experiment as ke
from mrowa.tools.experiments import sweep

POINTS = 8                    # seeds 1..8 of one (CRC, BER) point
PRELOAD = "benchmarks.bench_sweep"    # a Dask worker runs dask_setup as it starts (_timed_dask)
DURATION_S = 10.0             # simulated seconds a run, as docs/experiments.md §6's sweep runs them
ROUNDS = 2


def _points(engine: str) -> list[dict]:
    return ke.make_points(["CRC-16/EN-13757"], [1e-3], list(range(1, POINTS + 1)), DURATION_S,
                          None, None, engine=engine)


def _timed(engine: str, jobs: int = 1, scheduler: str | None = None) -> float:
    t = time.perf_counter()
    rep = sweep.run_sweep(ke.cluster_point, _points(engine), None, jobs=jobs, scheduler=scheduler)
    dt = time.perf_counter() - t
    if rep.failed:
        raise RuntimeError(f"a sweep point failed: {rep.failed[0]['error']}")
    return dt


def _timed_dask(engine: str) -> float:
    """The sweep through a local Dask cluster of 2 workers, started for it alone: its
    scheduler runs in this process, and left running it slowed the inline (1 worker)
    sweeps by 7 % here, which a user's `--jobs 1` never has. Its start-up is not timed,
    and its workers warm up as they start (dask_setup): the local pool's workers are forks
    of this process, which run() warms first, and a Dask cluster a user keeps is warm
    after its first point. What is timed is the sweep, as for the pools."""
    import dask
    import distributed
    with tempfile.TemporaryDirectory(prefix="mrowa-bench-dask-") as scratch, \
            dask.config.set({"temporary-directory": scratch}), \
            distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                     host="127.0.0.1", scheduler_port=0,
                                     dashboard_address=None, preload=[PRELOAD]) as cluster:
        return _timed(engine, scheduler=cluster.scheduler_address)


def _warm() -> None:
    """One short point: the imports, and the first run's one-off costs."""
    ke.cluster_point({**_points("twin")[0], "duration": 0.2})


def dask_setup(worker) -> None:
    """Dask's preload hook (PRELOAD): each worker warms up as it starts, as this process
    does before its forks are made."""
    _warm()


def run():
    walls: dict[str, list[float]] = {"twin, 1 worker": [], "twin, 2 workers": [],
                                     "twin, Dask 2 workers": [], "cluster, 1 worker": []}
    _warm()                                               # this process, and so its forks
    for _ in range(ROUNDS):
        walls["twin, 1 worker"].append(_timed("twin", 1))
        walls["twin, 2 workers"].append(_timed("twin", 2))
        walls["twin, Dask 2 workers"].append(_timed_dask("twin"))
        walls["cluster, 1 worker"].append(_timed("cluster", 1))
    med = {k: statistics.median(v) for k, v in walls.items()}
    rows = [(f"{POINTS} points of {DURATION_S:g} s, {k}", v, "s", f"median of {ROUNDS}")
            for k, v in med.items()]
    rows.append(("speed-up, 2 local workers against 1 (twin)", med["twin, 1 worker"] / med["twin, 2 workers"],
                 "x", "target >= 1.8"))
    rows.append(("speed-up, Dask 2 workers against 1 (twin)",
                 med["twin, 1 worker"] / med["twin, Dask 2 workers"], "x", "target >= 1.8"))
    rows.append(("twin engine against the eight processes, 1 worker",
                 med["cluster, 1 worker"] / med["twin, 1 worker"], "x", "target >= 1.5"))
    return rows
