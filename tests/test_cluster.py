"""The emulator cluster end to end: real processes, real sockets, the MuJoCo world."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cluster_processes import node_pids
from mrowa.firmware.protocol import commands as C
from mrowa.scenario import DEFAULT_WINDOW_NS

FLAT = """
[scenario]
name = "flat"
duration_s = {duration}
[terrain]
cell_mm = 10.0
x_range_mm = [-800.0, 800.0]
y_range_mm = [-800.0, 1600.0]
base_depth_mm = 50.0
features = []
{commands}
"""


def twin_run(sc: str, **opts) -> dict:
    """The run in the in-process twin: what the walk does is the eight processes' run bit
    for bit (test_the_in_process_twin_gives_the_same_run_bit_for_bit), at one process's
    cost. For the tests of what the robot does rather than of the processes."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    return inprocess.run(RunOptions(scenario_path=sc, **opts))


def mrowa_run(*args, timeout=600):
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", "--json", "--no-progress", *args],
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, (json.loads(p.stdout) if p.stdout.strip() else None), p.stderr


def scenario(tmp_path, name, duration, commands):
    f = tmp_path / f"{name}.toml"
    f.write_text(FLAT.format(duration=duration, commands=commands))
    return str(f)


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory):
    d = tmp_path_factory.mktemp("walk")
    return scenario(d, "short", 4.0, "[[commands]]\nat_s = 0.2\nwalk_mm = 120.0\n")


@pytest.fixture(scope="module")
def faulty_walk(short_walk):
    """The short walk through the eight processes at the default coupling (windowed), with
    bit errors on the bus: seed 11, 2 s. The determinism test and the twin's share it."""
    return mrowa_run(short_walk, "--seed", "11", "--ber", "1e-3", "--duration", "2")


@pytest.mark.xdist_group("faulty-walk")         # its one run of the shared fixture
def test_same_seed_same_digest_and_another_seed_another_with_faults(short_walk, faulty_walk):
    """Windowed coupling, the default (tight coupling: the twin's test below, and a 1 ms
    window is the tight run)."""
    a = faulty_walk
    b = mrowa_run(short_walk, "--seed", "11", "--ber", "1e-3", "--duration", "2")
    c = mrowa_run(short_walk, "--seed", "12", "--ber", "1e-3", "--duration", "2")
    for code, res, err in (a, b, c):
        assert res is not None, err
        assert res["coupling"] == "windowed" and res["window_ns"] == DEFAULT_WINDOW_NS
    assert a[1]["digest"] == b[1]["digest"]
    assert c[1]["digest"] != a[1]["digest"]
    assert a[1]["ledger"]["totals"]["corrupted_rejected"] > 0
    # the IMU on CS6 is in every one of them, its transfers in the digest (issue 14)
    assert all(r[1]["ledger"]["imu"]["miso"]["frames"] > 0 for r in (a, b, c))
    assert a[1]["ledger"]["imu"]["miso"]["corrupted_rejected"] > 0


def test_summary_fields_and_ledger_invariant(short_walk):
    code, r, err = mrowa_run(short_walk, "--seed", "3", "--duration", "2")
    assert code == 0, err
    for k in ("sim_s", "wall_s", "rtf", "distance_m", "heading_deg", "falls",
              "min_stability_margin_mm", "ledger", "digest"):
        assert k in r
    t = r["ledger"]["totals"]
    assert t["frames"] == sum(t[k] for k in ("clean_accepted", "clean_rejected",
                                             "corrupted_rejected", "corrupted_accepted"))
    assert t["clean_rejected"] == 0 and t["corrupted_accepted"] == 0
    assert r["falls"] == 0
    # the margin is sampled once per gait tick (50 Hz over the 2 s run)
    assert r["stability_ticks"] == pytest.approx(r["sim_s"] * 50, abs=1)
    assert r["stability_ticks_below_zero"] == 0 and r["min_stability_margin_mm"] >= 0.0
    assert abs(r["body_rise_mm"]) < 5.0                  # flat ground
    # where the world's quantum went: every phase measured, together no more than the
    # loop's wall time per quantum
    phases = r["world_phase_us"]
    assert set(phases) == {"advance", "master", "host", "legs", "physics", "bus", "books"}
    assert all(v >= 0 for v in phases.values()) and phases["physics"] > 0
    assert sum(phases.values()) <= r["world_wall_s"] / (r["sim_s"] / 1e-3) * 1e6   # 1 ms quanta
    # and its own CPU in each, never more than the wall time the phase took
    cpu = r["world_cpu_us"]
    assert set(cpu) == set(phases) and cpu["physics"] > 0
    assert all(0 <= cpu[k] <= phases[k] * 1.01 + 1.0 for k in phases), (cpu, phases)
    # each process's CPU in the loop: the world's its phases', a node's its own less its
    # start-up (its CPU at HELLO), the spawner's none; together no more than the cores
    # could give over the loop
    nodes = {n["name"]: n for n in r["nodes"]}
    assert nodes["world"]["loop_cpu_s"] == pytest.approx(sum(cpu.values()) * r["sim_s"] / 1e-3 * 1e-6)
    assert nodes["spawner"]["loop_cpu_s"] == 0.0
    for name in ["master"] + [f"leg {i}" for i in range(1, 7)]:
        n = nodes[name]
        assert 0 < n["loop_cpu_s"] < n["cpu_s"], n
    assert 0 < r["loop_sync_efficiency"] <= 1.0
    assert r["loop_sync_efficiency"] == pytest.approx(
        sum(n["loop_cpu_s"] for n in nodes.values()) / ((os.cpu_count() or 1) * r["world_wall_s"]))


