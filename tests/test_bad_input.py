"""Bad input, as a careless user gives it: every case exits 2 before anything runs, with
one line on stderr naming the argument, file or key, no traceback, and nothing written.

The table runs through the CLI's own entry point, `mrowa.cli.main`, in this process (one
interpreter for the ~120 cases, not one each); a sample of it runs as a subprocess
(`python -m mrowa`) too, so the real process's exit code and stderr are shown to be
main()'s. In the argument lists `{in}` is the case's input file, `{out}` an existing empty
folder that must stay empty, and `{new}` a path that must not come to exist. Every case
that could start a simulation if its check regressed asks for 0.01 s of it, so a
regression fails on the exit code instead of running on.
"""

from __future__ import annotations

import contextlib
import io
import json
import socket
import subprocess
import sys
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrowa.cli import main
from mrowa.config import MAX_SIM_S, MAX_TOML_DEPTH, parse_toml, toml_nesting
from mrowa.errors import InputError

SHORT = ["--duration", "0.01"]


def nested(depth: int) -> str:
    return "a = " + "[" * depth + "]" * depth + "\n"


def free_port() -> int:
    """A port on 127.0.0.1 with nothing listening (bound, then let go)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cli(args: list[str], cwd) -> tuple[int, str]:
    """main(args) in this process (cwd is the test's own folder already): its exit code
    and what it wrote on stderr. An exception it lets out fails the test, traceback and
    all, as the subprocess's would."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
            warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")      # a warning is a stray stderr line in a process
        try:
            code = main(args)
        except SystemExit as e:              # argparse's usage errors
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    return code, err.getvalue() + "".join(f"warning: {w.message}\n" for w in said)


def cli_process(args: list[str], cwd) -> tuple[int, str]:
    p = subprocess.run([sys.executable, "-m", "mrowa", *args], capture_output=True,
                       text=True, cwd=cwd, stdin=subprocess.DEVNULL)
    return p.returncode, p.stderr


@pytest.fixture
def place(tmp_path):
    """(tmp, fill): fill(args, content) writes the input file and substitutes the
    placeholders; after the case, check() says nothing was written."""
    (tmp_path / "out").mkdir()
    state = {}

    def fill(args: list[str], content: bytes | str | None = None) -> list[str]:
        src = tmp_path / "in.toml"
        if content is not None:
            src.write_bytes(content if isinstance(content, bytes) else content.encode())
            state["in"] = (src, src.read_bytes())
        names = {"in": str(src), "out": str(tmp_path / "out"), "new": str(tmp_path / "new")}
        return [a.format(**names) for a in args]

    def check() -> None:
        assert not (tmp_path / "new").exists(), "a path was created for a run that never started"
        assert list((tmp_path / "out").iterdir()) == [], "something was written into --out"
        assert {p.name for p in tmp_path.iterdir()} <= {"in.toml", "out"}
        if "in" in state:
            path, data = state["in"]
            assert path.read_bytes() == data, "the input file was changed"
    return tmp_path, fill, check


def assert_refused(code: int, err: str, names: str) -> None:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert names in lines[0], lines[0]


# ---- scenario files: (content, what the message names) --------------------------------
#
# each is read by `mrowa run` (with --out NEW, which must not be made), by `mrowa host`,
# and by `mrowa experiment cluster` (its --out and --plot in the empty folder)

SCENARIOS = [
    pytest.param(b"\xff\xfe[scenario]\n", "not UTF-8", id="not-utf8"),
    pytest.param(b'[scenario]\nname = "\xc3\x28"\n', "line 2", id="not-utf8-in-a-string"),
    pytest.param(b"# caf\xe9, in Latin-1\n[scenario]\n", "line 1", id="latin-1-comment"),
    pytest.param(nested(MAX_TOML_DEPTH + 1), "nested more than", id="nested-arrays"),
    pytest.param("a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n", "nested", id="nested-inline-tables"),
    pytest.param("[" + ".".join(["k"] * 40) + "]\n", "nested", id="nested-dotted-tables"),
    pytest.param("[scenario]\nseed = " + "9" * 5000 + "\n", "not valid TOML", id="integer-of-5000-digits"),
    pytest.param("[scenario\n", "not valid TOML", id="syntax"),
    pytest.param("[scenario]\nduration_s = 1e300\n", "scenario.duration_s", id="duration-1e300"),
    pytest.param(f"[scenario]\nduration_s = {MAX_SIM_S + 1}\n", "scenario.duration_s", id="duration-over-a-day"),
    pytest.param("[scenario]\nduration_s = 1" + "0" * 400 + "\n", "scenario.duration_s", id="duration-huge-int"),
    pytest.param("[[commands]]\nat_s = 1e300\nwalk_mm = 10.0\n", "commands.0.at_s", id="at_s-1e300"),
    pytest.param("[[commands]]\nwalk_mm = 0x" + "f" * 300 + "\n", "commands.0.walk_mm", id="walk-huge-int"),
    pytest.param("[start]\nx_mm = 700\n", "key 'start'", id="start-off-the-terrain"),
    pytest.param("[start]\ny_mm = -1e300\n", "start.y_mm", id="start-1e300"),
    pytest.param("[gait]\noffset_up_mm = 1e300\n", "gait.offset_up_mm", id="lift-1e300"),
    pytest.param("[gait]\noffset_up_mm = 100.0\n", "gait.offset_up_mm", id="lift-out-of-reach"),
    pytest.param("[gait]\noffset_x_mm = 1e300\n", "gait.offset_x_mm", id="offset-1e300"),
    pytest.param("[gait]\nstroke_ms = 1e300\n", "gait.stroke_ms", id="stroke-1e300"),
    pytest.param("[geometry.body]\na1_mm = 1e300\n", "geometry.body.a1_mm", id="a1-1e300"),
    pytest.param("[geometry.leg]\nq2_range_deg = [-1e300, 75.0]\n", "geometry.leg.q2_range_deg",
                 id="joint-range-1e300"),
    pytest.param("[model.body]\nplate_size_mm = [1e300, 250.0]\n", "model.body.plate_size_mm.0",
                 id="plate-1e300"),
    pytest.param("[model.drive]\ngear_ratio = 1e300\n", "model.drive.gear_ratio", id="gear-1e300"),
    pytest.param("[terrain]\ncell_mm = 10.0\nx_range_mm = [-1.7e308, 1.7e308]\n"
                 "y_range_mm = [-400.0, 2600.0]\n", "terrain.x_range_mm", id="terrain-1e308"),
    pytest.param("[terrain]\ncell_mm = 10.0\nx_range_mm = [-600.0, 600.0]\n"
                 "y_range_mm = [-400.0, 2600.0]\nbase_depth_mm = 1e300\n", "terrain.base_depth_mm",
                 id="terrain-base-1e300"),
    pytest.param('[host]\n[[host.faults]]\nkind = "drop"\nrate = 0.1\nstart_s = 1e300\n',
                 "host.faults.0.start_s", id="uart-fault-1e300"),
    pytest.param("[host]\n[[host.commands]]\nat_s = 1e300\nstop = true\n", "host.commands.0.at_s",
                 id="host-command-1e300"),
    pytest.param("[bogus]\n", "bogus", id="unknown-table"),
]


@pytest.mark.parametrize("content,names", SCENARIOS)
def test_a_bad_scenario_file_for_run(place, content, names):
    tmp, fill, check = place
    code, err = cli(fill(["run", "{in}", "--out", "{new}", *SHORT], content), tmp)
    assert_refused(code, err, names)
    assert "in.toml" in err
    check()


def some(table, *ids):
    return [p for p in table if p.id in ids]


# the other readers of a scenario file share run's reader: a few of its cases each
FEW = ("not-utf8", "nested-arrays", "duration-1e300", "at_s-1e300", "start-off-the-terrain",
       "lift-out-of-reach", "a1-1e300", "unknown-table")


@pytest.mark.parametrize("content,names", some(SCENARIOS, *FEW))
def test_a_bad_scenario_file_for_host(place, content, names):
    tmp, fill, check = place
    code, err = cli(fill(["host", "{in}", "--port", "0", "--fast", "--exit-at-end", *SHORT],
                         content), tmp)
    assert_refused(code, err, names)
    check()


@pytest.mark.parametrize("content,names", some(SCENARIOS, *FEW))
def test_a_bad_scenario_file_for_experiment_cluster_is_exit_2_not_a_failed_point(place, content, names):
    tmp, fill, check = place
    code, err = cli(fill(["experiment", "cluster", "{in}", "--seeds", "1", "--crc", "none",
                          "--ber", "1e-3", "--jobs", "1", "--no-progress", *SHORT,
                          "--out", "{out}/r.jsonl", "--plot", "{out}/p.png"], content), tmp)
    assert_refused(code, err, names)
    check()


# ---- geometry files (`mrowa geometry --file`, `ik`/`fk`/`gait --geometry`) ------------

GEOMETRIES = [
    pytest.param(b"[body]\na1_mm = 60.0 # \xff\n", "not UTF-8", id="not-utf8"),
    pytest.param(nested(200), "nested", id="nested"),
    pytest.param("[body]\na1_mm = 1e300\n", "body.a1_mm", id="a1-1e300"),
    pytest.param("[leg]\nd3_mm = 1e300\n", "leg.d3_mm", id="d3-1e300"),
    pytest.param("[leg]\nq3_range_deg = [-400.0, -40.0]\n", "leg.q3_range_deg", id="range-past-a-turn"),
    pytest.param("[legs.2]\nneutral_foot_mm = [1e300, 0.0, -100.0]\n", "legs.2.neutral_foot_mm",
                 id="foot-1e300"),
]


@pytest.mark.parametrize("command", [
    ["geometry", "--file", "{in}"],
    ["ik", "--leg", "2", "--geometry", "{in}", "--", "100", "0", "-100"],
    ["gait", "--steps", "1", "--geometry", "{in}", "--plot", "{out}/g.png"],
], ids=["geometry", "ik", "gait"])
@pytest.mark.parametrize("content,names", GEOMETRIES)
def test_a_bad_geometry_file(place, command, content, names):
    tmp, fill, check = place
    code, err = cli(fill(command, content), tmp)
    assert_refused(code, err, names)
    assert "in.toml" in err
    check()


# ---- resume files (`experiment crc|cluster --out`): refused, and left as they were ------

RESUMES = [
    pytest.param(b"\xff\xfe\x00\n", "line 1", id="bytes"),
    pytest.param(b'[scenario]\nname = "walk"\n', "line 1", id="a-scenario-by-mistake"),
    pytest.param(b'{"key": "a", "status": "ok", "result": {}}\n[1, 2]\n', "line 2", id="not-a-record"),
    pytest.param(b'{"key": "a"}\n{"status": "ok"}\n', "line 2", id="a-record-without-key"),
]


@pytest.mark.parametrize("content,names", RESUMES)
def test_a_bad_resume_file(place, content, names):
    tmp, fill, check = place
    code, err = cli(fill(["experiment", "crc", "--exact-only", "--crc", "CRC-8/SMBUS",
                          "--ber", "0.1", "--no-progress", "--out", "{in}"], content), tmp)
    assert_refused(code, err, names)
    assert "in.toml" in err
    check()


def test_a_torn_last_record_is_still_resumed(tmp_path):
    """What a crash mid-write leaves (a record cut short) is run again, not refused."""
    out = tmp_path / "r.jsonl"
    out.write_bytes(b'{"key": "torn')
    code, err = cli(["experiment", "crc", "--exact-only", "--crc", "CRC-8/SMBUS", "--ber", "0.1",
                     "--no-progress", "--json", "--out", str(out)], tmp_path)
    assert code == 0, err
    assert json.loads(out.read_text().splitlines()[-1])["status"] == "ok"


# ---- arguments, per subcommand ---------------------------------------------------------

ARGUMENTS = [
    # run
    (["run", "--duration", "1e300"], "--duration"),
    (["run", "--duration", str(MAX_SIM_S + 1)], "--duration"),
    (["run", "--out", "{new}", "--crc", "FOO", *SHORT], "--crc"),
    (["run", "--out", "{new}", "--ber", "0.7", *SHORT], "--ber"),
    (["run", "--out", "{new}/deeper", *SHORT], "--out"),
    (["run", "--out", "{in}", *SHORT], "--out"),
    (["run", "--out", "{new}", "--dashboard", "99999", *SHORT], "--dashboard"),
    (["run", "--out", "{new}", "--dashboard", "{busy}", *SHORT], "--dashboard"),
    (["run", "--vcd", *SHORT], "--vcd"),
    (["run", "{new}.toml", "--out", "{new}", *SHORT], "SCENARIO.toml"),
    (["run", "{out}", *SHORT], "SCENARIO.toml"),
    # gait
    (["gait", "--steps", "10000000000"], "--steps"),
    (["gait", "--steps", "1", "--plot", "{new}/g.png"], "--plot"),
    (["gait", "--steps", "1", "--plot", "{out}/g.txt"], "--plot"),
    (["gait", "--steps", "1", "--plot", "{out}"], "--plot"),
    (["gait", "--steps", "1", "--lift", "1e300"], "--lift"),
    (["gait", "--steps", "1", "--offset-y", "1e300"], "--offset-y"),
    (["gait", "--steps", "1", "--stroke-ms", "1e300"], "--stroke-ms"),
    (["gait", "--steps", "1", "--roll-deg", "1e300"], "--roll-deg"),
    # leg bench
    (["leg", "bench", "--stall", "--plot", "{new}/l.png"], "--plot"),
    (["leg", "bench", "--move", "1", "10", "--settle", "10000000000"], "--settle"),
    (["leg", "bench", "--move", "1", "10", "--ground", "1e300"], "--ground"),
    (["leg", "bench", "--stall", "--tick-hz", "10000000000"], "--tick-hz"),
    (["leg", "bench", "--stall", "--seed", "-1"], "--seed"),
    # experiment
    (["experiment", "cluster", "--seeds", "0-10000000000", *SHORT], "--seeds"),
    (["experiment", "cluster", "--seeds", "1", "--duration", "1e300"], "--duration"),
    (["experiment", "cluster", "--seeds", "1", *SHORT, "--out", "{new}/r.jsonl"], "--out"),
    (["experiment", "cluster", "--seeds", "1", *SHORT, "--plot", "{new}/p.png"], "--plot"),
    (["experiment", "cluster", "{new}.toml", "--seeds", "1", *SHORT], "new.toml"),
    (["experiment", "crc", "--exact-only", "--out", "{new}/r.jsonl"], "--out"),
    (["experiment", "crc", "--exact-only", "--out", "{out}"], "--out"),
    (["experiment", "crc", "--exact-only", "--plot", "{new}/p.png"], "--plot"),
    (["experiment", "crc", "--exact-only", "--plot", "{out}/p.txt"], "--plot"),
    (["experiment", "crc", "--exact-only", "--data-bits", "10000000000"], "--data-bits"),
    (["experiment", "crc", "--frames", "10000000000000000", "--ber", "0.1"], "--frames"),
    (["experiment", "crc", "--ber", "0.1", "--scheduler", "http://x", "--out", "{out}/r.jsonl"],
     "--scheduler"),
    (["experiment", "bursts", "--lengths", "1-10000000000"], "--lengths"),
    (["experiment", "bursts", "--lengths", "0-4"], "--lengths"),
    # conformance
    (["conformance", "--junit", "{new}/j.xml", "--list"], "--junit"),
    (["conformance", "--junit", "{out}", "--case", "x"], "--junit"),
    # host
    (["host", "--connect", "{port}", "--port", "0", "--exit-at-end"], "--connect"),
    (["host", "--connect", "0", "--port", "0", "--exit-at-end"], "--connect"),
    (["host", "--duration", "1e300", "--port", "0", "--exit-at-end"], "--duration"),
    (["host", "{new}.toml", "--port", "0", "--exit-at-end"], "SCENARIO.toml"),
    # geometry, ik
    (["geometry", "--file", "{out}"], "out"),
    (["ik", "--leg", "1", "--geometry", "{new}.toml", "--", "100", "0", "-100"], "new.toml"),
]


@pytest.mark.parametrize("args,names", [pytest.param(a, n, id=" ".join(a[:2]) + f"-{i}")
                                        for i, (a, n) in enumerate(ARGUMENTS)])
def test_a_bad_argument(place, args, names):
    tmp, fill, check = place
    with socket.socket() as busy:           # a port something listens on
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        args = [a.replace("{port}", str(free_port())).replace("{busy}", str(busy.getsockname()[1]))
                for a in args]
        code, err = cli(fill(args, "[scenario]\n" if "{in}" in args else None), tmp)
    assert_refused(code, err, names)
    check()


# ---- the real process: a sample of the table as `python -m mrowa` ----------------------

PROCESS_SAMPLE = [
    pytest.param(["run", "{in}", "--out", "{new}", *SHORT], SCENARIOS[0], id="run-not-utf8"),
    pytest.param(["run", "{in}", "--out", "{new}", *SHORT], SCENARIOS[13], id="run-start-off"),
    pytest.param(["host", "{in}", "--port", "0", "--fast", "--exit-at-end", *SHORT], SCENARIOS[8],
                 id="host-duration"),
    pytest.param(["geometry", "--file", "{in}"], GEOMETRIES[2], id="geometry-a1"),
    pytest.param(["experiment", "crc", "--exact-only", "--crc", "CRC-8/SMBUS", "--ber", "0.1",
                  "--no-progress", "--out", "{in}"], RESUMES[0], id="resume-bytes"),
]


@pytest.mark.parametrize("args,case", PROCESS_SAMPLE)
def test_the_process_exits_as_main_returns(place, args, case):
    """The exit code and the one stderr line of `python -m mrowa` are main()'s."""
    tmp, fill, check = place
    content, names = case.values
    argv = fill(args, content)
    code, err = cli_process(argv, tmp)
    assert_refused(code, err, names)
    assert (code, err) == cli(argv, tmp)
    check()


# ---- properties, in-process (the same main() the subprocess runs) ----------------------

def _not_utf8(b: bytes) -> bool:
    try:
        b.decode("utf-8")
    except UnicodeDecodeError:
        return True
    return False


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(min_size=1, max_size=200).filter(_not_utf8))
def test_any_scenario_that_is_not_utf8_is_exit_2_naming_the_file(tmp_path, capsys, data):
    path = tmp_path / "scenario.toml"
    path.write_bytes(data)
    new = tmp_path / "new"
    assert main(["run", str(path), "--out", str(new)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "not UTF-8" in err[0]
    assert not new.exists()


@settings(max_examples=300, deadline=None)
@given(text=st.text(alphabet='[]{}"\'#=a1.,\n \\', max_size=400))
def test_toml_text_is_a_table_or_an_input_error(text):
    """Whatever the brackets, quotes and comments, the reader answers a table or an
    InputError: never a RecursionError, never another exception."""
    assert toml_nesting(text) >= 0
    try:
        assert isinstance(parse_toml(text, "t.toml"), dict)
    except InputError as e:
        assert str(e).startswith("t.toml: ")


@given(depth=st.integers(1, 3 * MAX_TOML_DEPTH), inline=st.booleans())
def test_nesting_up_to_the_bound_parses_and_beyond_it_is_refused(depth, inline):
    text = ("a = " + "{b = " * depth + "1" + "}" * depth if inline else nested(depth))
    assert toml_nesting(text) == depth
    if depth <= MAX_TOML_DEPTH:
        parse_toml(text, "t.toml")
    else:
        with pytest.raises(InputError, match="nested more than"):
            parse_toml(text, "t.toml")


@given(t=st.floats(allow_nan=False, allow_infinity=False, min_value=MAX_SIM_S, exclude_min=True))
def test_a_command_time_past_the_day_is_refused_where_it_is_parsed(t):
    from mrowa import scenario
    with pytest.raises(InputError, match="commands.0.at_s"):
        scenario.from_table({"commands": [{"at_s": t, "stop": True}]}, "s.toml")
