"""run.json's JSON Schema (mrowa/data/run.schema.json, docs/node-link.md "Run options"):
the schema and RunOptions name the same keys, what the harness writes passes it, and a
node given a run.json that breaks it stops with one line naming the file and key, exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import fields

import jsonschema
import pytest
from hypothesis import given, settings, strategies as st

from mrowa.cluster import options as options_mod
from mrowa.cluster.options import RunOptions
from mrowa.errors import InputError


def test_the_schema_is_a_valid_draft_2020_12_schema_naming_every_run_option():
    schema = options_mod.schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    assert set(schema["properties"]) == {f.name for f in fields(RunOptions)}
    assert schema["additionalProperties"] is False
    assert "required" not in schema          # every key has a default


def test_the_schema_ships_as_package_data():
    from importlib import resources
    assert resources.files("mrowa").joinpath("data/run.schema.json").is_file()


def test_what_the_harness_writes_passes_the_schema(tmp_path):
    cfg = tmp_path / "run.json"
    RunOptions(seed=7).write(cfg)                       # as tools/conformance/runner.py does
    raw = json.loads(cfg.read_text())
    jsonschema.validate(raw, options_mod.schema(), cls=jsonschema.Draft202012Validator)
    assert RunOptions.read(cfg) == RunOptions(seed=7)


@settings(max_examples=60, deadline=None)
@given(seed=st.none() | st.integers(0, 2**63 - 1),
       duration=st.none() | st.floats(1e-3, 1e4),
       ber=st.none() | st.floats(0.0, 0.5),
       coupling=st.sampled_from([None, "windowed", "tight"]),
       port=st.none() | st.integers(0, 65535),
       vcd=st.booleans())
def test_valid_options_round_trip_through_the_schema(seed, duration, ber, coupling, port, vcd):
    opts = RunOptions(seed=seed, duration_s=duration, ber=ber, coupling=coupling,
                      host_port=port, vcd=vcd)
    assert RunOptions.parse(opts.to_json(), "run.json") == opts


@pytest.mark.parametrize("text, key", [
    ('{"seed": -1}', "seed"),
    ('{"seed": "7"}', "seed"),
    ('{"seed": true}', "seed"),
    ('{"ber": 0.7}', "ber"),
    ('{"duration_s": 0}', "duration_s"),
    ('{"duration_s": NaN}', None),
    ('{"coupling": "loose"}', "coupling"),
    ('{"host_port": 70000}', "host_port"),
    ('{"deadline_s": 0}', "deadline_s"),
    ('{"vcd": 1}', "vcd"),
    ('{"seeed": 1}', "seeed"),
])
def test_a_run_json_that_breaks_the_schema_is_an_error_naming_file_and_key(text, key):
    with pytest.raises(InputError) as e:
        RunOptions.parse(text, "/tmp/x/run.json")
    msg = str(e.value)
    assert msg.startswith("/tmp/x/run.json: ") and "\n" not in msg
    if key is not None:
        assert f"key '{key}'" in msg


def test_writing_options_that_break_the_schema_writes_nothing(tmp_path):
    cfg = tmp_path / "run.json"
    with pytest.raises(InputError, match="key 'ber'"):
        RunOptions(ber=2.0).write(cfg)
    assert not cfg.exists()


def test_a_node_given_a_bad_run_json_exits_2_with_one_line(tmp_path):
    cfg = tmp_path / "run.json"
    cfg.write_text('{"coupling": "loose"}')
    out = subprocess.run([sys.executable, "-m", "mrowa.cluster.leg_node", "--config", str(cfg),
                          "--socket", str(tmp_path / "none.sock"), "--leg", "1"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and str(cfg) in lines[0] and "key 'coupling'" in lines[0], out.stderr
