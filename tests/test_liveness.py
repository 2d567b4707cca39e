"""Liveness and flow control (mrowa/cluster/liveness.py, docs/cluster.md "When a node
stops answering"): a node that hangs or dies, in start-up or in the run, is named and
the run ends with exit 1 and a summary; a host that floods the UART at the top baud
does not break the master's link."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cluster_processes import all_eight, children_of, node_pids, wait_for
from mrowa.bus import nodelink
from mrowa.cluster.options import RunOptions
from mrowa.firmware.protocol import host_frames as HF
from mrowa.firmware.protocol import host_messages as M
from mrowa.host import twin

LONG = """
[scenario]
name = "long"
duration_s = 30.0
[terrain]
cell_mm = 10.0
x_range_mm = [-800.0, 800.0]
y_range_mm = [-800.0, 1600.0]
base_depth_mm = 50.0
features = []
[[commands]]
at_s = 0.2
walk_mm = 600.0
"""

def _node_pid(launcher_pid: int, node: str) -> int | None:
    return node_pids(launcher_pid).get(node)


def _in_a_link_receive(pid: int) -> bool:
    """The process sleeps in a receive on a SEQPACKET link: a node past its HELLO
    waiting for the world, or the world waiting for a node."""
    try:
        wchan = Path(f"/proc/{pid}/wchan").read_text()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state == "S" and "skb" in wchan


def _cpu_ticks(pid: int) -> int:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return -1
    return int(fields[11]) + int(fields[12])          # utime + stime


def _run_under_way(launcher_pid: int):
    """A condition: every node has been seen waiting on its link (past its HELLO), and
    then the master has run (its CPU time grew: it takes ADVANCEs only in the run)."""
    seen: set[int] = set()
    master_cpu = [None]

    def check() -> bool:
        nodes = [pid for name, pid in node_pids(launcher_pid).items()
                 if name not in ("world", "spawner")]
        seen.update(k for k in nodes if _in_a_link_receive(k))
        if len(seen) < 7:
            return False
        master = _node_pid(launcher_pid, "master")
        if master_cpu[0] is None:
            master_cpu[0] = _cpu_ticks(master)
            return False
        return _cpu_ticks(master) > master_cpu[0]
    return check


@pytest.mark.parametrize("node", ["leg 3", "master", "world"])
def test_a_stopped_node_is_named_every_process_ends_exit_1(tmp_path, node):
    """SIGSTOP mid-run: the world names a stopped leg or master, the launcher a stopped
    world; each within its deadline (1 s past the slowest answer here), and --json
    still gives a summary with the failure in `problems`."""
    sc = tmp_path / "long.toml"
    sc.write_text(LONG)
    p = subprocess.Popen([sys.executable, "-m", "mrowa", "run", str(sc), "--json",
                          "--deadline", "1", "--startup-deadline", "60"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for("the world, the master and six legs", lambda: all_eight(p.pid))
        pid = _node_pid(p.pid, node)
        wait_for("the run under way", _run_under_way(p.pid))
        os.kill(pid, signal.SIGSTOP)
        out, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, err[-1500:]
    assert "Traceback" not in err, err[-1500:]
    said = "the world" if node == "world" else node
    assert f"{said} stopped answering at t = " in err, err[-1500:]
    r = json.loads(out)
    assert any(x.startswith(f"{said} stopped answering at t = ") for x in r["problems"]), r["problems"]
    assert r["unresponsive"] == [node]
    assert not Path(f"/proc/{pid}").exists() or b"zombie" in Path(f"/proc/{pid}/status").read_bytes().lower()
    assert children_of(p.pid) == []


SITE = """
import os, signal
_who = {who!r}

def _at_birth():
    # the node spawner names the node it forks in MROWA_NODE (mrowa/cluster/spawner.py)
    if os.environ.get("MROWA_NODE") == _who:
        os.kill(os.getpid(), signal.SIGKILL)     # kill -9, before the node could connect

os.register_at_fork(after_in_child=_at_birth)
"""


@pytest.mark.parametrize("node", ["leg 3", "master"])
def test_a_node_killed_before_it_connects_is_named_exit_1_valid_json(tmp_path, node):
    """kill -9 of a node at its very start (a sitecustomize's fork hook, run in the
    forked node before anything of ours: deterministic, no race with its start-up). A dead leg is a
    dead leg from the start: the master halts the walk; a dead master is no run."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITE.format(who=node))
    sc = tmp_path / "long.toml"
    sc.write_text(LONG)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(site)] + [x for x in os.environ.get("PYTHONPATH", "").split(os.pathsep) if x]))
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", str(sc), "--json"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 1, p.stderr[-1500:]
    assert "Traceback" not in p.stderr, p.stderr[-1500:]
    r = json.loads(p.stdout)
    if node == "master":
        assert r["problems"] == ["master died: its link closed before its HELLO"]
        assert r["digest"] is None and r["sim_s"] == 0.0
    else:
        assert r["dead_legs"] == [3]
        assert r["problems"][0] == "leg 3 died before its HELLO: its link closed at t = 0.000 s"
        assert any("master stopped the walk" in x for x in r["problems"])
        assert r["sim_s"] < 30.0


