"""The node spawner (mrowa/cluster/spawner.py): the master and the six legs forked from
one interpreter, each a process of its own that the launcher handles as one it started."""

import json
import os
import subprocess
import sys

from mrowa import importlog


def _run(tmp_path, *args, env=None, duration="0.3"):
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", "--json", "--no-progress",
                        "--duration", duration, *args], capture_output=True, text=True,
                       env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-1500:]
    return json.loads(p.stdout)


def test_each_forked_node_is_its_own_process_reaped_with_its_exit_and_cpu(tmp_path):
    r = _run(tmp_path, duration="2")
    nodes = {n["name"]: n for n in r["nodes"]}
    assert list(nodes) == ["world", "master"] + [f"leg {i}" for i in range(1, 7)] + ["spawner"]
    pids = [n["pid"] for n in r["nodes"]]
    assert len(set(pids)) == 9 and all(p > 0 for p in pids)
    assert all(n["exit"] == 0 for n in r["nodes"]), r["nodes"]
    # each node's CPU is its own run's; the start-up the nodes share is the spawner's
    assert all(n["cpu_s"] > 0 for n in r["nodes"])
    assert r["cpu_s"] == sum(n["cpu_s"] for n in r["nodes"])
    # the spawner's own (their one start-up, ~0.4 s, under the seven's 2 s of run):
    # wait4's would hold the seven nodes' it reaped as well, counted twice
    assert nodes["spawner"]["cpu_s"] < sum(n["cpu_s"] for k, n in nodes.items()
                                           if k not in ("world", "spawner"))
    assert r["sync_efficiency"] <= 1.0
    assert r["problems"] == [] and r["dead_legs"] == []


def test_every_process_leaves_its_import_list_the_forked_nodes_too(tmp_path):
    """make figures keys a kept measurement by the files a run's processes imported
    (mrowa/importlog.py, written at exit): a forked node writes its own list as an
    exec'd one does, so a module a node imports only in the run is counted."""
    log = tmp_path / "imports"
    log.mkdir()
    _run(tmp_path, env={**os.environ, importlog.ENV: str(log)})
    lists = sorted(log.glob("*.txt"))
    # the launcher, the world, the spawner, the master and six legs
    assert len(lists) == 10, [p.name for p in lists]
    files = importlog.read(str(log))
    assert any(f.endswith(os.path.join("firmware", "leg", "pd.py")) for f in files)
