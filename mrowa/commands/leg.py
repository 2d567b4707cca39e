"""`mrowa leg bench`: one leg node on the pymunk test stand (plant/stand.py), or one
motor on the test rig (plant/dyno.py); metrics as a table or JSON, optionally a plot."""

from __future__ import annotations

import argparse
import math

from mrowa import geometry
from mrowa.commands.common import (add_json, bounded, finite_float, format_table, leg_number,
                                   output_file, positive_int, print_json, say_wrote,
                                   seed_value)
from mrowa.errors import InputError
from mrowa.firmware import kinematics
from mrowa.firmware.leg.commands import MAX_MOVE_TIME_MS, MoveFoot, MoveJoints
from mrowa.firmware.leg.encoder import COUNTS_PER_RAD


MAX_SETTLE_MS = 60_000             # a minute of simulated time recorded after the move


def _joint(text: str) -> int:
    try:
        j = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"joint must be 1, 2 or 3, got {text!r}") from None
    if j not in (1, 2, 3):
        raise argparse.ArgumentTypeError(f"joint must be 1, 2 or 3, got {j}")
    return j


def _supply(text: str) -> float:
    v = finite_float(text)
    if not 3.0 <= v <= 36.0:
        raise argparse.ArgumentTypeError(f"supply must be 3..36 V (the L293D's range), got {v}")
    return v


def register(sub) -> None:
    p = sub.add_parser("leg", help="one leg node: bench on the test stand")
    lsub = p.add_subparsers(dest="leg_command", metavar="SUBCOMMAND", parser_class=type(p))
    lsub.required = True
    b = lsub.add_parser(
        "bench", help="run a leg node on the pymunk test stand, or a motor test",
        description="A Hermite move of one joint (--move JOINT DEG: to DEG, the seed's DH "
                    "angle, from the neutral pose), a foot move (--foot X Y Z mm in O_i), or "
                    "a motor test at full duty through the L293D (--no-load, --stall). Put "
                    "negative numbers after `--`, e.g. --move 3 -- -90.")
    what = b.add_mutually_exclusive_group(required=True)
    what.add_argument("--move", nargs=2, metavar=("JOINT", "DEG"),
                      help="move joint 1..3 to DEG degrees")
    what.add_argument("--foot", nargs=3, type=finite_float, metavar=("X", "Y", "Z"),
                      help="move the foot to X Y Z mm (leg frame O_i)")
    what.add_argument("--no-load", action="store_true", help="motor with its output free")
    what.add_argument("--stall", action="store_true", help="motor with its output locked")
    b.add_argument("--time", type=positive_int, default=500, metavar="MS",
                   help="move time, ms (default 500)")
    b.add_argument("--settle", type=bounded(positive_int, 1, MAX_SETTLE_MS, " ms"), default=1000,
                   metavar="MS", help=f"time recorded after the move, ms (default 1000, at most "
                                      f"{MAX_SETTLE_MS})")
    b.add_argument("--leg", type=leg_number, default=1, help="leg 1..6 (default 1)")
    b.add_argument("--supply", type=_supply, metavar="V",
                   help="supply voltage (default: the board's, 7.2 V)")
    b.add_argument("--ground", type=bounded(finite_float, -1000.0, 1000.0, " mm"), metavar="Z_MM",
                   help="put the stand's ground block's top at Z_MM in O_i (default: none, "
                        "the leg moves in the air)")
    b.add_argument("--tick-hz", type=bounded(positive_int, 50, 20_000, " Hz"), default=1000,
                   metavar="HZ",
                   help="servo loop (timer interrupt) rate (default 1000)")
    b.add_argument("--seed", type=seed_value, default=0, help="run seed (sensor noise, bounce)")
    b.add_argument("--plot", metavar="FILE.png", help="draw reference, position, velocity, "
                                                     "duty and current against time")
    add_json(b)
    b.set_defaults(func=run_bench)


def _board_config(args):
    from mrowa.plant.board import BoardConfig
    from mrowa.plant.hbridge import HBridgeParams
    if args.supply is None:
        return BoardConfig()
    return BoardConfig(bridge=HBridgeParams(supply_v=args.supply))


def run_bench(args) -> int:
    if args.time > MAX_MOVE_TIME_MS:
        raise InputError(f"argument --time: must be <= {MAX_MOVE_TIME_MS} ms, got {args.time}")
    output_file("--plot", args.plot, (".png",))
    if args.no_load or args.stall:
        return _motor_test(args)
    return _stand_test(args)


