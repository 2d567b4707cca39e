"""`mrowa host`: the host PC's dashboard on 127.0.0.1, watching and steering a robot.

With no `--connect`, the robot is the in-process cluster with the host link attached
(host/twin.py), paced to the wall clock: the dashboard's buttons go over the emulated
UART like any host command, and the world hands the dashboard its truth (the body's
real attitude, host/truth.py) to show beside the robot's estimate. The robot starts
idle: the scenario's terrain and start, not its [[commands]], so every button acts from
the first press (a scripted walk would run to its end first). The page's address,
with the session's token the server asks of every request, is printed on stdout as
`dashboard http://127.0.0.1:PORT/?token=TOKEN`.
"""

from __future__ import annotations

import sys
import threading

from mrowa.commands.run import duration, seed_value
from mrowa.errors import CheckFailed, InputError


def register(sub) -> None:
    p = sub.add_parser("host", help="serve the host dashboard (robot, map, buttons)",
                       description="Run the robot with the host link and serve the live "
                                   "dashboard on 127.0.0.1. The robot stands until a button "
                                   "moves it: the scenario's terrain and start are used, its "
                                   "[[commands]] are not (mrowa run runs those).")
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml", help="scenario file")
    p.add_argument("--port", type=int, default=8765, help="HTTP port on 127.0.0.1 (0: any free)")
    p.add_argument("--duration", type=duration, metavar="S",
                   help="simulated seconds (at most 86400, a day)")
    p.add_argument("--seed", type=seed_value, metavar="N", help="run seed")
    p.add_argument("--fast", action="store_true", help="do not pace to the wall clock")
    p.add_argument("--exit-at-end", action="store_true", help="stop serving when the run ends")
    p.add_argument("--connect", metavar="PORT", type=int,
                   help="steer a robot run elsewhere: the world's Bluetooth bridge on "
                        "127.0.0.1:PORT (mrowa run --dashboard), instead of running one here; "
                        "nothing listening there is bad input (exit 2), a link that fails "
                        "later a failed run (exit 1)")
    p.set_defaults(func=run)


def run(args) -> int:
    import os
    from mrowa.cluster.options import RunOptions
    from mrowa.host import twin
    from mrowa.host.dashboard.feed import LiveHost
    from mrowa.host.dashboard.server import make_server, serve_in_thread
    from mrowa.host.mapper import HeightMap
    if not 0 <= args.port <= 65535:
        raise InputError(f"argument --port: must be 0..65535, got {args.port}")
    if args.connect is not None and not 1 <= args.connect <= 65535:
        raise InputError(f"argument --connect: must be a port 1..65535, got {args.connect}")
    if args.scenario is not None and not os.path.isfile(args.scenario):
        raise InputError(f"argument SCENARIO.toml: {args.scenario}: no such file")
    opts = RunOptions(scenario_path=os.path.abspath(args.scenario) if args.scenario else None,
                      seed=args.seed, duration_s=args.duration, realtime=not args.fast)
    opts.validate()
    sc = opts.scenario()
    link = None
    if args.connect is not None:
        # connected before the dashboard is served: a port with nothing behind it is an
        # argument that names no robot, said at once (exit 2), not a page that never moves
        import socket
        try:
            link = socket.create_connection(("127.0.0.1", args.connect), timeout=10)
        except OSError as e:
            raise InputError(f"argument --connect: no robot link on 127.0.0.1:{args.connect}: "
                             f"{e.strerror or e}") from None
    hmap = HeightMap(20.0, sc.model.foot_radius_mm,
                     (sc.initial_pose.x_mm, sc.initial_pose.y_mm, sc.initial_pose.yaw_deg))
    # --connect: only the robot's link reaches us, and it carries no truth
    from mrowa.host.navigator import robot_of
    live = LiveHost(hmap, truth_from=None if args.connect else
                    "the simulator: the world in this process (mrowa host)", **robot_of(sc))
    try:
        server = make_server(live, args.port, sc.geometry)
    except OSError as e:
        if link is not None:
            link.close()
        raise InputError(f"argument --port: cannot listen on 127.0.0.1:{args.port}: {e}") from None
    serve_in_thread(server)
    print(f"dashboard {server.url}", flush=True)
    if args.connect is None and sc.commands:
        print(f"mrowa host: the robot stands until a button moves it (the scenario's "
              f"{len(sc.commands)} [[commands]] are not run here; mrowa run runs them)",
              file=sys.stderr, flush=True)
    done = threading.Event()
    failed: list[str] = []

    def simulate():
        try:
            twin.run(opts, host=live, interactive=True, truth=live.truth, scripted=False)
        finally:
            live.end()
            done.set()

    def connect():
        from mrowa.host.tcp_client import pump
        try:
            pump(("127.0.0.1", args.connect), live, threading.Event(), sock=link)
        except OSError as e:
            failed.append(f"link to 127.0.0.1:{args.connect} failed: {e.strerror or e}")
            if not args.exit_at_end:      # still serving: say so now (else the exit says it)
                print(f"mrowa host: {failed[-1]}", file=sys.stderr)
        finally:
            live.end()
            done.set()
    threading.Thread(target=connect if args.connect else simulate, name="robot",
                     daemon=True).start()
    try:
        done.wait() if args.exit_at_end else threading.Event().wait()
    finally:
        server.shutdown()
    if failed:
        raise CheckFailed(failed[0])
    print("run ended", file=sys.stderr)
    return 0
