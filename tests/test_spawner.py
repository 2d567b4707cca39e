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


def _running(tmp_path):
    """A minute-long run, once the world, the master and the six legs are all up: its
    launcher (Popen) and the processes' pids by name (tests/cluster_processes.py)."""
    from cluster_processes import all_eight, node_pids, wait_for
    sc = tmp_path / "long.toml"
    sc.write_text("[scenario]\nduration_s = 60.0\n")
    p = subprocess.Popen([sys.executable, "-m", "mrowa", "run", str(sc), "--json", "--no-progress"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for("the world, the master and six legs", lambda: all_eight(p.pid) or p.poll() is not None)
        assert p.poll() is None, p.stderr.read()[-1500:]
        return p, node_pids(p.pid)
    except BaseException:
        p.kill()
        p.communicate()
        raise


def test_a_stopped_spawner_does_not_hold_the_launcher(tmp_path):
    """The spawner reaps the nodes and reports their exits; stopped (kill -STOP), it
    reports nothing. SIGTERM to the launcher still ends everything: the nodes are killed
    outright and booked so, the spawner too, and no process is left."""
    import signal
    p, pids = _running(tmp_path)
    try:
        os.kill(pids["spawner"], signal.SIGSTOP)
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, err[-1500:]
    assert "Traceback" not in err, err[-1500:]
    for name, pid in pids.items():
        if name == "world":
            continue
        try:
            state = open(f"/proc/{pid}/stat", "rb").read().rsplit(b")", 1)[1].split()[0]
        except OSError:
            continue                                 # gone, reaped
        assert state == b"Z", (name, state)          # ended, its reaper (init) not yet there


def test_bad_options_end_every_forked_node_with_exit_2_naming_the_key():
    """The spawner reads the options once before its forks, as a warm-up only: with a
    bad one it still forks every node, and each reads the options itself, says which key
    is wrong and exits 2 (the launcher names them, docs/cluster.md)."""
    import socket
    cfg = os.memfd_create("run-options")
    os.write(cfg, json.dumps({"seed": "eleven"}).encode())
    links = {who: socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
             for who in ["master", *map(str, range(1, 7))]}
    report_r, report_w = os.pipe()
    fds = [cfg, report_w, *(b.fileno() for _a, b in links.values())]
    p = subprocess.run([sys.executable, "-m", "mrowa.cluster.spawner", "--config-fd", str(cfg),
                        "--report-fd", str(report_w), "--link-fds",
                        ",".join(f"{who}={b.fileno()}" for who, (_a, b) in links.items())],
                       pass_fds=fds, capture_output=True, text=True, timeout=600)
    os.close(report_w)
    with os.fdopen(report_r) as f:
        report = f.read().splitlines()
    assert p.returncode == 0, p.stderr[-1500:]
    exits = [line.split() for line in report if line.startswith("exit ")]
    assert len(exits) == 7 and all(code == "2" for _e, _pid, code, _cpu in exits), report
    assert report[-1].startswith("done "), report
    # seven processes write to one stderr: their lines may interleave
    assert p.stderr.count("error: run options") == 7, p.stderr[-1500:]
    assert p.stderr.count("key 'seed'") == 7, p.stderr[-1500:]
    assert "Traceback" not in p.stderr, p.stderr[-1500:]


def test_each_forked_node_has_its_own_command_line_and_comm(tmp_path):
    """ps, top and `pgrep -f leg_node` see each forked node by the command line an exec'd
    node would have, not the spawner's; `pgrep mrowa-leg3` by its comm."""
    import signal
    p, pids = _running(tmp_path)
    try:
        seen = {}
        for name, pid in pids.items():
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                seen[name] = [a.decode() for a in f.read().replace(b"\0", b" ").split()]
            with open(f"/proc/{pid}/comm") as f:
                seen[name + " comm"] = f.read().strip()
    finally:
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=300)
    for leg in range(1, 7):
        argv = seen[f"leg {leg}"]
        assert argv[1:3] == ["-m", "mrowa.cluster.leg_node"], argv
        assert argv[argv.index("--leg") + 1] == str(leg), argv
        assert {"--config-fd", "--link-fd"} <= set(argv), argv
        assert seen[f"leg {leg} comm"] == f"mrowa-leg{leg}"
    assert seen["master"][1:3] == ["-m", "mrowa.cluster.master_node"], seen["master"]
    assert seen["master comm"] == "mrowa-master"
    assert "mrowa.cluster.spawner" in seen["spawner"], seen["spawner"]