def _stand_test(args) -> int:
    from mrowa.plant.bench import StandRun, step_metrics
    leg = geometry.default().leg(args.leg)
    q0 = kinematics.ik(leg, leg.neutral_foot_mm)
    if args.move:
        try:
            joint = _joint(args.move[0])
        except argparse.ArgumentTypeError as e:
            raise InputError(f"argument --move JOINT: {e}") from None
        try:
            deg = finite_float(args.move[1])
        except argparse.ArgumentTypeError as e:
            raise InputError(f"argument --move DEG: {e}") from None
        q = list(q0)
        q[joint - 1] = math.radians(deg)
        cmd = MoveJoints(tuple(q), args.time)
        moved = [joint - 1]
    else:
        try:
            kinematics.ik(leg, args.foot)
        except kinematics.KinematicsError as e:
            raise InputError(f"argument --foot: {e}") from None
        cmd = MoveFoot(*args.foot, args.time)
        moved = [0, 1, 2]
    from mrowa.firmware.leg.config import LegFirmwareConfig
    from mrowa.plant.stand import StandParams
    try:
        fw_config = LegFirmwareConfig(tick_hz=args.tick_hz)
    except ValueError as e:
        raise InputError(f"argument --tick-hz: {e}") from None
    run = StandRun(leg, q0, fw_config, board=_board_config(args),
                   stand=StandParams(ground_z_mm=args.ground), seed=args.seed)
    run.run(200)                       # let the leg settle under gravity and the spring
    i0 = len(run.trace.t_ms)
    start = run.trace.position[-1]
    result = run.node.command(cmd)
    tr = run.run(args.time + args.settle)
    fw = run.node.firmware
    status = run.node.status()
    per_joint = []
    for j in range(3):
        target = fw.motion[j].end_position
        m = step_metrics(tr, j, i0, start[j], target)
        m["joint"] = j + 1
        m["start_deg"] = math.degrees(start[j] / COUNTS_PER_RAD)
        m["target_deg"] = math.degrees(target / COUNTS_PER_RAD)
        m["clamped_to_limit"] = result.clamped[j]
        m["overcurrent_tripped"] = status.joints[j].overcurrent
        m["tracking_error_max_deg"] = math.degrees(max(
            abs(tr.seek[i][j] - tr.position[i][j]) for i in range(i0, len(tr.t_ms))) / COUNTS_PER_RAD)
        per_joint.append(m)
    main = per_joint[moved[0]] if len(moved) == 1 else _worst(per_joint)
    out = {"mode": "move" if args.move else "foot", "leg": leg.leg, "move_time_ms": args.time,
           "tick_hz": args.tick_hz,
           "supply_v": run.node.board.config.bridge.supply_v,
           **{k: main[k] for k in ("rise_time_ms", "overshoot_pct", "settling_time_ms",
                                   "steady_state_error_deg", "peak_current_a")},
           "settling_band": "2% of the move or 1 encoder count, whichever is larger",
           "foot_contact": status.foot_contact,
           "joints": per_joint}
    if args.plot:
        _plot_stand(args.plot, tr, i0, moved,
                    f"leg {leg.leg} on the test stand: {'joint' if args.move else 'foot'} move over "
                    f"{args.time:g} ms, control tick {args.tick_hz:g} Hz")
    if args.json:
        print_json(out)
    else:
        rows = [[m["joint"], f"{m['start_deg']:.2f}", f"{m['target_deg']:.2f}" + (" (limit)" if m["clamped_to_limit"] else ""),
                 _f(m["rise_time_ms"]), _f(m["overshoot_pct"], 2), _f(m["settling_time_ms"]),
                 _f(m["steady_state_error_deg"], 3), _f(m["tracking_error_max_deg"], 3),
                 _f(m["peak_current_a"], 3)] for m in per_joint]
        print(f"leg {leg.leg} on the test stand, supply {out['supply_v']:.2f} V, "
              f"servo loop {args.tick_hz} Hz, move {args.time} ms"
              + (f", foot switch {'closed' if status.foot_contact else 'open'}" if args.ground is not None else ""))
        print(format_table(["joint", "start deg", "target deg", "rise ms", "overshoot %", "settle ms",
                            "ss err deg", "track err deg", "peak A"], rows))
        for m in per_joint:
            if m["overcurrent_tripped"]:
                print(f"joint {m['joint']}: overcurrent trip, drive cut")
    if args.plot:
        say_wrote(args.plot, args.json)
    return 0


def _worst(ms):
    out = {}
    for k in ("rise_time_ms", "overshoot_pct", "settling_time_ms", "steady_state_error_deg",
              "peak_current_a"):
        vals = [m[k] for m in ms if m[k] is not None]
        out[k] = None if any(m[k] is None for m in ms) else (max(vals) if vals else None)
    return out


def _f(v, nd=1):
    return "-" if v is None else f"{v:.{nd}f}"