FLOOD = """
[scenario]
name = "flood"
duration_s = {duration}
[master]
gait_tick_hz = {gait_hz}
[host]
baud = 3000000
"""


class FloodHost:
    """A host that sends flat out: whole PING frames as fast as the line at `baud`
    carries them (so the Bluetooth module's buffer never overruns and cuts a frame)."""

    def __init__(self, baud: int):
        self.baud = baud
        self.frames = 0
        self.frame_len = len(HF.encode(M.PING, 0, b""))

    def receive(self, t_ns: int, data: bytes) -> None:
        pass

    def transmit(self, t_ns: int) -> bytes:
        room = t_ns * self.baud // 10 // 1_000_000_000 // self.frame_len - self.frames
        out = b"".join(HF.encode(M.PING, (self.frames + k) & 0xFF, b"") for k in range(room))
        self.frames += room
        return out


def test_a_flooded_uart_reaches_the_master_whole_in_messages_of_bounded_size(tmp_path):
    """The in-process twin (the world's own loop, links that count): at 3 Mbaud and a
    1 Hz gait tick, an idle master would have 300 kB waiting for its next ADVANCE; the
    world wakes it every UART_BLOCK_MAX bytes instead, and every byte the line carried
    reaches the master's deframer."""
    sc = tmp_path / "flood.toml"
    sc.write_text(FLOOD.format(duration=3.0, gait_hz=1.0))
    flood = FloodHost(3_000_000)
    loop, finish = twin.loop(RunOptions(scenario_path=str(sc)), host=flood)
    sizes = []
    send = loop.master.send
    loop.master.send = lambda msg: sizes.append(len(msg)) or send(msg)
    run = finish(loop.run())
    line_bytes = run.summary["uart"]["bytes"]["to_master"]
    assert line_bytes > 10 * nodelink.UART_BLOCK_MAX          # the line ran full: ~300 kB/s
    # the bytes of a block and of the quantum that filled it, and the frames' few bytes
    assert max(sizes) <= nodelink.UART_BLOCK_MAX + 3_000_000 // 10 // 1000 + 64
    deframer = run.master.link.deframer
    assert deframer.frames_dropped == 0
    # every byte the line carried is in a frame the master took, or waits for it still
    assert deframer.frames_ok * flood.frame_len + len(loop.uart_rx) == line_bytes
    assert len(loop.uart_rx) < nodelink.UART_BLOCK_MAX
    assert flood.frames - deframer.frames_ok <= len(loop.uart_rx) // flood.frame_len + 2
    assert run.result["problems"] == []


def test_a_live_host_flooding_the_top_baud_does_not_end_the_run(tmp_path):
    """The eight processes, a TCP host sending flat out to the world's Bluetooth bridge
    at 3 Mbaud: the master's ADVANCEs carry 6 kB and more (over the 4 kB a node once
    read), the run goes to its end."""
    from mrowa.cluster.launcher import launch
    sc = tmp_path / "flood.toml"
    sc.write_text(FLOOD.format(duration=2.0, gait_hz=50.0))
    with socket.socket() as s:                 # a free port for the world's bridge
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    stop = threading.Event()
    sent = [0]

    def flood():
        ping = b"".join(HF.encode(M.PING, k & 0xFF, b"") for k in range(1000))
        while not stop.is_set():
            try:
                c = socket.create_connection(("127.0.0.1", port))
            except OSError:
                time.sleep(0.05)               # the world is not listening yet
                continue
            with c:
                try:
                    while not stop.is_set():
                        c.sendall(ping)
                        sent[0] += len(ping)
                except OSError:
                    return                     # the run ended: the bridge closed
    t = threading.Thread(target=flood, daemon=True)
    t.start()
    try:
        out = launch(RunOptions(scenario_path=str(sc), host_port=port), progress=False)
    finally:
        stop.set()
        t.join(timeout=60)
    r = out.result
    assert r["problems"] == [], r["problems"]
    assert r["sim_s"] == pytest.approx(2.0)
    assert all(e.returncode == 0 for e in out.exits), [e.describe() for e in out.exits]
    assert sent[0] > 0
    assert r["host_link"]["uart"]["bytes"]["to_master"] > 100_000   # > 6 kB a gait tick
