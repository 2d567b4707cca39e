"""`mrowa run`: the emulator cluster — world, master and six legs as processes in
virtual time — on a scenario, with a summary at the end."""

from __future__ import annotations

import argparse
import os

from mrowa import native
from mrowa.cluster import liveness
from mrowa.cluster.launcher import launch
from mrowa.cluster.options import RunOptions
from mrowa.commands.common import (add_json, finite_float, format_table, output_dir,
                                   positive_number, print_json, seed_value, sim_seconds)
from mrowa.errors import CheckFailed, InputError


def probability(text: str) -> float:
    v = finite_float(text)
    if not 0.0 <= v <= 0.5:
        raise argparse.ArgumentTypeError(f"a bit-error rate must be in [0, 0.5], got {text}")
    return v


duration = sim_seconds                 # > 0, at most a day (mrowa.config.MAX_SIM_S)


def leg_node(text: str) -> tuple[int, str]:
    leg, sep, command = text.partition("=")
    if not sep or leg.strip() not in {str(i) for i in range(1, 7)} or not command.strip():
        raise argparse.ArgumentTypeError(f"must be N=COMMAND with N a leg 1..6, got {text!r}")
    return int(leg), command


def register(sub) -> None:
    p = sub.add_parser("run", help="run the emulator cluster on a scenario",
                       description="Start the world, the master and six leg nodes as "
                                   "processes in virtual time and run a scenario (the "
                                   "built-in default without an argument).")
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                   help="scenario file (default: the built-in scenario)")
    p.add_argument("--duration", type=duration, metavar="S",
                   help="simulated seconds (at most 86400, a day)")
    p.add_argument("--seed", type=seed_value, metavar="N", help="run seed")
    p.add_argument("--ber", type=probability, metavar="P",
                   help="i.i.d. bit errors at rate P on every chip-select, both directions")
    p.add_argument("--crc", metavar="NAME", help="the protocol's CRC (mrowa crc list)")
    p.add_argument("--coupling", choices=("windowed", "tight"), default=None,
                   help="how the world and the legs trade (docs/node-link.md): windowed, one "
                        "exchange per [cluster] window_ms (the default), or tight, the 1 ms "
                        "torque exchange every quantum")
    p.add_argument("--out", metavar="DIR", help="write frames.jsonl, ground truth and plots here")
    p.add_argument("--vcd", action="store_true", help="with --out: also write bus.vcd")
    p.add_argument("--pcap", action="store_true",
                   help="with --out: also write bus.pcap (Wireshark, with `mrowa trace install`)")
    p.add_argument("--realtime", action="store_true", help="pace virtual time to the wall clock")
    p.add_argument("--dashboard", nargs="?", type=int, const=8765, metavar="PORT",
                   help="serve the live host dashboard on 127.0.0.1:PORT (default 8765; 0: any "
                        "free port); add --realtime to watch at walking pace")
    p.add_argument("--deadline", type=positive_number("s"), default=None, metavar="S",
                   help="wall seconds a node may take past the slowest answer seen before it "
                        "is named as stopped and the run ends (default "
                        f"{liveness.DEFAULT_GRACE_S:g})")
    p.add_argument("--startup-deadline", type=positive_number("s"), default=None, metavar="S",
                   help="wall seconds every node has to start and say HELLO (default "
                        f"{liveness.DEFAULT_STARTUP_S:g})")
    p.add_argument("--leg-node", action="append", type=leg_node, default=[], metavar="N=COMMAND",
                   help="run leg N (1..6) as COMMAND, an outside leg node, under the "
                        "conformance suite's contract: shlex-split, never a shell, with "
                        "{socket}, {leg} and {config} replaced (docs/conformance.md); "
                        "repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    add_json(p)
    p.set_defaults(func=run)


def options(args) -> RunOptions:
    """The run's options from the arguments, every one checked (the scenario read and
    validated whole) before anything is created: --out's folder is made last."""
    if args.scenario is not None and not os.path.isfile(args.scenario):
        raise InputError(f"argument SCENARIO.toml: {args.scenario}: no such file")
    if args.vcd and not args.out:
        raise InputError("argument --vcd: needs --out DIR")
    if args.pcap and not args.out:
        raise InputError("argument --pcap: needs --out DIR")
    output_dir("--out", args.out)
    out = os.path.abspath(args.out) if args.out else None
    host_port = None
    if getattr(args, "dashboard", None) is not None:
        if not 0 <= args.dashboard <= 65535:
            raise InputError(f"argument --dashboard: must be a port 0..65535, got {args.dashboard}")
        _check_listen(args.dashboard)
        host_port = _free_port()
    opts = RunOptions(scenario_path=os.path.abspath(args.scenario) if args.scenario else None,
                      seed=args.seed, duration_s=args.duration, ber=args.ber, crc=args.crc,
                      out_dir=out, vcd=args.vcd, pcap=args.pcap, realtime=args.realtime, host_port=host_port,
                      coupling=args.coupling,
                      deadline_s=args.deadline if args.deadline is not None else liveness.DEFAULT_GRACE_S,
                      startup_deadline_s=(args.startup_deadline if args.startup_deadline is not None
                                          else liveness.DEFAULT_STARTUP_S))
    opts.validate()
    if out is not None:
        os.makedirs(out, exist_ok=True)
    return opts


def _check_listen(port: int) -> None:
    """The dashboard's port must be free now, before --out is made (the server binds it
    just after, with the same address reuse)."""
    import socket
    if port == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError as e:
            raise InputError(f"argument --dashboard: cannot listen on 127.0.0.1:{port}: "
                             f"{e.strerror or e}") from None


def _free_port() -> int:
    """A port for the world's Bluetooth bridge: asked of the OS here, so the dashboard
    knows where to connect before the world starts."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_dashboard(opts: RunOptions, http_port: int):
    """The dashboard server, and a pump that connects to the world's bridge once the
    world listens. Returns the server (its address is printed on stderr) and the feed,
    whose `truth` takes the world's truth lines (host/truth.py) from the launcher."""
    import sys
    import threading
    import time
    from mrowa.host.dashboard.feed import LiveHost
    from mrowa.host.dashboard.server import make_server, serve_in_thread
    from mrowa.host.mapper import HeightMap
    from mrowa.host.navigator import robot_of
    from mrowa.host.tcp_client import pump
    sc = opts.scenario()
    p = sc.initial_pose
    live = LiveHost(HeightMap(20.0, sc.model.foot_radius_mm, (p.x_mm, p.y_mm, p.yaw_deg)),
                    truth_from="the simulator: the world process's truth lines (mrowa run --dashboard)",
                    **robot_of(sc))
    try:
        server = make_server(live, http_port, sc.geometry)
    except OSError as e:
        raise InputError(f"argument --dashboard: cannot listen on 127.0.0.1:{http_port}: {e}") from None
    serve_in_thread(server)
    print(f"dashboard {server.url}", file=sys.stderr, flush=True)

    def connect():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                pump(("127.0.0.1", opts.host_port), live, threading.Event())
                return
            except OSError:
                time.sleep(0.2)            # the world is not listening yet
    threading.Thread(target=connect, name="host-link", daemon=True).start()
    return server, live


def leg_nodes(args) -> dict[int, str]:
    out: dict[int, str] = {}
    for leg, command in args.leg_node:
        if leg in out:
            raise InputError(f"argument --leg-node: leg {leg} given twice")
        out[leg] = command
    return out


def run(args) -> int:
    opts = options(args)
    outside = leg_nodes(args)
    server, live = start_dashboard(opts, args.dashboard) if opts.host_port is not None else (None, None)
    try:
        outcome = launch(opts, progress=not args.no_progress and not args.json,
                         on_truth=live.truth if live is not None else None, leg_nodes=outside)
    finally:
        if server is not None:
            server.shutdown()
    result = outcome.result
    result["wall_s"] = outcome.wall_s
    result["rtf"] = result["sim_s"] / outcome.wall_s if outcome.wall_s > 0 else 0.0
    result["startup_s"] = outcome.startup_s
    # the steady state: simulated time over the world's lockstep loop, start-up excluded
    result["loop_rtf"] = result["sim_s"] / result["world_wall_s"] if result["world_wall_s"] else 0.0
    startup = result.pop("startup_cpu_s", {})
    result["nodes"] = [{"name": e.name, "pid": e.pid, "exit": e.returncode, "cpu_s": e.cpu_s,
                        "loop_cpu_s": _loop_cpu_s(e, startup, result)}
                       for e in outcome.exits]
    cpu = sum(e.cpu_s for e in outcome.exits)
    result["cpu_s"] = cpu
    # sync efficiency: the RTF got, over the RTF that all cores busy on the same CPU
    # work would give (cores × simulated s ÷ Σ CPU s)
    cores = os.cpu_count() or 1
    ideal = cores * result["sim_s"] / cpu if cpu > 0 else 0.0
    result["sync_efficiency"] = result["rtf"] / ideal if ideal > 0 else None
    # the same over the loop alone: how much of the cores' time in the world's loop the
    # processes used (start-ups excluded); the rest the cores idled or ran others' work
    loop = [n["loop_cpu_s"] for n in result["nodes"]]
    wall = result.get("world_wall_s") or 0.0
    result["loop_sync_efficiency"] = (sum(loop) / (cores * wall)
                                      if wall > 0 and None not in loop else None)
    result["code"] = native.state.line()      # compiled or the Python source: the same run
    # a node found hung was killed by the launcher: its problem says so already
    hung = set(result.get("unresponsive", ()))
    failures = [e.describe() for e in outcome.exits
                if e.returncode not in (0, None) and e.name not in hung]
    if args.json:
        print_json(result)
    else:
        print_summary(result)
    problems = list(result.get("problems", []))
    if failures:
        problems += failures
    if problems:
        raise CheckFailed("; ".join(problems))
    return 0


def _loop_cpu_s(e, startup: dict[str, float], result: dict) -> float | None:
    """A process's CPU in the world's loop: the world's own thread's (its phases), a
    node's less its CPU at its HELLO, none of the spawner's (it only forks and reaps);
    None where its start-up is not known (a node that never said HELLO)."""
    if e.name == "world":
        return result.get("world_loop_cpu_s")
    if e.name == "spawner":
        return 0.0
    if e.name not in startup:
        return None
    return max(e.cpu_s - startup[e.name], 0.0)


def print_summary(r: dict) -> None:
    print(f"scenario {r['scenario']}  seed {r['seed']}  crc {r['crc']}  ber {r['ber']}")
    if "ledger" not in r:                 # a run that never got going (cluster/liveness.py)
        for problem in r["problems"]:
            print(f"no summary: {problem}")
        return
    print(f"simulated {r['sim_s']:.3f} s in {r['wall_s']:.2f} s wall: real-time factor {r['rtf']:.2f} "
          f"(lockstep loop {r['loop_rtf']:.2f}, start-up to the first SPI frame {r['startup_s'] or 0:.2f} s, "
          f"sync efficiency {r['sync_efficiency'] or 0:.2f}, in the loop "
          f"{r.get('loop_sync_efficiency') or 0:.2f})")
    if r.get("code"):
        print(f"code: {r['code']}")
    phases = r.get("world_phase_us")
    if phases:
        from mrowa.cluster.worldloop import PHASES
        print("the world's quantum, mean wall µs: "
              + ", ".join(f"{k} {phases[k]:.0f}" for k in PHASES if k in phases))
    print(f"walked {r['distance_m'] * 1000:.1f} mm (commanded {r['commanded_distance_m'] * 1000:.1f} mm), "
          f"heading {r['heading_deg']:.1f}° (commanded {r['commanded_heading_deg']:.1f}°)")
    print(f"falls {r['falls']}   minimum static stability margin {r['min_stability_margin_mm']:.1f} mm "
          f"(below zero at {r['stability_ticks_below_zero']} of {r['stability_ticks']} gait ticks)   "
          f"body rise {r['body_rise_mm']:.0f} mm")
    if r.get("max_foot_error_mm") is not None:
        print(f"foot tracking: max error {r['max_foot_error_mm']:.1f} mm; corrupted commands "
              f"that reached a joint: {r['corrupted_commands_applied']}")
    cleared = r.get("faults_cleared") or []
    if any(cleared):
        print("overcurrent trips re-armed by the master: "
              + ", ".join(f"leg {leg} ×{n}" for leg, n in enumerate(cleared, 1) if n))
    if r.get("body_tilt_max_deg") is not None:
        ramp = r.get("body_tilt_ramp_max_deg")
        att = ("none compared" if r.get("attitude_rms_deg") is None else
               f"roll/pitch RMS {r['attitude_rms_deg']:.2f}° (max {r['attitude_max_error_deg']:.2f}°), "
               f"heading RMS {r['heading_rms_deg']:.2f}°")
        print(f"body tilt max {r['body_tilt_max_deg']:.2f}°, over a ramp "
              + ("(none walked)" if ramp is None else f"{ramp:.2f}°")
              + f"; the IMU's attitude against the truth: {att}")
    rows = []
    sides = [(leg["leg"], leg) for leg in r["ledger"]["legs"]]
    if r["ledger"].get("imu"):
        sides.append(("imu", r["ledger"]["imu"]))
    for name, side in sides:
        for d in ("mosi", "miso"):
            c = side[d]
            rows.append([name, d, c["clean_accepted"], c["clean_rejected"],
                         c["corrupted_rejected"], c["corrupted_accepted"]])
    print(format_table(["leg", "dir", "clean-accepted", "clean-rejected", "corrupted-rejected",
                        "corrupted-accepted (escaped)"], rows))
    if r.get("map_cells"):
        print(f"terrain map: RMSE {r['map_rmse_mm']:.2f} mm over {r['map_cells']} cells walked "
              f"(max {r['map_max_error_mm']:.1f} mm), coverage {r['map_coverage']:.3f}; "
              f"host link dropped {r['host_link']['host_rx_dropped']} frames at the host")
    for k, v in r.get("files", {}).items():
        print(f"wrote {v}")
    if not r.get("files"):
        print("no files written (--out DIR writes the frame log, the ground truth, the map and "
              "the plots; --vcd and --pcap add the bus traces)")
    print(f"digest {r['digest']}")