def _motor_test(args) -> int:
    from mrowa.plant import dyno
    from mrowa.plant.bench import response_metrics
    cfg = _board_config(args)
    if args.no_load:
        r = dyno.no_load_test(cfg)
        t = [x[0] for x in r["trace"]]
        speed = [x[2] for x in r["trace"]]
        m = response_metrics(t, speed)
        out = {"mode": "no-load", **m, "steady_state_error_deg": None,
               "peak_current_a": max(abs(x[3]) for x in r["trace"]),
               # null, not Infinity (invalid JSON), if the motor cannot turn at all
               "speed_s_per_60deg": r["speed_s_per_60deg"] if math.isfinite(r["speed_s_per_60deg"]) else None,
               "speed_rad_s": r["speed_rad_s"],
               "no_load_current_a": r["no_load_current_a"], "supply_v": r["supply_v"],
               "response": "motor speed after full duty is applied"}
        rows = [["speed", f"{_f(out['speed_s_per_60deg'], 3)} s/60deg ({r['speed_rad_s']:.2f} rad/s)",
                 "0.16 s/60deg at 6 V, 0.20 at 4.8 V (MG995 listings)"],
                ["no-load current", f"{r['no_load_current_a']:.3f} A", "~0.17 A"]]
    else:
        r = dyno.stall_test(cfg)
        t = [x[0] for x in r["trace"]]
        cur = [x[3] for x in r["trace"]]
        m = response_metrics(t, cur)
        out = {"mode": "stall", **m, "steady_state_error_deg": None,
               "peak_current_a": r["peak_current_a"], "stall_torque_kgcm": r["stall_torque_kgcm"],
               "stall_torque_nm": r["stall_torque_nm"], "stall_current_a": r["stall_current_a"],
               "supply_v": r["supply_v"], "response": "motor current after full duty is applied"}
        rows = [["stall torque", f"{r['stall_torque_kgcm']:.2f} kg*cm ({r['stall_torque_nm']:.3f} N*m)",
                 "10 kg*cm at 6 V, 8.5 at 4.8 V (MG995 listings)"],
                ["stall current", f"{r['stall_current_a']:.3f} A", "1.2-1.8 A at 6 V"]]
    rows += [["rise time (10-90%)", _f(out["rise_time_ms"], 2) + " ms", ""],
             ["peak current", f"{out['peak_current_a']:.3f} A", "L293D: 1.2 A peak"]]
    if args.plot:
        _plot_motor(args.plot, r["trace"], out["mode"])
    if args.json:
        print_json(out)
    else:
        print(f"motor test ({out['mode']}), supply {out['supply_v']:.2f} V through the L293D")
        print(format_table(["quantity", "model", "datasheet (servo's own driver)"], rows))
    if args.plot:
        say_wrote(args.plot, args.json)
    return 0


def _plot_stand(path, tr, i0, moved, title=""):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = tr.t_ms[i0 - 50:]
    sl = slice(i0 - 50, None)
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(8, 9))
    for j in moved:
        ref = [math.degrees(s[j] / COUNTS_PER_RAD) for s in tr.seek[sl]]
        pos = [math.degrees(p[j] / COUNTS_PER_RAD) for p in tr.position[sl]]
        ax[0].plot(t, ref, "--", label=f"q{j + 1} reference")
        ax[0].plot(t, pos, label=f"q{j + 1} position")
        ax[1].plot(t, [math.degrees(v[j]) for v in tr.velocity[sl]], label=f"q{j + 1}")
        ax[2].plot(t, [d[j] for d in tr.drive[sl]], label=f"q{j + 1}")
        ax[3].plot(t, [c[j] for c in tr.current[sl]], label=f"q{j + 1}")
    for a, lab in zip(ax, ("angle, deg", "velocity, deg/s", "PWM duty (of 255)", "current, A")):
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    ax[3].set_xlabel("time, ms")
    ax[0].set_title(title or "the leg on the test stand")
    fig.tight_layout()
    _save(fig, path)


def _plot_motor(path, trace, mode):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = [x[0] for x in trace]
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(8, 9))
    ax[0].plot(t, [math.degrees(x[1]) for x in trace], label="position")
    ax[1].plot(t, [math.degrees(x[2]) for x in trace], label="velocity")
    ax[2].plot(t, [255] * len(t), label="duty (full)")
    ax[3].plot(t, [x[3] for x in trace], label="current")
    for a, lab in zip(ax, ("angle, deg", "velocity, deg/s", "PWM duty (of 255)", "current, A")):
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    ax[0].set_title(f"motor test: {mode}")
    ax[3].set_xlabel("time, ms")
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path):
    try:
        fig.savefig(path, dpi=100)
    except OSError as e:
        raise InputError(f"argument --plot: cannot write {path!r}: {e.strerror}") from None