def test_flat_walk_distance_within_10_percent(tmp_path):
    sc = scenario(tmp_path, "flat", 25.0, "[[commands]]\nat_s = 0.2\nwalk_mm = 600.0\n")
    r = twin_run(sc)
    assert r["problems"] == [], r["problems"]
    assert r["commanded_distance_m"] == pytest.approx(0.6)
    assert abs(r["distance_m"] - 0.6) <= 0.06, r
    assert r["falls"] == 0
    assert r["min_stability_margin_mm"] >= 0.0 and r["stability_ticks_below_zero"] == 0


def test_flat_walk_in_the_wave_gait_keeps_five_feet_down(tmp_path):
    """The wave gait through the whole cluster (in-process twin: the same run as the
    eight processes, test_the_in_process_twin_gives_the_same_run_bit_for_bit)."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    sc = scenario(tmp_path, "flat wave", 30.0,
                  '[[commands]]\nat_s = 0.2\nwalk_mm = 300.0\ngait = "wave"\n')
    (tmp_path / "out").mkdir()
    r = inprocess.run(RunOptions(scenario_path=sc, out_dir=str(tmp_path / "out")))
    assert r["problems"] == [] and r["falls"] == 0, r
    assert r["commanded_distance_m"] == pytest.approx(0.3)
    assert abs(r["distance_m"] - 0.3) <= 0.03, r
    assert r["min_stability_margin_mm"] >= 0.0 and r["stability_ticks_below_zero"] == 0
    import numpy as np
    from mrowa.plant import model, world
    gt = np.load(tmp_path / "out" / "ground_truth.npz")
    walking = gt["t_ns"] > 2_000_000_000
    clearance = (gt["foot_position_mm"][walking][:, :, 2] - model.load_params().foot_radius_mm
                 - gt["ground_under_feet_mm"][walking])
    down = (clearance < world.GROUND_CLEARANCE_MM).sum(axis=1)
    # five feet down (the tripod has three), four for a moment as a foot lands
    # (measured: 4 at 18 of 1380 samples)
    assert down.min() >= 4 and (down >= 5).mean() > 0.95, np.bincount(down)


def test_turn_90_degrees_within_10(tmp_path):
    sc = scenario(tmp_path, "turn", 20.0, "[[commands]]\nat_s = 0.2\nturn_deg = 90.0\n")
    r = twin_run(sc)
    assert r["problems"] == [], r["problems"]
    assert r["commanded_heading_deg"] == pytest.approx(90.0)
    assert abs(r["heading_deg"] - 90.0) <= 10.0, r


def test_default_scenario_climbs_the_step_and_the_ramp(default_course):
    """The whole course, as `mrowa run --out DIR` runs it (tests/conftest.py: the
    in-process twin, the eight processes' run bit for bit)."""
    run, tmp_path = default_course
    r = run.result
    assert r["problems"] == [] and r["falls"] == 0, r["problems"]
    gt = __import__("numpy").load(tmp_path / "ground_truth.npz")
    body = gt["body_position_mm"]
    assert body[-1, 1] > 1800.0            # past the ramp's top (1.2 m + 0.6 m)
    assert body[-1, 2] - body[0, 2] > 100.0  # and up on the plateau
    assert r["body_rise_mm"] == pytest.approx(body[-1, 2] - body[0, 2])
    for f in ("path.png", "joints_leg1.png", "gait_timing.png", "frames.jsonl"):
        assert (tmp_path / f).stat().st_size > 0
    # a joint that tripped its overcurrent protection on the way was re-armed: no leg
    # ends with one (central.py, _rearm; the summary counts the re-arms)
    unit = run.master.unit
    assert not any(st.flags & C.Flag.OVERCURRENT for st in unit.last_status.values())
    assert sum(r["faults_cleared"]) == sum(len(t) for t in unit.rearms.values())


def test_default_scenario_stability_margin_never_below_zero(default_course):
    """The wave gait over the step and the ramp (five feet down), the leg stopping a
    landing foot at its switch and its floor following the body's lift (P5.3.2), the
    body level, a tripped joint re-armed. Measured: least 11.9 mm (docs/cluster.md; the
    course matrix's other starts still dip below zero for a tick or a few)."""
    r = default_course[0].result
    assert r["stability_ticks_below_zero"] == 0, (r["stability_ticks_below_zero"], r["stability_ticks"])
    assert r["min_stability_margin_mm"] >= 0.0, r["min_stability_margin_mm"]


@pytest.mark.xdist_group("course-10-mm-back")   # a second whole course, beside the first
def test_the_course_is_climbed_from_a_start_10_mm_back():
    """The course is one trajectory of a chaotic walk; from here the master once stopped
    the walk on the ramp (a foot held at its reach's edge had its targets rejected), and
    then stalled there (the standing feet could not raise the body: P5.3.2's floor did
    not sink). Measured: up, 1 tick below zero, the least −0.8 mm (docs/cluster.md, the
    course matrix's −10 mm, seed 1 row). Beside the default course (the other worker)."""
    from mrowa.tools.course_matrix import CLIMBED_MM, course_point
    r = course_point({"start_mm": -10.0, "seed": 1})
    assert r["problems"] == [] and r["falls"] == 0, r
    assert r["body_rise_mm"] > CLIMBED_MM, r


def test_crc_none_lets_corrupted_targets_reach_the_joints_default_crc_does_not(short_walk):
    none = twin_run(short_walk, crc="none", ber=1e-3, seed=5, duration_s=2.0)
    dflt = twin_run(short_walk, ber=1e-3, seed=5, duration_s=2.0)
    def legs_escaped(r):
        return sum(row[d]["corrupted_accepted"] for row in r["ledger"]["legs"] for d in ("mosi", "miso"))

    assert none["corrupted_commands_applied"] > 0
    assert legs_escaped(none) > 0
    assert dflt["corrupted_commands_applied"] == 0
    assert legs_escaped(dflt) == 0
    assert none["max_foot_error_mm"] > dflt["max_foot_error_mm"]


def _said_its_hello(pid) -> bool:
    """Node `pid` has said HELLO: its main thread sleeps in a receive on its link (the
    world's WELCOME, or the next ADVANCE), past its start-up. The links are socket pairs,
    so there is no listening socket to watch; a leg killed before its HELLO is booked dead
    from the start, and this test is about a leg that was in the run."""
    try:
        wchan = Path(f"/proc/{pid}/wchan").read_text()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True                       # gone: the test's assertions will tell
    return state == "S" and "skb" in wchan   # __skb_wait_for_more_packets: a SEQPACKET recv


def test_kill_9_of_a_leg_halts_the_robot_and_exits_1_naming_the_node(short_walk, tmp_path):
    sc = scenario(tmp_path, "long", 30.0, "[[commands]]\nat_s = 0.2\nwalk_mm = 600.0\n")
    tmp, env = _own_tmpdir(tmp_path)
    p = subprocess.Popen([sys.executable, "-m", "mrowa", "run", sc, "--json", "--no-progress"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        leg_pid = None
        deadline = time.monotonic() + 600         # a hang guard: the run's end comes first
        while leg_pid is None and time.monotonic() < deadline and p.poll() is None:
            leg_pid = node_pids(p.pid).get("leg 3")
            time.sleep(0.05)                  # a process's state: nothing to wait on
        assert leg_pid is not None, "leg 3's process never appeared"
        while p.poll() is None and not _said_its_hello(leg_pid) and time.monotonic() < deadline:
            time.sleep(0.05)                  # not before leg 3 is in (a leg killed before
                                              # its HELLO: tests/test_liveness.py)
        kids = list(node_pids(p.pid).values())
        os.kill(leg_pid, signal.SIGKILL)
        out, err = p.communicate(timeout=600)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1
    assert "leg 3" in err
    assert out, err[-1500:]
    r = json.loads(out)
    assert r["dead_legs"] == [3]
    assert any("master stopped the walk" in x for x in r["problems"])
    assert r["sim_s"] < 30.0                      # it ended once the robot held
    _wait_gone(kids)
    assert list(tmp.iterdir()) == []


def _popen_as_from_a_terminal(args, **kw):
    """Start `args` with SIGINT at its default, as a shell at a terminal starts a command.
    A test run from a background job inherits SIGINT ignored, a process keeps an ignored
    SIGINT across exec, and Python then never raises KeyboardInterrupt: the run would
    carry on to its end (the cause of this test's earlier flakes, exit 0 under load)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(args, **kw)        # a handler is reset to SIG_DFL by exec
    finally:
        signal.signal(signal.SIGINT, old)


def _own_tmpdir(tmp_path):
    """A temporary folder of the test's own for the run's processes (TMPDIR): what the
    run leaves behind is looked for there, never in the shared one."""
    d = tmp_path / "tmp"
    d.mkdir()
    return d, dict(os.environ, TMPDIR=str(d))


def _started(p):
    """Block until the launcher's first progress line: the world is in its loop, so
    all eight processes are up and linked; their pids, the spawner's too."""
    line = p.stderr.readline()
    assert "simulated" in line, line
    kids = node_pids(p.pid)                   # and the spawner that forked the nodes
    assert set(kids) == {"world", "spawner", "master"} | {f"leg {i}" for i in range(1, 7)}, kids
    return list(kids.values())


def _wait_gone(pids, timeout_s=60.0):
    """Wait (on pidfds: no polling) until every process has exited."""
    import select
    fds = []
    for pid in pids:
        try:
            fds.append(os.pidfd_open(pid))
        except ProcessLookupError:
            pass                                  # gone already
    try:
        deadline = time.monotonic() + timeout_s
        waiting = list(fds)
        while waiting:
            ready, _, _ = select.select(waiting, [], [], max(0.0, deadline - time.monotonic()))
            assert ready, f"{len(waiting)} processes still running"
            waiting = [f for f in waiting if f not in ready]
    finally:
        for f in fds:
            os.close(f)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["ctrl-c", "sigterm"])
def test_ctrl_c_shuts_everything_down_cleanly(short_walk, tmp_path, request, sig, code):
    sc = scenario(tmp_path, "long", 60.0, "[[commands]]\nat_s = 0.2\nwalk_mm = 900.0\n")
    tmp, env = _own_tmpdir(tmp_path)
    p = _popen_as_from_a_terminal([sys.executable, "-m", "mrowa", "run", sc],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    kids = _started(p)
    p.send_signal(sig)
    out, err = p.communicate(timeout=600)                  # a hang guard
    assert p.returncode == code, (p.returncode, out[-1500:], err[-1500:])
    assert "Traceback" not in err and "Exception ignored" not in err, err[-1500:]
    for k in kids:
        assert not Path(f"/proc/{k}").exists() or b"zombie" in Path(f"/proc/{k}/status").read_bytes().lower()
    assert list(tmp.iterdir()) == []


def test_kill_9_of_the_launcher_leaves_no_process_and_no_file(tmp_path):
    """The links are socket pairs and the run options an anonymous memory file: a
    launcher killed outright leaves nothing on disk, and its eight processes, seeing
    their links close, exit by themselves."""
    sc = scenario(tmp_path, "long", 60.0, "[[commands]]\nat_s = 0.2\nwalk_mm = 900.0\n")
    tmp, env = _own_tmpdir(tmp_path)
    p = subprocess.Popen([sys.executable, "-m", "mrowa", "run", sc], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    kids = _started(p)
    p.kill()
    p.communicate(timeout=30)
    _wait_gone(kids)
    assert list(tmp.iterdir()) == []


@pytest.mark.xdist_group("faulty-walk")
@pytest.mark.parametrize("coupling", ["windowed", "tight"])
def test_the_in_process_twin_gives_the_same_run_bit_for_bit(short_walk, faulty_walk, coupling):
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    # windowed is the default the shared run has; tight is asked for
    code, r, err = (faulty_walk if coupling == "windowed" else
                    mrowa_run(short_walk, "--seed", "11", "--ber", "1e-3", "--duration", "2",
                              "--coupling", coupling))
    twin = inprocess.run(RunOptions(scenario_path=short_walk, seed=11, ber=1e-3, duration_s=2.0,
                                    coupling=coupling))
    assert r is not None, err
    assert r["coupling"] == coupling
    assert twin["digest"] == r["digest"]
    assert twin["ledger"] == r["ledger"]


def test_the_hosted_twin_ends_where_mrowa_run_ends(tmp_path):
    """With no host session the master is done when its walk is, and the run ends a
    second later, as `mrowa run` ends it (master_node.host_link); the in-process cluster
    above is that run bit for bit, and the twin with the host link is the same run. A
    session attached may send more: the run lasts its duration."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    from mrowa.host.session import HostSessionConfig
    sc = tmp_path / "done.toml"
    sc.write_text('[scenario]\nname = "done"\nduration_s = 5.0\n'
                  '[[commands]]\nat_s = 0.1\npose = { height_mm = 5.0 }\n')
    plain = inprocess.run(RunOptions(scenario_path=str(sc)))
    hosted = twin.run(RunOptions(scenario_path=str(sc))).result
    assert plain["sim_s"] < 3.5                  # measured: 3.121 s
    assert (hosted["sim_s"], hosted["digest"]) == (plain["sim_s"], plain["digest"])
    session = twin.run(RunOptions(scenario_path=str(sc), duration_s=3.5),
                       session=HostSessionConfig()).result
    assert session["sim_s"] == 3.5


def test_a_1_ms_window_is_the_tight_run_bit_for_bit(tmp_path):
    """Windowed coupling over one quantum is tight coupling: the legs' own joints start
    every window from the world's state and their first quantum is all there is; the
    frames, their ticks and MISO, the master a window ahead: the same run, faults and
    all. So what windowed coupling changes is the window, nothing else."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    sc = tmp_path / "w1.toml"
    sc.write_text("[cluster]\nwindow_ms = 1\n")
    runs = [inprocess.run(RunOptions(scenario_path=str(sc), seed=3, ber=1e-3, duration_s=1.0,
                                     coupling=c)) for c in ("tight", "windowed")]
    assert runs[0]["digest"] == runs[1]["digest"] and runs[0]["ledger"] == runs[1]["ledger"]
    assert runs[0]["ledger"]["totals"]["corrupted_rejected"] > 0
    assert [r["window_ns"] for r in runs] == [1_000_000, 1_000_000]


def test_bad_run_arguments_exit_2_naming_them(tmp_path):
    for args, name in ((["--crc", "CRC-99/NOPE"], "--crc"), (["--ber", "0.7"], "--ber"),
                       (["--duration", "-1"], "--duration"), (["/nonexistent.toml"], "SCENARIO"),
                       (["--vcd"], "--vcd"), (["--coupling", "loose"], "--coupling")):
        p = subprocess.run([sys.executable, "-m", "mrowa", "run", *args], capture_output=True,
                           text=True, timeout=60)
        assert p.returncode == 2, (args, p.stderr)
        assert name in p.stderr and len(p.stderr.strip().splitlines()) == 1
    for text, key in (("[bus]\ncrc = 'CRC-8/NOPE'\n", "bus.crc"),
                      ("[cluster]\nwindow_ms = 15\n", "cluster.window_ms"),       # > half a tick
                      ("[cluster]\nquantum_us = 2000\nwindow_ms = 5\n", "cluster.window_ms"),
                      ("[cluster]\nwindow_ms = 0\n", "cluster.window_ms"),
                      ("[cluster]\ncoupling = 'loose'\n", "cluster.coupling"),
                      ("[cluster]\nload = 'guess'\n", "cluster.load")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        p = subprocess.run([sys.executable, "-m", "mrowa", "run", str(bad)], capture_output=True,
                           text=True, timeout=60)
        assert p.returncode == 2 and key in p.stderr and str(bad) in p.stderr, (text, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1


def test_the_printed_summary_has_the_attitude_and_the_imus_ledger_rows(tmp_path):
    sc = scenario(tmp_path, "stand", 2.0, "")
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", sc, "--no-progress"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    tilt = [x for x in lines if x.startswith("body tilt max ")]
    assert len(tilt) == 1 and "the IMU's attitude against the truth: roll/pitch RMS" in tilt[0], lines
    imu_rows = [x.split() for x in lines if x.split()[:1] == ["imu"]]
    assert [r[1] for r in imu_rows] == ["mosi", "miso"] and int(imu_rows[1][2]) > 0, lines
    # the pace, with the share of the two cores the run used, over it and in the loop
    pace = [x for x in lines if x.startswith("simulated ")]
    assert len(pace) == 1 and "sync efficiency 0." in pace[0] and "in the loop 0." in pace[0], lines
