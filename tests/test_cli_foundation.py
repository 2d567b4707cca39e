"""The CLI of the foundation: geometry, fk, ik, gait, exit codes and bad input."""

import json
import subprocess
import sys

import pytest

from mrowa.cli import main


def run(*args):
    p = subprocess.run([sys.executable, "-m", "mrowa", *args], capture_output=True, text=True,
                       timeout=600)                      # a hang guard
    return p.returncode, p.stdout, p.stderr


def test_geometry_json_has_links_and_six_legs_with_ranges(capsys):
    assert main(["geometry", "--json"]) == 0
    g = json.loads(capsys.readouterr().out)
    assert g["d2"] == 95.0 and {"d1", "d3"} <= set(g)
    assert len(g["legs"]) == 6
    for leg in g["legs"]:
        r = leg["joint_ranges_deg"]
        assert len(r) == 3 and all(len(x) == 2 and x[0] < x[1] for x in r)


def test_ik_negative_numbers_after_double_dash(capsys):
    assert main(["ik", "--leg", "1", "--json", "--", "150", "0", "-100"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["leg"] == 1 and len(out["q_deg"]) == 3 and out["q_deg"][2] < 0


def test_fk_of_ik_through_the_cli(capsys):
    main(["ik", "--leg", "5", "--json", "--", "120", "30", "-90"])
    q = json.loads(capsys.readouterr().out)["q_deg"]
    assert main(["fk", "--leg", "5", "--json", "--", *map(str, q)]) == 0
    p = json.loads(capsys.readouterr().out)
    assert p["leg"] == 5
    assert p["p_mm"] == pytest.approx([120, 30, -90], abs=1e-9)


def test_ik_robot_frame(capsys):
    # leg 4's neutral foot in O_R: mount (60, 110) + (100, 0) along +X
    assert main(["ik", "--leg", "4", "--frame", "robot", "--json", "--", "160", "110", "-100"]) == 0
    q_r = json.loads(capsys.readouterr().out)["q_deg"]
    main(["ik", "--leg", "4", "--json", "--", "100", "0", "-100"])
    assert q_r == pytest.approx(json.loads(capsys.readouterr().out)["q_deg"], abs=1e-12)


@pytest.mark.parametrize("args,names", [
    (["ik", "--leg", "7", "1", "2", "3"], "--leg"),
    (["ik", "--leg", "1", "1", "2"], "Z"),
    (["ik", "--leg", "1", "--", "abc", "0", "0"], "argument X"),
    (["ik", "--leg", "1", "--", "500", "0", "0"], "X Y Z"),
    (["fk", "--leg", "1", "--", "0", "0", "0"], "Q3"),
    (["gait", "--steps", "-1"], "--steps"),
    (["gait", "--steps", "2", "--stroke-ms", "0"], "--stroke-ms"),
    (["gait", "--steps", "2", "--offset-y", "nan"], "--offset-y"),
    (["geometry", "--file", "/nonexistent/geo.toml"], "/nonexistent/geo.toml"),
])
def test_bad_cli_values_exit_2_with_one_line_naming_the_argument(args, names):
    code, out, err = run(*args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert names in lines[0]


@pytest.mark.parametrize("text,key", [
    ("[geometry.leg]\nd2_mm = \"long\"\n", "geometry.leg.d2_mm"),
    ("[geometry.body]\nwings = 2\n", "geometry.body.wings"),
    ("[geometri]\n", "geometri"),
    ("[leg]\nd3_mm = 20.0\n", "leg.neutral_foot_mm"),
    ("[legs.3]\nneutral_foot_mm = [300.0, 0.0, -100.0]\n", "legs.3.neutral_foot_mm"),
    ("[legs.9]\n", "legs.9"),
    ("[leg]\nq1_range_deg = [-95.0, 80.0]\n", "leg.q1_range_deg"),
    ("[leg]\nq2_range_deg = [40.0, 10.0]\n", "leg.q2_range_deg"),
    ("[gait]\nstroke_ms = -5\n", "gait.stroke_ms"),
    ("[scenario]\nseed = 1.5\n", "scenario.seed"),
    ('[[commands]]\nwalk_mm = 100.0\ngait = "ripple"\n', "commands.0.gait"),
    ('[[commands]]\nwalk_mm = 100.0\ngait = 3\n', "commands.0.gait"),
    ('[[commands]]\npose = {roll_deg = 2.0}\ngait = "wave"\n', "commands.0.gait"),
    ("[leg\n", "not valid TOML"),
])
def test_bad_geometry_or_scenario_files_exit_2_naming_file_and_key(tmp_path, text, key):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, out, err = run("geometry", "--file", str(f))
    assert code == 2, out
    line = err.strip()
    assert "\n" not in line and str(f) in line and key in line


def test_a_scenario_overrides_the_geometry(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("[scenario]\nname = 'wide'\n[geometry.body]\na2_mm = 95.0\n"
                 "[geometry.legs.2]\nq1_range_deg = [-45.0, 45.0]\n")
    assert main(["geometry", "--file", str(f), "--json"]) == 0
    g = json.loads(capsys.readouterr().out)
    assert g["legs"][1]["l1"] == -95.0 and g["legs"][4]["l1"] == 95.0
    assert g["legs"][1]["joint_ranges_deg"][0] == pytest.approx([-45, 45])
    assert g["legs"][0]["joint_ranges_deg"][0] == pytest.approx([-80, 80])


def test_gait_json_reports_stages_and_body(capsys, tmp_path):
    png = tmp_path / "gait.png"
    assert main(["gait", "--steps", "4", "--offset-y", "25", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["body"]["y_mm"] == pytest.approx(-100.0)
    assert all(s["feet_on_ground"] >= 3 for s in out["stages"])
    assert png.stat().st_size > 10_000


def test_every_subcommand_has_help():
    for cmd in ("run", "geometry", "fk", "ik", "gait"):
        code, out, _ = run(cmd, "--help")
        assert code == 0 and "usage:" in out
