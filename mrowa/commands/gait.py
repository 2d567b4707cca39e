"""`mrowa gait`: the stages of a walk of N steps, in the tripod gait (seed §4) or the wave."""

from __future__ import annotations

import argparse
import math

from mrowa import geometry
from mrowa.cli import Parser
from mrowa.commands.common import (add_json, bounded, finite_float, format_table,
                                   non_negative_int, output_file, positive_number, print_json,
                                   say_wrote)
from mrowa.errors import InputError
from mrowa.firmware import gait, kinematics, wave_gait
from mrowa.scenario import MAX_LIFT_MM, MAX_OFFSET_MM, MAX_STAGE_MS

# bounds checked as the arguments are parsed (the stage targets are then checked against
# every leg's reach): at most MAX_STEPS steps, offsets and lift as a scenario's [gait]
MAX_STEPS = 10_000
positive_ms = bounded(positive_number("ms"), 0.0, MAX_STAGE_MS, " ms")
offset_mm = bounded(finite_float, -MAX_OFFSET_MM, MAX_OFFSET_MM, " mm")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=bounded(non_negative_int, 0, MAX_STEPS), required=True,
                   help=f"number of steps (one step = one stance stroke of the pushing feet; "
                        f"at most {MAX_STEPS})")
    p.add_argument("--gait", choices=("tripod", "wave"), default="tripod",
                   help="tripod (the seed's, default) or wave (one leg swings at a time; "
                        "a step is then a fifth of a stance: docs/gait.md)")
    p.add_argument("--offset-x", type=offset_mm, default=0.0, metavar="MM",
                   help="the seed's offset_x per step, mm (default 0)")
    p.add_argument("--offset-y", type=offset_mm, default=30.0, metavar="MM",
                   help="the seed's offset_y per step, mm (default 30)")
    p.add_argument("--turn-deg", type=bounded(finite_float, -45.0, 45.0, " deg"), default=0.0,
                   metavar="A",
                   help="the seed's alpha_z per step, degrees (default 0)")
    p.add_argument("--lift", type=bounded(finite_float, 0.0, MAX_LIFT_MM, " mm"), default=30.0,
                   metavar="MM",
                   help="offset_up: how high a swinging foot is lifted, mm (default 30)")
    p.add_argument("--roll-deg", type=bounded(finite_float, -90.0, 90.0, " deg"), default=0.0,
                   help="body roll (about OY)")
    p.add_argument("--pitch-deg", type=bounded(finite_float, -90.0, 90.0, " deg"), default=0.0,
                   help="body pitch (about OX)")
    p.add_argument("--height", type=bounded(finite_float, -1000.0, 1000.0, " mm"), default=0.0,
                   metavar="MM",
                   help="the seed's offset_z, mm (default 0)")
    p.add_argument("--stroke-ms", type=positive_ms, default=400.0,
                   help="duration of a stroke stage (default 400)")
    p.add_argument("--lift-ms", type=positive_ms, default=200.0,
                   help="duration of a lift/lower stage (default 200)")
    p.add_argument("--geometry", metavar="TOML", help="geometry or scenario file")
    p.add_argument("--plot", metavar="FILE.png", help="draw foot paths and the timing diagram")
    add_json(p)


def register(sub) -> None:
    p = sub.add_parser("gait", help="gait stages for a walk (seed §4; tripod or wave)",
                       description="Per stage, each leg's phase and foot target in O_i and the "
                                   "body displacement so far, for N steps of the tripod gait "
                                   "(or, with --gait wave, the wave gait). "
                                   "Parameters are the seed's (Eq. (6)): the stance feet move "
                                   "by (-offset_x, +offset_y), so the body moves by "
                                   "(+offset_x, -offset_y) per step.")
    add_arguments(p)
    p.set_defaults(func=run)


def walk(args) -> tuple[list[gait.Stage], gait.TripodGait | wave_gait.WaveGait]:
    output_file("--plot", args.plot, (".png",))
    g = geometry.load_file(args.geometry) if args.geometry else geometry.default()
    params = gait.StepParams(args.offset_x, args.offset_y, math.radians(args.turn_deg), args.lift)
    pose = gait.BodyPose(math.radians(args.roll_deg), math.radians(args.pitch_deg), args.height)
    timing = gait.GaitTiming(int(round(args.stroke_ms * 1e6)), int(round(args.lift_ms * 1e6)))
    tg = (wave_gait.WaveGait(g.legs, timing) if args.gait == "wave"
          else gait.TripodGait(g.legs, timing))
    stages = list(tg.stages([gait.Step(params, pose)] * args.steps, start_pose=pose))
    # every target must be one the legs can take: an impossible walk is bad input
    for st in stages:
        for mv, leg in zip(st.moves, g.legs):
            try:
                kinematics.ik(leg, mv.target_mm)
            except kinematics.KinematicsError as e:
                raise InputError(f"step parameters: stage {st.index}, phase {mv.phase}: {e}") from None
    return stages, tg


def stage_json(st: gait.Stage) -> dict:
    x, y, th = st.body_mm_rad
    return {
        "index": st.index,
        "table_stage": st.table_stage,
        "row": st.row,
        "t_start_ns": st.t_start_ns,
        "t_end_ns": st.t_end_ns,
        "push": st.push,
        "feet_on_ground": st.feet_on_ground,
        "legs": [{"leg": m.leg, "phase": m.phase, "on_ground": m.on_ground,
                  "target_mm": list(m.target_mm),
                  "t_start_ns": m.t_start_ns, "t_end_ns": m.t_end_ns} for m in st.moves],
        "body": {"x_mm": x, "y_mm": y, "heading_deg": math.degrees(th)},
    }


def run(args) -> int:
    stages, tg = walk(args)
    if args.plot:
        from mrowa.tools.plots import plot_gait
        plot_gait(stages, tg.legs, args.plot)
    x, y, th = stages[-1].body_mm_rad
    if args.json:
        print_json({"steps": args.steps, "gait": args.gait,
                    "params": {"offset_x_mm": args.offset_x, "offset_y_mm": args.offset_y,
                               "alpha_z_deg": args.turn_deg, "offset_up_mm": args.lift},
                    "stages": [stage_json(s) for s in stages],
                    "body": {"x_mm": x, "y_mm": y, "heading_deg": math.degrees(th)}})
        if args.plot:
            say_wrote(args.plot, True)
        return 0
    rows = []
    for st in stages:
        label = ("stand" if st.table_stage is None and st.row is None
                 else str(st.table_stage) if st.row is None else f"row {st.row}")
        legs = [f"{m.phase}:({m.target_mm[0]:.0f},{m.target_mm[1]:.0f},{m.target_mm[2]:.0f})"
                for m in st.moves]
        bx, by, bth = st.body_mm_rad
        rows.append([st.index, label, f"{st.t_end_ns / 1e6:.0f}", *legs,
                     f"({bx:.1f}, {by:.1f}, {math.degrees(bth):.1f}°)"])
    print(format_table(["#", "stage", "t ms", *(f"leg {i} phase:(x,y,z) mm" for i in range(1, 7)),
                        "body (x mm, y mm, heading)"], rows))
    print(f"after {args.steps} steps the body moved x = {x:.2f} mm, y = {y:.2f} mm, "
          f"heading {math.degrees(th):.2f}°")
    if args.plot:
        say_wrote(args.plot, args.json)
    return 0


def main(argv: list[str]) -> int:
    """Run `mrowa gait` with these arguments (for `mrowa run`'s demo)."""
    p = Parser(prog="mrowa gait")
    add_arguments(p)
    return run(p.parse_args(argv))
